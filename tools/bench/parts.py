"""Where a lockstep tick's CPU time goes, by part: each device, each plant, the buses, each task.

A run of its own (the timing wrappers would add to the other figures). Each
part is a *section*: its callable wrapped, for this run only, in two reads of
the thread CPU clock. Sections nest (a plant advances inside its device, a
device or a task's driver sends on the bus), and each figure is the section's
own time, the timed sections inside it taken out: the motor device's figure is
the emulator, the motor plant's is the plant, the CAN bus's is the wire, and
the motor task's is the task and its driver without the bus. The tasks are
wrapped through the profile's front door for harnesses (``extend``, before the
scheduler is built); what is left is the scheduler's own bookkeeping and hooks.

The rest (the scheduler, its tick hooks, what the wrappers do not cover) is split in two: the
scheduler's own bookkeeping, measured on the same task table with no-op rows (each row's due test,
its start lateness, the two clock reads around its run, its two statistics), and what is left: the
tick hooks (the firmware's clock check, the world's device loop), what no wrapper covers, and most of
the timing's residual. That residual is what the timed run took over a plain run of the same length
just before it in the same session (``plain_us_per_tick``): a wrapped call in the middle of a tick
costs more than the no-op calibration says, spread over the parts, most of it outside every section.

What cannot be wrapped is left in its caller: a compiled build's plant classes
(mypyc's native classes take no new attributes) count in their devices, and the
result lists them under ``not_wrapped``. The wrappers' own cost (calibrated on
a no-op, times the calls) is taken out of each section and of the total.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from firmware_py.config import load_config
from firmware_py.scheduler import Scheduler, TaskSpec
from sim_hal.clock import VirtualClock
from tools.runner import open_session

WARMUP_S = 0.2
_tt = time.thread_time_ns


class Sections:
    """Exclusive thread-CPU time of wrapped callables, nested."""

    def __init__(self) -> None:
        self.spent_ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[int] = []  # per open section: the time of the sections timed inside it so far

    def wrap(self, label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        self.spent_ns.setdefault(label, 0)
        self.calls.setdefault(label, 0)
        stack = self._stack

        def timed(*args: Any, **kwargs: Any) -> Any:
            stack.append(0)
            t = _tt()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = _tt() - t
                self.spent_ns[label] += dt - stack.pop()
                self.calls[label] += 1
                if stack:
                    stack[-1] += dt
        return timed


def _wrapper_cost_ns(samples: int = 2000, repeats: int = 7) -> float:
    """What one wrapped call adds to its caller's figure (two clock reads, the closure, the stack), measured on
    a no-op: the least of a few batches (a preempted batch is not the wrapper's cost)."""
    def plain() -> None:
        return None

    s = Sections()
    outer = s.wrap("outer", lambda: [inner() for _ in range(samples)])
    inner = s.wrap("inner", plain)
    best = float("inf")
    for _ in range(repeats):
        s.spent_ns["outer"] = 0
        outer()
        t = _tt()
        for _ in range(samples):
            plain()
        bare = _tt() - t
        best = min(best, (s.spent_ns["outer"] - bare) / samples)  # what the inner wrappers left in their caller
    return max(0.0, best)


def _switchable(run: Callable[[int], None], section: Callable[..., Any], timing: list[bool]) -> Callable[[int], None]:
    """A row's run that goes through its section while ``timing[0]`` is set (the breakdown's row wrapper)."""
    return lambda now_ns: (section if timing[0] else run)(now_ns)


def scheduler_bookkeeping_us(tasks: list[TaskSpec], base_tick_hz: float, ticks: int = 2000, repeats: int = 5) -> float:
    """The scheduler's own CPU time per tick (us) for this task table: the same rows (periods, priorities,
    budgets) with no-op runs behind the breakdown's row wrapper, on a virtual clock, no hooks; the least
    of a few batches (a preempted batch is not the scheduler's cost), the no-op calls' own cost included."""
    def noop(now_ns: int) -> None:
        return None

    timing = [False]
    sched = Scheduler(VirtualClock(), [replace(t, run=_switchable(noop, noop, timing)) for t in tasks],
                      base_tick_hz=base_tick_hz, overrun_policy="count")
    sched.run(ticks / base_tick_hz)  # warm
    best = float("inf")
    for _ in range(repeats):
        t = _tt()
        sched.run(ticks / base_tick_hz)
        best = min(best, (_tt() - t) / ticks)
    return best / 1e3


def _try_wrap(s: Sections, skipped: list[str], label: str, obj: Any, method: str) -> None:
    original = getattr(obj, method)
    try:
        setattr(obj, method, original)  # a compiled (native) class refuses: its time stays in its caller
    except (AttributeError, TypeError):
        skipped.append(label)
        return
    setattr(obj, method, s.wrap(label, original))


def _install(s: Sections, session: Any, skipped: list[str]) -> None:
    """The sections of a simulated robot: its devices, its plants, its CAN ends and serial lines."""
    fw, world = session.firmware, session.world
    for d in world.devices:
        _try_wrap(s, skipped, f"device {d.name}", d, "step")
        plant = getattr(d, "plant", None)  # an emulator with its plant (the motor)
        if plant is not None:
            _try_wrap(s, skipped, f"plant {d.name}", plant, "advance")
    tail = getattr(world, "tail", None)
    if tail is not None:
        for m in ("advance_to", "measure"):
            _try_wrap(s, skipped, "plant tail", tail, m)
    if getattr(world, "tank", None) is not None:
        _try_wrap(s, skipped, "plant tank", world.tank, "advance")
    seen: set[int] = set()
    for name in world.ports.names("can"):
        for end in (fw.ports.can(name), *[getattr(d, "bus", None) for d in world.devices]):
            if end is not None and id(end) not in seen:
                seen.add(id(end))
                for m in ("send", "recv"):
                    _try_wrap(s, skipped, "bus can", end, m)
    for name in world.ports.names("serial"):
        for end in (fw.ports.serial(name), getattr(fw.ports.serial(name), "peer", None)):
            if end is not None:
                for m in ("read", "write"):
                    _try_wrap(s, skipped, "bus serial", end, m)


def breakdown(profile: str, seconds: float) -> dict[str, Any]:
    """Where a tick's CPU time goes (see the module docstring), us per tick."""
    cfg = load_config(None, profile=profile)
    s = Sections()
    skipped: list[str] = []
    timing = [False]

    def timed_rows(ctx: Any, built: Any) -> None:
        """Each row's ``run`` in a section (before the scheduler is built: the front door for a harness)."""
        for i, spec in enumerate(built.tasks):
            run = spec.run
            section = s.wrap(f"task {spec.name}", run)
            built.tasks[i] = replace(spec, run=_switchable(run, section, timing))

    session = open_session(cfg, hal="sim", extend=timed_rows)
    fw = session.firmware
    try:
        fw.run(WARMUP_S)
        c0 = _tt()
        fw.run(seconds)  # plain: what the tick costs without the wrappers
        plain_ns = _tt() - c0
        plain_ticks = round(seconds * fw.scheduler.base_tick_hz)
        _install(s, session, skipped)
        timing[0] = True
        t0 = fw.scheduler.tick
        c0 = _tt()
        fw.run(seconds)
        total_ns = _tt() - c0
        ticks = fw.scheduler.tick - t0
        table, tick_hz = fw.scheduler.tasks, fw.scheduler.base_tick_hz
    finally:
        session.close()
    bookkeeping = scheduler_bookkeeping_us(table, tick_hz)
    cost = _wrapper_cost_ns()
    groups: dict[str, dict[str, float]] = {"device": {}, "plant": {}, "bus": {}, "task": {}}
    for k, v in s.spent_ns.items():
        kind, _, name = k.partition(" ")
        groups[kind][name] = round((v - cost * s.calls[k]) / ticks / 1e3, 2)
    total = (total_ns - cost * sum(s.calls.values())) / ticks / 1e3
    rest = total - sum(v for g in groups.values() for v in g.values())
    plain = plain_ns / plain_ticks / 1e3
    residual = max(0.0, total - plain)
    return {"profile": profile, "ticks": ticks, "total_us_per_tick": round(total, 2),
            "devices_us_per_tick": groups["device"], "plants_us_per_tick": groups["plant"],
            "bus_us_per_tick": groups["bus"], "tasks_us_per_tick": groups["task"], "rest_us_per_tick": round(rest, 2),
            "plain_us_per_tick": round(plain, 2), "scheduler_us_per_tick": round(bookkeeping, 2),
            "wrapper_residual_us_per_tick": round(residual, 2),
            "hooks_and_rest_us_per_tick": round(rest - bookkeeping, 2),
            "wrapper_cost_ns_per_call": round(cost, 1), "not_wrapped": sorted(set(skipped)),
            "method": "thread CPU time of each wrapped call (a device's step, a plant's advance and measure, a bus "
                      "end's send and recv, a serial end's read and write, a task's run), the timed calls inside it "
                      "taken out, the wrappers' own cost (calibrated on a no-op) taken out of each and of the total; "
                      "rest: the scheduler, its hooks and what the wrappers do not cover; of it, scheduler: the scheduler's "
                      "bookkeeping, measured on the same table with no-op rows; hooks_and_rest: the rest less that; "
                      "wrapper_residual: the timed run's tick less a plain run's (plain_us_per_tick, the same session "
                      "just before), spread over the parts, most of it in hooks_and_rest"}
