"""Running a sweep: the simulated points on a campaign backend, or the real rig one point after another."""
from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from firmware_py.config import RobotConfig
from tools.campaign import Item, LocalBackend, ResultStore, run_campaign
from tools.campaign.engine import Backend, Outcome, Result
from tools.sweep.point import Plan, Point, PointError, measure, point_seed, run_point


def is_done(result: Result) -> bool:
    """A stored point counts as done when it was measured; a failed one is run again on resume."""
    return result.get("status") == "ok"


class Live:
    """The live line on stderr: points done of all, failed, elapsed and left, the last result."""

    def __init__(self, total: int, skipped: int, enabled: bool) -> None:
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.failed = 0
        self.t0 = time.perf_counter()

    def __call__(self, item: Item, res: Result | None, done: int, todo: int) -> None:
        if res is None or res.get("status") != "ok":
            self.failed += 1
        if not self.enabled:
            return
        wall = time.perf_counter() - self.t0
        left = wall / done * (todo - done) if done else 0.0
        last = (f"{res['thrust_mean_n']:.2f} N, |T_x| {res['pitch_moment_abs_mean_nm']:.2f} N m"
                if res is not None and res.get("status") == "ok" else "failed")
        point: Point = item.args[1]
        sys.stderr.write(f"\rsweep: {done + self.skipped}/{self.total} points ({self.failed} failed, {self.skipped} "
                         f"from before), {wall:.0f} s, ~{left:.0f} s left; {point.label()}: {last}\x1b[K")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()


def sweep_sim(table: dict[str, Any], points: list[Point], plan: Plan, out: Path, backend: Backend,
              faults: tuple[str, ...], progress: bool) -> Outcome:
    store = ResultStore(out)
    # longest first (the simulated time of a point is its cycles over its frequency): the workers then finish
    # together instead of one of them running a slow 0.5 Hz point alone at the end
    ordered = sorted(points, key=lambda p: -sim_seconds(p, plan))
    items = [Item(p.key, (table, p, plan, faults)) for p in ordered]
    skipped = sum(1 for it in items if (r := store.get(it.key)) is not None and is_done(r))
    live = Live(len(items), skipped, progress)
    try:
        return run_campaign(run_point, items, store, backend, on_result=live, done=is_done)
    finally:
        live.close()


def sim_seconds(point: Point, plan: Plan) -> float:
    """How much simulated time a point takes: its rest, then its settle and measured cycles."""
    return plan.rest_s + (plan.settle_cycles + plan.measure_cycles) / point.freq_hz


def sweep_real(session: Any, points: list[Point], plan: Plan, out: Path, progress: bool,
               stop: Callable[[], bool]) -> Outcome:
    """The real rig: one session, every point in turn from rest, a rest between points. Any fault that asks
    for a safe stop (the firmware's own safety chain), or a signal, ends the sweep; what was measured is kept."""
    store = ResultStore(out)
    fw = session.firmware
    plan = replace(plan, until_still=True)  # a real tail is zeroed only once it is still, whatever moved it
    todo = [p for p in points if not ((r := store.get(p.key)) is not None and is_done(r))]
    live = Live(len(points), len(points) - len(todo), progress)
    t0 = time.perf_counter()
    ran = 0
    errors: dict[str, str] = {}
    try:
        for i, p in enumerate(todo):
            if stop() or fw.should_stop():
                break
            try:
                res = measure(session, p, plan, trace=p.key in plan.trace)
            except PointError as exc:
                res = {"status": "failed", "reason": str(exc)}
            res = {**asdict(p), "key": p.key, "seed": point_seed(p, plan.base_seed), **res}
            store.add(p.key, res)
            ran += 1
            live(Item(p.key, (None, p)), res, i + 1, len(todo))
            if fw.should_stop():
                break
            rest_end = fw.scheduler.tick + round(plan.rest_s * fw.scheduler.base_tick_hz)
            while fw.scheduler.tick < rest_end and not (stop() or fw.should_stop()):
                fw.scheduler.step()
    finally:
        live.close()
    results = {p.key: r for p in points if (r := store.get(p.key)) is not None}
    return Outcome(results, ran, len(points) - len(todo), errors, time.perf_counter() - t0)


def stored_points(out: Path) -> list[tuple[Point, Result]]:
    """Every point stored in ``out`` with its result: this run's and those of earlier runs into it (on the real rig,
    the other conditions, measured with the rig rebuilt)."""
    names = ("freq_hz", "amp_deg", "dir_deg", "joint", "fluke")
    return [(Point(*(r[n] for n in names)), r) for _, r in ResultStore(out).items() if all(n in r for n in names)]


def local_backend(workers: int | None) -> LocalBackend:
    return LocalBackend(workers or os.cpu_count() or 1)


def base_table(cfg: RobotConfig) -> dict[str, Any]:
    from firmware_py.config.schema import to_table

    t = to_table(cfg)
    t["plant"] = dict(cfg.plant)
    return t
