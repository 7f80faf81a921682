"""The task scheduler that mirrors the firmware's FreeRTOS tasks.

A declarative table of :class:`TaskSpec` (name, period, priority, time budget,
like ArduPilot's ``SCHED_TASK`` table) runs on a base tick: on each tick the
tasks that are due run in priority order (0 first). Each task's run time, start
lateness and overruns are kept in constant memory. Time comes from a
:class:`hal.clock.Clock`: with a real-time clock the loop sleeps to each
deadline; with a virtual clock it *is* the clock, and runs as fast as the host
can while every task sees the same timestamps on every run.
"""
from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from hal.clock import Clock
from firmware_py.stats import LogHistogram

log = logging.getLogger(__name__)

OverrunPolicy = Literal["count", "warn", "fault"]
LatePolicy = Literal["skip", "catch-up"]
TickHook = Callable[[int, int], None]  # (tick, now_ns)
WARN_AFTER_CONSECUTIVE = 3


class SchedulerError(Exception):
    """A task table that cannot run (bad period, duplicate name...); ``task`` names the row, if one."""

    def __init__(self, message: str, task: str | None = None) -> None:
        super().__init__(message)
        self.task = task


@dataclass(frozen=True, slots=True)
class TaskSpec:
    """One row of the task table. ``run(now_ns)`` does one activation; the first is on tick
    ``phase_ticks``, then one every period."""

    name: str
    period_s: float
    priority: int
    budget_us: float
    run: Callable[[int], None]
    phase_ticks: int = 0


@dataclass(frozen=True, slots=True)
class TaskReport:
    name: str
    period_s: float
    priority: int
    budget_us: float
    runs: int
    overruns: int
    errors: int
    run_us_p50: float
    run_us_p99: float
    run_us_max: float
    late_us_p50: float
    late_us_p99: float
    late_us_max: float


class TaskStats:
    """Per-task counters and histograms, fixed memory."""

    __slots__ = ("runs", "overruns", "errors", "run_us", "late_us", "overrun_logged", "consecutive")

    def __init__(self) -> None:
        self.runs = 0
        self.overruns = 0
        self.errors = 0
        self.run_us = LogHistogram()
        self.late_us = LogHistogram()
        self.overrun_logged = False
        self.consecutive = 0


class _Entry:
    __slots__ = ("spec", "period_ticks", "phase", "stats")

    def __init__(self, spec: TaskSpec, period_ticks: int) -> None:
        self.spec = spec
        self.period_ticks = period_ticks
        self.phase = spec.phase_ticks
        self.stats = TaskStats()

    def due(self, tick: int) -> bool:
        return tick >= self.phase and (tick - self.phase) % self.period_ticks == 0


class Scheduler:
    """Runs a task table on a base tick from ``clock``.

    ``overrun_policy``: what a run longer than the task's budget does —
    ``count`` it, ``warn`` (count, log the first per task), or ``fault``
    (count and call ``on_fault``). ``late_policy`` (real time only): when a
    tick starts after the next deadline has already passed, ``skip`` drops the
    missed ticks and counts them, ``catch-up`` runs them back to back.
    A task that raises is counted and handed to ``on_task_error``; a tick hook that
    raises (a simulator's plant step, a recorder) is handed to ``on_hook_error`` and the
    tick goes on. Without a handler the exception propagates.
    """

    def __init__(
        self,
        clock: Clock,
        tasks: list[TaskSpec],
        base_tick_hz: float = 1000.0,
        overrun_policy: OverrunPolicy = "warn",
        late_policy: LatePolicy = "skip",
        on_fault: Callable[[str, str], None] | None = None,
        on_task_error: Callable[[str, BaseException], None] | None = None,
        on_hook_error: Callable[[str, BaseException], None] | None = None,
    ) -> None:
        if not base_tick_hz > 0:
            raise SchedulerError(f"base_tick_hz must be > 0, got {base_tick_hz}")
        self.clock = clock
        self.base_tick_hz = float(base_tick_hz)
        self.tick_ns = round(1e9 / base_tick_hz)
        self.overrun_policy = overrun_policy
        self.late_policy = late_policy
        self.on_fault = on_fault
        self.on_task_error = on_task_error
        self.on_hook_error = on_hook_error
        self._entries: list[_Entry] = []  # in priority order
        self._before: list[TickHook] = []
        self._after: list[TickHook] = []
        self.tick = 0
        self.skipped_ticks = 0
        self.tick_lateness_us = LogHistogram()
        self._t0_ns: int | None = None
        self.wall_s = 0.0
        for spec in tasks:
            self._add(spec)

    # ---- the table (fixed once built) ------------------------------------------
    def _add(self, spec: TaskSpec) -> None:
        if any(e.spec.name == spec.name for e in self._entries):
            raise SchedulerError(f"task '{spec.name}' is in the table twice", spec.name)
        if not spec.period_s > 0:
            raise SchedulerError(f"task '{spec.name}': period_s must be > 0, got {spec.period_s}", spec.name)
        ratio = spec.period_s * self.base_tick_hz
        ticks = round(ratio)
        if ticks < 1 or abs(ratio - ticks) > 1e-6 * max(1.0, ratio):
            raise SchedulerError(
                f"task '{spec.name}': period {spec.period_s * 1e3:g} ms is not a whole number of "
                f"base ticks ({1e3 / self.base_tick_hz:g} ms); pick a multiple or change scheduler.base_tick_hz",
                spec.name)
        if spec.budget_us <= 0:
            raise SchedulerError(f"task '{spec.name}': budget_us must be > 0, got {spec.budget_us}", spec.name)
        self._entries.append(_Entry(spec, ticks))
        # stable sort: equal priorities keep table order, as ArduPilot's table does
        self._entries.sort(key=lambda e: e.spec.priority)

    @property
    def tasks(self) -> list[TaskSpec]:
        return [e.spec for e in self._entries]

    def add_before_tick(self, hook: TickHook) -> None:
        """``hook(tick, now_ns)`` runs at the start of each tick, before the tasks."""
        self._before.append(hook)

    def add_after_tick(self, hook: TickHook) -> None:
        """``hook(tick, now_ns)`` runs after the tasks of each tick."""
        self._after.append(hook)

    # ---- running -------------------------------------------------------------
    @property
    def sim_time_s(self) -> float:
        return self.tick * self.tick_ns / 1e9

    def step(self) -> None:
        """Wait for the next tick's deadline, then run what is due, in priority order."""
        clock = self.clock
        if self._t0_ns is None:
            self._t0_ns = clock.now_ns()
        deadline = self._t0_ns + self.tick * self.tick_ns
        clock.sleep_until_ns(deadline)
        self.tick_lateness_us.add((clock.now_ns() - deadline) / 1e3)
        k = self.tick
        for hook in self._before:
            try:
                hook(k, deadline)
            except Exception as exc:  # noqa: BLE001 - a hook's failure is reported; the tick goes on
                self._hook_failed(hook, exc)
        for e in self._entries:
            if e.due(k):
                self._run(e, deadline)
        for hook in self._after:
            try:
                hook(k, deadline)
            except Exception as exc:  # noqa: BLE001 - as the before hooks: reported, the next tick comes
                self._hook_failed(hook, exc)
        self.tick += 1
        if clock.realtime and self.late_policy == "skip":
            behind = (clock.now_ns() - self._t0_ns) // self.tick_ns - self.tick
            if behind > 0:
                self.skipped_ticks += behind
                self.tick += behind

    def _run(self, e: _Entry, deadline: int) -> None:
        """One activation: its start lateness, its run time against its budget, and a crash handed on."""
        st, spec = e.stats, e.spec
        st.late_us.add((self.clock.now_ns() - deadline) / 1e3)
        t_start = time.perf_counter_ns()
        try:
            spec.run(deadline)
        except Exception as exc:
            st.errors += 1
            if self.on_task_error is None:
                raise
            self.on_task_error(spec.name, exc)
        dt_us = (time.perf_counter_ns() - t_start) / 1e3
        st.runs += 1
        st.run_us.add(dt_us)
        if dt_us > spec.budget_us:
            self._overrun(e, dt_us)
        else:
            st.consecutive = 0

    def _hook_failed(self, hook: TickHook, exc: Exception) -> None:
        if self.on_hook_error is None:
            raise exc
        self.on_hook_error(getattr(hook, "__qualname__", type(hook).__name__), exc)

    def _overrun(self, e: _Entry, dt_us: float) -> None:
        st = e.stats
        st.overruns += 1
        st.consecutive += 1
        # one overrun is usually the host preempting us; three in a row is the task
        if self.overrun_policy == "warn" and st.consecutive >= WARN_AFTER_CONSECUTIVE and not st.overrun_logged:
            st.overrun_logged = True
            log.warning("task %s overran %d times in a row (last %.0f us, budget %.0f us); "
                        "further overruns are counted in the summary, not logged",
                        e.spec.name, st.consecutive, dt_us, e.spec.budget_us)
        elif self.overrun_policy == "fault" and self.on_fault is not None:
            self.on_fault(e.spec.name, f"ran {dt_us:.0f} us, budget {e.spec.budget_us:.0f} us")

    def run(
        self,
        duration_s: float | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        on_progress: Callable[[float], None] | None = None,
        progress_every_ticks: int = 1000,
    ) -> None:
        """Tick until ``duration_s`` of clock time has passed or ``should_stop()``."""
        end_tick = None if duration_s is None else self.tick + round(duration_s * self.base_tick_hz)
        w0 = time.perf_counter()
        try:
            while (end_tick is None or self.tick < end_tick) and not should_stop():
                self.step()
                if on_progress is not None and self.tick % progress_every_ticks == 0:
                    on_progress(self.sim_time_s)
        finally:
            self.wall_s += time.perf_counter() - w0

    # ---- reporting -----------------------------------------------------------
    def run_us_totals(self) -> list[float]:
        """Each row's total run time so far in us, in table order (``tasks``): cheap enough to read every tick (a
        row whose total moved ran in between)."""
        return [e.stats.run_us.total for e in self._entries]

    def reports(self) -> list[TaskReport]:
        out = []
        for e in self._entries:
            st = e.stats
            out.append(TaskReport(
                name=e.spec.name, period_s=e.spec.period_s, priority=e.spec.priority,
                budget_us=e.spec.budget_us, runs=st.runs, overruns=st.overruns, errors=st.errors,
                run_us_p50=st.run_us.quantile(0.5), run_us_p99=st.run_us.quantile(0.99),
                run_us_max=st.run_us.max, late_us_p50=st.late_us.quantile(0.5),
                late_us_p99=st.late_us.quantile(0.99), late_us_max=st.late_us.max,
            ))
        return out
