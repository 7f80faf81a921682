"""Both clocks, the real-time loop's late policy, and the lifecycle."""
from __future__ import annotations


import pytest

from firmware_py.lifecycle import Lifecycle, LifecycleError, NotActiveError, State
from firmware_py.scheduler import Scheduler, TaskSpec
from hal.clock import MonotonicClock, enable_realtime, restore_scheduling
from sim_hal.clock import VirtualClock


def test_virtual_clock_moves_only_when_told():
    c = VirtualClock()
    assert c.now_ns() == 0 and c.realtime is False
    c.sleep_until_ns(5_000)
    assert c.now_ns() == 5_000
    c.sleep_until_ns(1_000)  # never backwards
    assert c.now_ns() == 5_000
    c.advance_ns(10)
    assert c.now_ns() == 5_010
    with pytest.raises(ValueError):
        c.advance_ns(-1)


@pytest.mark.live
def test_monotonic_clock_never_returns_before_the_deadline():
    c = MonotonicClock(spin_ns=100_000)
    for _ in range(20):
        deadline = c.now_ns() + 300_000
        c.sleep_until_ns(deadline)
        assert c.now_ns() >= deadline
    assert c.realtime is True
    with pytest.raises(ValueError):
        MonotonicClock(spin_ns=-1)


def test_realtime_setup_never_raises_and_says_what_it_got():
    import os
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    r = enable_realtime(10)
    try:
        assert isinstance(r.sched_fifo, bool) and isinstance(r.memory_locked, bool)
        assert r.message
        if r.sched_fifo:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
    finally:
        restore_scheduling(r)
    # the process is left as it was: a later test's processes and threads do not inherit SCHED_FIFO
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


def test_a_real_time_session_gives_the_scheduling_back_when_it_closes():
    import os
    from firmware_py.config import load_config
    from tools.runner import open_session

    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    s = open_session(load_config(None, profile="dolphin"), hal="sim", realtime=True)
    try:
        s.firmware.run(0.05)
        fifo = s.realtime_setup.sched_fifo
        if fifo:
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
    finally:
        s.close()
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before


class SteppedRealtimeClock:
    """A 'real-time' clock the test moves: sleeping jumps to the deadline,
    and a task can stall it."""

    realtime = True

    def __init__(self):
        self.t = 0

    def now_ns(self):
        return self.t

    def sleep_until_ns(self, d):
        self.t = max(self.t, d)


@pytest.mark.parametrize("policy, expected_runs, expected_skipped", [("skip", 97, 3), ("catch-up", 100, 0)])
def test_a_stall_is_skipped_or_caught_up(policy, expected_runs, expected_skipped):
    clock = SteppedRealtimeClock()
    runs = []

    def task(t):
        runs.append(t)
        if len(runs) == 10:
            clock.t += 4_500_000  # a 4.5 ms stall in the 10th tick: ticks 10-12 are missed, 13 runs 0.5 ms late

    s = Scheduler(clock, [TaskSpec("t", 0.001, 1, 1e9, task)], late_policy=policy)
    s.run(duration_s=0.1)
    assert s.skipped_ticks == expected_skipped
    assert len(runs) == expected_runs
    assert s.tick == 100
    late = s.reports()[0]
    assert late.late_us_max >= 3000 if policy == "catch-up" else late.late_us_max < 1000


def test_lifecycle_transitions_and_refusals():
    lc = Lifecycle()
    assert lc.state is State.UNCONFIGURED
    with pytest.raises(NotActiveError, match="unconfigured"):
        lc.require_active("motor command")
    with pytest.raises(LifecycleError):
        lc.activate()
    lc.configure()
    with pytest.raises(NotActiveError, match="inactive"):
        lc.require_active("servo pulse")
    lc.activate()
    lc.require_active("servo pulse")
    lc.begin_stop()
    assert not lc.active
    lc.stopped()
    lc.finalize()
    assert lc.history == [State.UNCONFIGURED, State.INACTIVE, State.ACTIVE, State.STOPPING, State.INACTIVE, State.FINALIZED]
    with pytest.raises(LifecycleError):
        lc.configure()
