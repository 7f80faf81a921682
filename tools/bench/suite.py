"""One benchmark run: every part, its headline figures, the goals, the machine."""
from __future__ import annotations

import logging
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from firmware_py.config import load_config
from tools import build_info
from tools.bench import cyclic, goals, lockstep, machine, other_build, parts, process, rtloop, startup
from tools.bench.dist import summarize, summarize_histogram
from tools.bench.headline import headline
from tools.bench.live import Live

log = logging.getLogger(__name__)

PARTS: tuple[str, ...] = ("rtloop", "tickcpu", "lockstep", "recorder", "parser", "can", "bridge", "telemetry", "flood",
                         "memory", "startup", "sweep")
RATES_HZ: tuple[int, ...] = (1000, 500)


@dataclass(frozen=True, slots=True)
class Plan:
    """How long each part runs (seconds of its own clock)."""

    quick: bool
    rt_seconds: dict[int, float]  # per variant and rate, all rounds together
    rt_rounds: int
    tick_cpu_s: float
    lockstep_s: float
    lockstep_repeats: int
    telemetry_s: float
    memory_s: float
    recorder_s: float = 2.0  # per variant and round
    recorder_rounds: int = 3
    fifo_priority: int | None = None


QUICK = Plan(True, {1000: 2.0, 500: 1.0}, 2, 3.0, 4.0, 3, 10.0, 3.0, 1.0, 2)
FULL = Plan(False, {1000: 10.0, 500: 6.0}, 4, 10.0, 15.0, 3, 30.0, 5.0, 2.0, 5)
LOOP_VARIANTS = ("trivial", "trivial_nospin", "dolphin")


def _loop_figures(run: rtloop.LoopRun) -> dict[str, Any]:
    return {**summarize(run.late_us), "skipped": run.skipped, "ticks": run.ticks, "spin_us": run.spin_us,
            "cpu_fraction": round(run.cpu_s / run.wall_s, 3) if run.wall_s > 0 else None}


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or not b else round(a / b, 3)


def run_rtloop(plan: Plan, live: Live) -> dict[str, Any]:
    """Both rates: cyclictest and our loops in interleaved rounds, so they share the machine's load."""
    spin = load_config(None, profile="dolphin").scheduler.spin_us
    out: dict[str, Any] = {"policy": "SCHED_FIFO" if plan.fifo_priority else "SCHED_OTHER", "rates": {}}
    old = rtloop.set_fifo(plan.fifo_priority) if plan.fifo_priority else None
    try:
        for rate in RATES_HZ:
            ticks = max(1, round(plan.rt_seconds[rate] * rate / plan.rt_rounds))
            seconds = ticks / rate
            dolphin_cfg = rtloop.config_at("dolphin", rate)
            loops = {v: rtloop.LoopRun(rate, spin if v != "trivial_nospin" else 0) for v in LOOP_VARIANTS}
            cyc_runs: list[cyclic.CyclicRun] = []
            cyc_error: str | None = None
            for k in range(plan.rt_rounds):
                tag = f"{rate} Hz round {k + 1}/{plan.rt_rounds}"
                if cyc_error is None:
                    live.stage(f"cyclictest {tag}", seconds)
                    try:
                        cyc_runs.append(cyclic.run(round(1e6 / rate), ticks, plan.fifo_priority))
                    except cyclic.CyclictestUnavailable as exc:
                        cyc_error = str(exc)
                for v in LOOP_VARIANTS:
                    p = live.stage(f"loop {v} {tag}", seconds)
                    if v == "dolphin":
                        r = rtloop.dolphin(rate, ticks, spin, dolphin_cfg, progress=p)
                    else:
                        r = rtloop.trivial(rate, ticks, loops[v].spin_us, progress=p)
                    loops[v].add(r)
            res: dict[str, Any] = {"interval_us": round(1e6 / rate), "rounds": plan.rt_rounds,
                                   "loops": {v: _loop_figures(r) for v, r in loops.items()}}
            if cyc_runs and cyc_error is None:
                m = cyclic.merge(cyc_runs)
                res["cyclictest"] = {**summarize_histogram(m.counts, m.overflows, m.max_us), "missed": cyclic.missed(m),
                                     "reported_min_us": m.min_us, "reported_avg_us": m.avg_us,
                                     "reported_max_us": m.max_us}
                c = res["cyclictest"]
                res["ratios"] = {v: {q: _ratio(f[q], c[q]) for q in ("p50", "p99", "p99_9", "max")}
                                 for v, f in res["loops"].items()}
            else:
                res["cyclictest"] = None
                res["cyclictest_reason"] = cyc_error or "cyclictest did not run"
            out["rates"][str(rate)] = res
    finally:
        if old is not None:
            rtloop.set_fifo(None)
    return out


def run_tickcpu(plan: Plan, live: Live) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for profile in ("dolphin", "mfc-fish"):
        out[profile] = lockstep.tick_cpu(profile, plan.tick_cpu_s, live.stage(f"tick CPU {profile}", plan.tick_cpu_s))
    out["breakdown"] = {}
    for profile in ("dolphin", "mfc-fish"):
        live.stage(f"where the time goes, {profile}")
        out["breakdown"][profile] = parts.breakdown(profile, plan.tick_cpu_s / 2)
    out["clock_overhead_us"] = lockstep.clock_overhead_us()
    return out


def run_lockstep(plan: Plan, live: Live) -> dict[str, Any]:
    """Both profiles in the running build; with the compiled build running, both again in pure Python (a child)."""
    build = build_info.describe()
    out: dict[str, Any] = {"build": build}
    for profile in ("dolphin", "mfc-fish"):
        p = live.stage(f"lockstep {profile} (median of {plan.lockstep_repeats}, {build['build']})", plan.lockstep_s)
        out[profile] = lockstep.speed(profile, plan.lockstep_s, plan.lockstep_repeats, p)
    if build["build"] == "pure":
        out["compiled_reason"] = ("the compiled build is not installed here: scripts/setup.sh compiled (mypy and a C "
                                  "compiler; docs/benchmarks.md says what it costs)")
        return out
    pure: dict[str, Any] = {}
    try:
        for profile in ("dolphin", "mfc-fish"):
            live.stage(f"lockstep {profile}, pure Python in a child", ticker=True)
            pure[profile] = other_build.speed_in_child(True, profile, plan.lockstep_s, plan.lockstep_repeats,
                                                       tick_cpu_s=plan.tick_cpu_s if profile == "dolphin" else 0.0)
        out["pure"] = pure
    except (RuntimeError, OSError, ValueError, subprocess.SubprocessError) as exc:
        out["pure_reason"] = f"the pure-Python child failed: {exc}"
    return out


def run_recorder(plan: Plan, live: Live) -> dict[str, Any]:
    from tools.bench import recorder

    return recorder.run(plan.recorder_s, plan.recorder_rounds, progress=live.stage)


def run_parser(plan: Plan, live: Live) -> dict[str, Any]:
    from tools.bench import jy901_parser

    live.stage("JY901 parser")
    return jy901_parser.run(plan.quick)


def run_can(plan: Plan, live: Live) -> dict[str, Any]:
    from tools.bench import can_driver

    live.stage("CAN driver + emulator", ticker=True)
    return can_driver.run(plan.quick)


def run_bridge(plan: Plan, live: Live) -> dict[str, Any]:
    from tools.bench import bridge

    live.stage("CAN round trip through the socketcand bridge (loopback, veth)", ticker=True)
    return bridge.run(plan.quick)


def run_telemetry(plan: Plan, live: Live) -> dict[str, Any]:
    live.stage(f"telemetry: caudal run --mavlink, {plan.telemetry_s:g} s simulated", ticker=True)
    return process.telemetry(plan.telemetry_s)


def run_flood(plan: Plan, live: Live) -> dict[str, Any]:
    from tools import bench_flood

    live.stage("MAVLink link under a 10,000 datagrams/s flood", ticker=True)
    return bench_flood.run(plan.quick)


def run_memory(plan: Plan, live: Live) -> dict[str, Any]:
    live.stage("memory: caudal run --profile mfc-fish", ticker=True)
    return {"mfc-fish": process.memory("mfc-fish", plan.memory_s, link=False)}


def run_startup(plan: Plan, live: Live) -> dict[str, Any]:
    live.stage("start-up: caudal run to its first tick, jog motor --stop to its frame", ticker=True)
    return startup.run(machine.host_ns_per_iteration(), repeats=3 if plan.quick else 5)


def run_sweep(plan: Plan, live: Live) -> dict[str, Any]:
    from tools.bench import sweep

    live.stage("thrust study: 36-point grid, 2 workers; then Dask, 1 worker against 2", ticker=True)
    return sweep.run(plan.quick)


RUNNERS: dict[str, Callable[[Plan, Live], dict[str, Any]]] = {
    "rtloop": run_rtloop, "tickcpu": run_tickcpu, "lockstep": run_lockstep, "recorder": run_recorder,
    "parser": run_parser, "can": run_can, "bridge": run_bridge, "telemetry": run_telemetry, "flood": run_flood,
    "memory": run_memory, "startup": run_startup, "sweep": run_sweep,
}
#: the stages each part shows in the live line
STAGES = {"rtloop": lambda p: len(RATES_HZ) * p.rt_rounds * (1 + len(LOOP_VARIANTS)), "tickcpu": lambda p: 4,
           "lockstep": lambda p: 4, "recorder": lambda p: 7 * p.recorder_rounds + 1, "parser": lambda p: 1,
           "can": lambda p: 1, "bridge": lambda p: 1, "telemetry": lambda p: 1, "flood": lambda p: 1,
           "memory": lambda p: 1, "startup": lambda p: 1, "sweep": lambda p: 1}


def run_suite(plan: Plan, parts: tuple[str, ...] = PARTS, live: Live | None = None) -> dict[str, Any]:
    """Run ``parts`` of the benchmark; a part that fails gives nulls with its reason, the rest still run."""
    unknown = [p for p in parts if p not in RUNNERS]
    if unknown:
        raise ValueError(f"unknown bench part(s) {', '.join(unknown)}; parts are {', '.join(PARTS)}")
    live = live or Live(sum(STAGES[p](plan) for p in parts), enabled=False)
    result: dict[str, Any] = {"quick": plan.quick, "parts_run": list(parts), "machine": machine.describe(),
                              "details": {}, "errors": {}}
    host_start = machine.host_ns_per_iteration()
    t0 = time.perf_counter()
    try:
        for part in parts:
            try:
                result["details"][part] = RUNNERS[part](plan, live)
            except Exception as exc:
                log.debug("bench part %s failed", part, exc_info=True)
                result["errors"][part] = f"{type(exc).__name__}: {exc}"
    finally:
        live.close()
    result["elapsed_s"] = round(time.perf_counter() - t0, 1)
    result["machine"]["load_average_1min_end"] = machine.load_average()
    host_end = machine.host_ns_per_iteration()
    # SPEC §8: CPU figures are normalised to the 70 ns reference host with the host speed of this run
    result["machine"].update(host_ns_per_iteration=min(host_start, host_end), host_ns_start=host_start,
                             host_ns_end=host_end)
    result.update(headline(result))
    result["goals"] = [g.as_dict() for g in goals.evaluate(result)]
    result["goals_met"] = sum(1 for g in result["goals"] if g["met"] is True)
    result["goals_missed"] = sum(1 for g in result["goals"] if g["met"] is False)
    result["goals_not_measured"] = sum(1 for g in result["goals"] if g["met"] is None)
    return result


def with_fifo(plan: Plan, priority: int | None) -> Plan:
    return replace(plan, fifo_priority=priority)
