"""In steady state a firmware's tick allocates nothing that outlives it, so Python's garbage
collector never runs inside a tick (a gen-1 collection costs more than a task's budget on a
Pi-class CPU). Measured without a run log, which takes collection out of the tick itself.

The collector's counts and callbacks are the whole process's, so the firmware runs in a
process of its own: a thread another test left behind cannot start a collection here."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

_RUN = r"""
import gc, json, sys
from firmware_py.config import load_config, parse_config
from firmware_py.config.schema import to_table
from tools.runner import open_session

profile, tables = sys.argv[1], json.loads(sys.argv[2])
t = to_table(load_config(profile=profile))
for name, table in tables.items():
    t[name] = {**t.get(name, {}), **table}
gc.set_threshold(700, 10, 10)  # CPython 3.11's default, whatever the interpreter running the tests has
s = open_session(parse_config(t), hal="sim")
collections = []
seen = lambda phase, info: collections.append(info["generation"]) if phase == "start" else None
try:
    s.firmware.run(1.0)  # warm-up: start-up, the first commands, every table filled
    gc.collect()
    before = gc.get_count()[0]
    gc.callbacks.append(seen)
    s.firmware.run(5.0)  # 5000 ticks, 1000 amplifier frames (4000 PWM changes on the fish)
    grown = gc.get_count()[0] - before
    gc.callbacks.remove(seen)
    ticks = s.firmware.scheduler.tick
finally:
    s.firmware.safe_stop("end")
    s.close()
print(json.dumps({"collections": collections, "grown": grown, "ticks": ticks}))
"""


@pytest.mark.parametrize("profile, tables", [("mfc-fish", {}), ("mfc-fish", {"mfc": {"control": "closed-loop"}})])
def test_no_garbage_collection_inside_ticks_after_warm_up(profile, tables):
    r = subprocess.run([sys.executable, "-c", _RUN, profile, json.dumps(tables)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.splitlines()[-1])
    assert d["ticks"] >= 6000
    assert d["collections"] == [], f"{len(d['collections'])} collections inside {profile} ticks (generations {d['collections']})"
    # what survived, net: a handful of objects, not one per tick or per PWM change (700 start a collection)
    assert d["grown"] < 50, f"{d['grown']} tracked objects outlived 5000 {profile} ticks"
