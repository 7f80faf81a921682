"""In steady state a firmware's tick allocates nothing that outlives it, so Python's garbage
collector never runs inside a tick (a gen-1 collection costs more than a task's budget on a
Pi-class CPU). Measured without a run log, which takes collection out of the tick itself."""
from __future__ import annotations

import gc

import pytest

from firmware_py.config import load_config, parse_config
from firmware_py.config.schema import to_table
from tools.runner import open_session

CLOSED = {"mfc": {"control": "closed-loop"}}


def _session(profile: str, tables: dict | None):
    t = to_table(load_config(profile=profile))
    for name, table in (tables or {}).items():
        t[name] = {**t.get(name, {}), **table}
    return open_session(parse_config(t), hal="sim")


@pytest.mark.parametrize("profile, tables", [("mfc-fish", None), ("mfc-fish", CLOSED)])
def test_no_garbage_collection_inside_ticks_after_warm_up(profile, tables):
    s = _session(profile, tables)
    collections: list[dict] = []

    def seen(phase: str, info: dict) -> None:
        if phase == "start":
            collections.append(info)

    try:
        s.firmware.run(1.0)  # warm-up: start-up, the first commands, every table filled
        gc.collect()
        before = gc.get_count()[0]
        gc.callbacks.append(seen)
        try:
            s.firmware.run(5.0)  # 5000 ticks, 1000 amplifier frames (4000 PWM changes on the fish)
            grown = gc.get_count()[0] - before
        finally:
            gc.callbacks.remove(seen)
        assert collections == [], f"{len(collections)} collections inside {profile} ticks: {collections[:3]}"
        # what survived, net: a handful of objects, not one per tick (700 start a collection)
        assert grown < 50, f"{grown} tracked objects outlived 5000 {profile} ticks"
        assert s.firmware.scheduler.tick >= 6000
    finally:
        s.firmware.safe_stop("end")
        s.close()
