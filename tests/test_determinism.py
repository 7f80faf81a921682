"""Lockstep simulation is deterministic: same inputs, bit-identical traces,
whatever the host's speed."""
from __future__ import annotations

import time

import pytest

from firmware_py.config import load_config
from firmware_py.trace import TraceHasher
from tools.runner import open_session


def _trace(profile: str, seconds: float, slow_host: bool = False, seed: int | None = None) -> tuple[str, int, list[str]]:
    cfg = load_config(profile=profile)
    if seed is not None:
        from firmware_py.config import parse_config
        from firmware_py.config.schema import to_table
        t = to_table(cfg)
        t["plant"] = {**t.get("plant", {}), "seed": seed}
        cfg = parse_config(t)
    s = open_session(cfg, hal="sim")
    try:
        h = TraceHasher(s.firmware.topics)
        s.firmware.scheduler.add_after_tick(h)
        if slow_host:  # a host that stalls now and then must not change anything
            s.firmware.scheduler.add_after_tick(lambda k, t: time.sleep(0.002) if k % 250 == 0 else None)
        s.firmware.run(seconds)
        s.firmware.safe_stop("end")
        return h.hexdigest(), h.ticks, s.firmware.topics.names()
    finally:
        s.close()


@pytest.mark.parametrize("profile", ["dolphin", "mfc-fish"])
def test_two_runs_give_identical_traces_whatever_the_host_speed(profile):
    a = _trace(profile, 2.0)
    b = _trace(profile, 2.0, slow_host=True)
    assert a == b
    assert a[1] >= 2000
