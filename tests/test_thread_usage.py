"""The run summary's account of what the host did to the ticking thread (preemptions, page faults)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from firmware_py.config import load_config
from firmware_py.thread_usage import ThreadUsage, thread_usage
from tools.runner import open_session
from tools.summary import format_summary

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread counts are Linux's")


@linux_only
def test_a_run_summary_counts_the_ticking_threads_preemptions_and_page_faults() -> None:
    s = open_session(load_config(None, profile="dolphin"), hal="sim", realtime=False)
    try:
        s.firmware.run(0.2)
        s.firmware.run(0.2)  # two runs: the counts add up
        tt = s.firmware.summary()["tick_thread"]
    finally:
        s.close()
    assert set(tt) == {"involuntary_switches", "page_faults_minor", "page_faults_major"}
    assert all(isinstance(v, int) and v >= 0 for v in tt.values())


@linux_only
def test_a_run_on_a_cpu_shared_with_a_busy_process_counts_the_preemptions() -> None:
    """Two CPU-bound threads on one CPU: the kernel must switch between them, and the summary says so."""
    cpu = min(os.sched_getaffinity(0))
    # both at the ordinary policy, whatever this process was left at: a SCHED_FIFO hog would starve this thread
    hog = subprocess.Popen([sys.executable, "-c", "import os; os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0)); "
                            f"os.sched_setaffinity(0, {{{cpu}}}); print('ready', flush=True)\nwhile True: pass"],
                           stdout=subprocess.PIPE, text=True)
    mine = os.sched_getaffinity(0)
    policy = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    try:
        assert hog.stdout is not None and hog.stdout.readline().strip() == "ready"
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, {cpu})  # this thread only: the lockstep run below shares the hog's CPU
        s = open_session(load_config(None, profile="dolphin"), hal="sim", realtime=False)
        try:
            before = thread_usage()
            s.firmware.run(3.0)  # lockstep: CPU-bound for far longer than the kernel's time slice
            after = thread_usage()
            tt = s.firmware.summary()["tick_thread"]
        finally:
            s.close()
    finally:
        os.sched_setaffinity(0, mine)
        try:
            os.sched_setscheduler(0, policy[0], os.sched_param(policy[1]))
        except OSError:
            pass  # not allowed back up: this thread stays at the ordinary policy
        hog.kill()
        hog.wait()
    assert before is not None and after is not None
    assert tt["involuntary_switches"] > 0
    assert tt["involuntary_switches"] <= after.since(before).involuntary_switches  # the run's own, not the thread's life


def _summary(overruns: int, usage: dict[str, int], fifo: bool) -> str:
    task = {"period_ms": 1.0, "priority": 10, "runs": 1000, "run_us_p50": 10.0, "run_us_p99": 20.0, "run_us_max": 400.0,
            "budget_us": 100, "overruns": overruns, "errors": 0}
    return format_summary({"profile": "dolphin", "hal": "sim", "realtime": True, "ticks": 1000, "base_tick_hz": 1000.0,
                           "sim_time_s": 1.0, "wall_time_s": 1.0, "tick_late_us_p50": 1.0, "tick_late_us_p99": 2.0,
                           "skipped_ticks": 0, "tasks": {"cpg": task}, "tick_thread": usage, "faults": [],
                           "realtime_sched_fifo": fifo})


def test_the_human_summary_says_what_the_overruns_are_not_when_nothing_took_the_cpu() -> None:
    text = _summary(3, ThreadUsage(0, 12, 0).as_dict(), fifo=True)
    assert "taken off its CPU 0 times" in text
    assert "none of the 3 overruns came from another thread or from paging" in text


def test_the_human_summary_points_at_preemption_and_paging_when_they_happened() -> None:
    text = _summary(2, ThreadUsage(5, 0, 1).as_dict(), fifo=False)
    assert "other threads (no SCHED_FIFO" in text and "some of the 2 overruns may be theirs" in text
    assert "pages read from disk" in text and "RLIMIT_MEMLOCK" in text
    assert "none of the" not in text
    quiet = _summary(0, ThreadUsage(1, 0, 0).as_dict(), fifo=True)
    assert "taken off its CPU 1 times" in quiet and "may be theirs" not in quiet
