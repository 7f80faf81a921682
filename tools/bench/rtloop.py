"""Our real-time loop: :class:`~firmware_py.scheduler.Scheduler` on :class:`~hal.clock.MonotonicClock`.

Two task sets at a base rate (1 kHz, 500 Hz): a trivial task (the loop itself),
and the full dolphin firmware on the simulated robot paced to the wall clock
(what ``caudal run --realtime`` does, without SCHED_FIFO unless asked: the same
policy as the cyclictest run it is compared with). The figure is each tick's
start lateness, the time the tick's first code runs minus its deadline (what
cyclictest measures after its wake-up), taken by a before-tick hook that runs
right after the scheduler's own wait (for the dolphin, after the firmware's
clock check, under 1 µs), and the deadlines the loop skipped because it was
more than a tick behind (``late_policy = skip``).
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from firmware_py.config import RobotConfig, load_config, parse_config
from firmware_py.firmware import Firmware
from firmware_py.scheduler import Scheduler, TaskSpec
from hal.clock import MonotonicClock
from sim_hal.world import SimWorld
from tools.runner import Session, open_session

Progress = Callable[[float], None]


@dataclass
class LoopRun:
    """Start lateness samples (µs) and skipped deadlines of one or more runs of a loop."""

    rate_hz: float
    spin_us: int
    late_us: list[float] = field(default_factory=list)
    skipped: int = 0
    ticks: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def add(self, other: LoopRun) -> None:
        self.late_us += other.late_us
        self.skipped += other.skipped
        self.ticks += other.ticks
        self.wall_s += other.wall_s
        self.cpu_s += other.cpu_s


def config_at(profile: str, rate_hz: float) -> RobotConfig:
    """The profile's default configuration at base rate ``rate_hz``: rows shorter than a tick, or not
    a whole number of ticks, get the nearest whole number of ticks (at least one)."""
    base = load_config(None, profile=profile)
    if math.isclose(rate_hz, base.scheduler.base_tick_hz):
        return base
    probe = open_session(base, hal="sim")
    try:
        rows = [(t.name, t.period_s) for t in probe.firmware.scheduler.tasks]
    finally:
        probe.close()
    tick_ms = 1e3 / rate_hz
    tasks = {}
    for name, period_s in rows:
        n = period_s * 1e3 / tick_ms
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            tasks[name] = {"period_ms": max(1, round(n)) * tick_ms}
    return parse_config({"robot": {"profile": profile}, "scheduler": {"base_tick_hz": float(rate_hz)}, "tasks": tasks})


def _timed(sched: Scheduler, run: LoopRun, ticks: int, progress: Progress | None) -> None:
    w0, c0 = time.perf_counter(), time.process_time()
    sched.run(duration_s=ticks / sched.base_tick_hz, on_progress=progress,
              progress_every_ticks=max(1, round(sched.base_tick_hz / 10)))
    run.wall_s += time.perf_counter() - w0
    run.cpu_s += time.process_time() - c0
    run.skipped += sched.skipped_ticks
    run.ticks += ticks


def trivial(rate_hz: float, ticks: int, spin_us: int, progress: Progress | None = None) -> LoopRun:
    """The loop alone: one task that does nothing, every tick."""
    clock = MonotonicClock(spin_ns=spin_us * 1000)
    out = LoopRun(rate_hz, spin_us)
    sched = Scheduler(clock, [TaskSpec("noop", 1.0 / rate_hz, 0, 1e6, lambda now_ns: None)],
                      base_tick_hz=rate_hz, overrun_policy="count")
    now, late = clock.now_ns, out.late_us
    sched.add_before_tick(lambda tick, deadline_ns: late.append((now() - deadline_ns) / 1e3))
    _timed(sched, out, ticks, progress)
    return out


def dolphin(rate_hz: float, ticks: int, spin_us: int, config: RobotConfig | None = None,
            progress: Progress | None = None) -> LoopRun:
    """The full dolphin firmware against the simulated robot in real time (devices step in the tick)."""
    cfg = config or config_at("dolphin", rate_hz)
    cfg = dataclasses.replace(cfg, scheduler=dataclasses.replace(cfg.scheduler, spin_us=spin_us))
    world = SimWorld(cfg, "dolphin", realtime=True)
    out = LoopRun(rate_hz, spin_us)
    try:
        fw = Firmware(cfg, world.ports, "dolphin")
    except Exception:
        world.ports.close()
        world.close()
        raise
    session = Session(fw, world, "sim", True)
    try:
        clock, late = world.ports.clock, out.late_us
        now = clock.now_ns
        fw.scheduler.add_before_tick(lambda tick, deadline_ns: late.append((now() - deadline_ns) / 1e3))
        fw.scheduler.add_before_tick(world.step)
        fw.start()
        _timed(fw.scheduler, out, ticks, progress)
    finally:
        session.close()
    return out


def set_fifo(priority: int | None) -> int | None:
    """Switch this process to SCHED_FIFO at ``priority`` (None: SCHED_OTHER); returns the old policy."""
    old = os.sched_getscheduler(0)
    try:
        if priority is None:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        raise PermissionError(f"SCHED_FIFO at priority {priority} refused ({exc}): run as root or with "
                              "CAP_SYS_NICE, or leave out --fifo") from None
    return old
