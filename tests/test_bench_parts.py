"""Where a lockstep tick goes (tools.bench.parts): every part named, the parts and the rest add up to the tick."""
from __future__ import annotations

import pytest

from tools import build_info
from tools.bench import parts


@pytest.mark.parametrize("profile", ["dolphin", "mfc-fish"])
def test_the_breakdown_names_each_part_and_adds_up(profile: str) -> None:
    b = parts.breakdown(profile, 0.3)
    assert b["ticks"] == 300
    want_devices = {"faults", "motor", "servo", "imu_peduncle", "imu_fluke"} if profile == "dolphin" else {"faults", "mfc"}
    assert want_devices <= set(b["devices_us_per_tick"])
    if profile == "dolphin":
        assert set(b["bus_us_per_tick"]) == {"can", "serial"} and b["bus_us_per_tick"]["can"] > 0
        if build_info.describe()["build"] == "pure":
            assert {"motor", "tail"} <= set(b["plants_us_per_tick"]) and b["not_wrapped"] == []
        else:  # a compiled plant stays in its device, and says so
            assert "plant tail" in b["not_wrapped"] or "tail" in b["plants_us_per_tick"]
    tasks = {"cpg", "ik", "motor", "servo", "attack", "supervisor"} if profile == "dolphin" else {"strain", "amplifier"}
    assert tasks <= set(b["tasks_us_per_tick"])
    parts_sum = (sum(b["devices_us_per_tick"].values()) + sum(b["plants_us_per_tick"].values())
                 + sum(b["bus_us_per_tick"].values()) + sum(b["tasks_us_per_tick"].values()) + b["rest_us_per_tick"])
    assert parts_sum == pytest.approx(b["total_us_per_tick"], abs=0.05)
    assert all(v >= 0 for v in b["tasks_us_per_tick"].values())


def test_the_rest_is_split_into_the_schedulers_bookkeeping_and_what_is_left() -> None:
    b = parts.breakdown("dolphin", 0.3)
    assert b["scheduler_us_per_tick"] > 0 and b["plain_us_per_tick"] > 0
    assert b["scheduler_us_per_tick"] + b["hooks_and_rest_us_per_tick"] == pytest.approx(b["rest_us_per_tick"], abs=0.02)
    assert b["wrapper_residual_us_per_tick"] == pytest.approx(max(0.0, b["total_us_per_tick"] - b["plain_us_per_tick"]),
                                                              abs=0.02)


def test_the_schedulers_bookkeeping_grows_with_its_rows() -> None:
    from firmware_py.scheduler import TaskSpec

    def row(i: int) -> TaskSpec:
        return TaskSpec(f"t{i}", 0.001, i, 1000.0, lambda now_ns: None)

    one = parts.scheduler_bookkeeping_us([row(0)], 1000.0)
    many = parts.scheduler_bookkeeping_us([row(i) for i in range(16)], 1000.0)
    assert 0 < one < many


def test_a_missed_lockstep_goal_counts_the_untimed_tick_and_names_the_largest_parts() -> None:
    from tools.bench import report

    b = {"total_us_per_tick": 200.0, "plain_us_per_tick": 170.0, "devices_us_per_tick": {"motor": 20.0},
         "plants_us_per_tick": {"tail": 25.0}, "bus_us_per_tick": {}, "tasks_us_per_tick": {"motor": 30.0},
         "rest_us_per_tick": 33.0, "scheduler_us_per_tick": 9.0, "hooks_and_rest_us_per_tick": 24.0}
    r = {"details": {"tickcpu": {"breakdown": {"dolphin": b}}},
         "machine": {"load_average_1min_start": 1.0, "host_ns_per_iteration": 140.0}}
    text = report.why(r, "lockstep")
    assert "a tick takes 170 us of CPU here, 85 us normalised" in text  # untimed: 170 x 70 / 140
    assert "task motor 30.0" in text and "tick hooks, the rest and the timing's residual 24.0" in text
    rows = report.where_rows({"details": {"tickcpu": {"breakdown": {"dolphin": b}}}})
    labels = [row[1] for row in rows]
    assert "scheduler's bookkeeping (no-op rows)" in labels and labels[-2:] == [
        "whole tick", "whole tick untimed (a plain run, same session)"]
