"""The flat headline figures of a bench result (the ``--json`` contract), each null with a reason when missing.

Contract keys (other checks rely on them): ``tick_cpu_us_p50`` (dolphin),
``lockstep_speedup`` (dolphin, 1 kHz), ``parser_frames_per_s``,
``can_frames_per_s``, ``can_lost``, ``telemetry_budget_fraction`` (9600 baud)
and ``lateness_ratio_p50`` (our loop's p50 over cyclictest's at 1 kHz).
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tools.bench.machine import REFERENCE_HOST_NS

CONTRACT_KEYS: tuple[str, ...] = ("tick_cpu_us_p50", "lockstep_speedup", "parser_frames_per_s", "can_frames_per_s",
                                  "can_lost", "telemetry_budget_fraction", "lateness_ratio_p50")


def _part(result: dict[str, Any], part: str) -> tuple[dict[str, Any] | None, str]:
    d = result["details"].get(part)
    if d is not None:
        return d, ""
    if part in result["errors"]:
        return None, f"the {part} part failed: {result['errors'][part]}"
    return None, f"the {part} part was not run (caudal bench --only ...)"


def _rt(d: dict[str, Any]) -> dict[str, Any]:
    r = d["rates"].get("1000")
    out: dict[str, Any] = {}
    if r is None:
        return {"lateness_ratio_p50": None, "lateness_ratio_p50_reason": "no 1 kHz figures"}
    loop = r["loops"]["trivial"]
    out["loop_late_us_p50"] = loop["p50"]
    out["loop_late_us_p99"] = loop["p99"]
    out["loop_skipped_deadlines"] = loop["skipped"]
    out["loop_dolphin_late_us_p50"] = r["loops"]["dolphin"]["p50"]
    out["loop_dolphin_skipped_deadlines"] = r["loops"]["dolphin"]["skipped"]
    c = r.get("cyclictest")
    if c is None:
        out.update(cyclictest_late_us_p50=None, lateness_ratio_p50=None, lateness_ratio_p99=None,
                   lateness_ratio_p50_dolphin=None, lateness_ratio_p50_reason=r.get("cyclictest_reason"))
        return out
    out["cyclictest_late_us_p50"] = c["p50"]
    out["cyclictest_late_us_p99"] = c["p99"]
    out["cyclictest_missed_deadlines"] = c["missed"]
    ratios = r["ratios"]
    out["lateness_ratio_p50"] = ratios["trivial"]["p50"]
    out["lateness_ratio_p99"] = ratios["trivial"]["p99"]
    out["lateness_ratio_p50_dolphin"] = ratios["dolphin"]["p50"]
    if out["lateness_ratio_p50"] is None:
        out["lateness_ratio_p50_reason"] = "cyclictest's p50 is 0 us (below its 1 us resolution): no ratio"
    return out


def _tickcpu(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for profile, suffix in (("dolphin", ""), ("mfc-fish", "_mfc")):
        t = d[profile]
        fw, tot = t["firmware_us"], t["total_with_sim_us"]
        out[f"tick_cpu_us_p50{suffix}"] = fw["hyperperiod_mean"]["p50"]
        out[f"tick_cpu_us_per_tick_p50{suffix}"] = fw["per_tick"]["p50"]
        out[f"tick_cpu_us_per_tick_p99{suffix}"] = fw["per_tick"]["p99"]
        out[f"tick_cpu_us_heaviest_tick_p50{suffix}"] = fw["heaviest_tick_p50"]
        out[f"tick_cpu_with_sim_us_p50{suffix}"] = tot["hyperperiod_mean"]["p50"]
    out["tick_cpu_definition"] = ("thread CPU time of the firmware's tasks (the simulator's devices excluded) per 1 ms "
                                  "tick, averaged over each task-table cycle (10 ms), median over cycles")
    return out


def normalised(r: dict[str, Any]) -> dict[str, Any]:
    """SPEC §8: a time x 70 / host_ns, a rate x host_ns / 70, with the host speed of the same run."""
    host = (r.get("machine") or {}).get("host_ns_per_iteration")
    if not host:
        return {}
    k = REFERENCE_HOST_NS / host
    out: dict[str, Any] = {}
    for key in ("tick_cpu_us_p50", "tick_cpu_us_p50_mfc", "tick_cpu_us_p50_pure", "recorder_added_us_p50",
                "recorder_lockstep_added_us_p50", "recorder_take_us_per_tick",
                "live_added_us_p50", "live_slow_added_us_p50", "live_dead_added_us_p50"):
        if r.get(key) is not None:
            out[f"{key}_normalised"] = round(r[key] * k, 2)
    for key in ("lockstep_speedup", "lockstep_speedup_mfc", "lockstep_speedup_pure", "lockstep_speedup_mfc_pure",
                "lockstep_speedup_compiled", "lockstep_speedup_mfc_compiled"):
        if r.get(key) is not None:
            out[f"{key}_normalised"] = round(r[key] / k, 2)
    return out


def _lockstep(d: dict[str, Any]) -> dict[str, Any]:
    """The running build's figures, and each build's: pure Python and compiled (the other one from a child)."""
    dol, mfc = d["dolphin"], d["mfc-fish"]
    build = (d.get("build") or {}).get("build", "pure")
    out: dict[str, Any] = {"lockstep_speedup": dol["speedup"], "lockstep_speedup_cpu": dol["speedup_cpu"],
                           "lockstep_speedup_mfc": mfc["speedup"], "lockstep_speedup_cpu_mfc": mfc["speedup_cpu"],
                           "lockstep_build": build}
    pure = d if build == "pure" else d.get("pure")
    for key, profile in (("lockstep_speedup_pure", "dolphin"), ("lockstep_speedup_mfc_pure", "mfc-fish")):
        out[key] = pure[profile]["speedup"] if pure else None
        if not pure:
            out[f"{key}_reason"] = d.get("pure_reason", "the pure-Python child did not run")
    if build != "pure":  # the tick-CPU goal is pure Python's: the child measured it
        out["tick_cpu_us_p50_pure"] = (pure or {}).get("dolphin", {}).get("tick_cpu_us_p50")
    out["lockstep_speedup_compiled"] = dol["speedup"] if build != "pure" else None
    out["lockstep_speedup_mfc_compiled"] = mfc["speedup"] if build != "pure" else None
    if build == "pure":
        out["lockstep_speedup_compiled_reason"] = d.get("compiled_reason", "the compiled build is not installed")
    return out


def _recorder(d: dict[str, Any]) -> dict[str, Any]:
    v = d["variants"]
    rt = v["rt_log"]
    return {"recorder_added_us_p50": rt["added_us"], "recorder_lockstep_added_us_p50": v["log"]["added_us"],
            "recorder_writer_us_per_tick": rt["other_threads_us_per_tick"],
            "recorder_take_us_per_tick": (d.get("writer") or {}).get("take_us_per_tick"),
            "recorder_dropped": rt["dropped_records"], "recorder_rt_skipped": rt["skipped_ticks"],
            "recorder_rt_skipped_without": v["rt_off"]["skipped_ticks"], "recorder_rt_ticks": rt["ticks"],
            "live_added_us_p50": v["live"]["added_us"], "live_slow_added_us_p50": v["live_slow"]["added_us"],
            "live_dead_added_us_p50": v["live_dead"]["added_us"]}


def _parser(d: dict[str, Any]) -> dict[str, Any]:
    runs = d.get("runs", {})
    return {"parser_frames_per_s": d["frames_per_s"], "parser_line_frames_per_s": d.get("line_frames_per_s_921600"),
            "parser_all_frames_recovered": all(r.get("all_frames_recovered", False) for r in runs.values())}


def _can(d: dict[str, Any]) -> dict[str, Any]:
    tp, cl = d["throughput"], d["closed_loop_1khz"]
    lost = sum(r["lost_replies"] + r["unanswered"] for r in tp + cl)
    return {"can_frames_per_s": min(r["frames_per_s"] for r in tp), "can_lost": lost,
            "can_interfaces": [r["interface"] for r in tp],
            "can_line_frames_per_s_worst_stuffing": d["physical"]["can_8byte_frames_per_s_worst_stuffing"],
            "can_line_frames_per_s_no_stuffing": d["physical"]["can_8byte_frames_per_s_no_stuffing"]}


def _bridge(d: dict[str, Any]) -> dict[str, Any]:
    lo, ve = d["loopback"], d.get("veth")
    out = {"bridge_added_us_p50": lo["added_us_p50"], "bridge_added_us_p99": lo["added_us_p99"],
           "bridge_round_trip_us_p99": lo["through_us"]["p99"], "bridge_host_ns_per_iteration": d["host_ns_per_iteration"],
           "bridge_added_us_p50_normalised": lo["added_us_p50_normalised"],
           "bridge_added_us_p99_normalised": lo["added_us_p99_normalised"]}
    for k in ("added_us_p50", "added_us_p99", "added_us_p50_normalised", "added_us_p99_normalised"):
        out[f"bridge_veth_{k}"] = ve[k] if ve else None
    if not ve:
        out["bridge_veth_added_us_p50_reason"] = d.get("veth_reason", "not measured")
    return out


def _telemetry(d: dict[str, Any]) -> dict[str, Any]:
    return {"telemetry_budget_fraction": d["fraction_peak_1s"], "telemetry_mean_fraction": d["fraction_mean"],
            "telemetry_bytes_per_s_peak": d["tx_bytes_per_s_peak_1s"],
            "telemetry_bytes_per_s_mean": d["tx_bytes_per_s_mean"], "rss_mib": d["maxrss_mib"]}


def _memory(d: dict[str, Any]) -> dict[str, Any]:
    return {"rss_mib_mfc": d["mfc-fish"]["maxrss_mib"]}


def _startup(d: dict[str, Any]) -> dict[str, Any]:
    out = {"startup_host_ns_per_iteration": d["host_ns_per_iteration"],
           "run_first_tick_ms": d["run_first_tick"]["best_ms"],
           "run_first_tick_ms_normalised": d["run_first_tick"]["best_ms_normalised"],
           "jog_stop_no_bus_ms": d["jog_stop_no_bus"]["best_ms"],
           "jog_stop_no_bus_ms_normalised": d["jog_stop_no_bus"]["best_ms_normalised"]}
    f = d.get("jog_stop_frame")
    if f is None:
        out.update(jog_stop_frame_ms=None, jog_stop_frame_ms_normalised=None,
                   jog_stop_frame_ms_normalised_reason=d.get("jog_stop_frame_reason", "not measured"))
    else:
        out.update(jog_stop_frame_ms=f["best_ms"], jog_stop_frame_ms_normalised=f["best_ms_normalised"])
    return out


def _sweep(d: dict[str, Any]) -> dict[str, Any]:
    g = d["grid36"]
    dk = d.get("dask")
    if g.get("quick"):
        why = "caudal bench --quick runs a reduced grid; 'caudal bench --only sweep' measures the goal"
        return {"sweep36_wall_s": None, "sweep36_wall_s_reason": why, "sweep36_wall_norm_s": None,
                "sweep36_wall_norm_s_reason": why, "dask_speedup_2_workers": None,
                "dask_speedup_2_workers_reason": why, "sweep_quick_wall_s": g["wall_s"]}
    out = {"sweep36_wall_s": g["wall_s"], "sweep36_wall_norm_s": g["wall_norm_s"], "sweep36_host_ns": g["host_ns"],
           "sweep36_ok": g["ok"]}
    out["dask_speedup_2_workers"] = dk["speedup"] if dk else None
    if not dk:
        out["dask_speedup_2_workers_reason"] = d.get("dask_reason", "not measured")
    return out


_FLAT: dict[str, tuple[Callable[[dict[str, Any]], dict[str, Any]], tuple[str, ...]]] = {
    "rtloop": (_rt, ("lateness_ratio_p50", "loop_late_us_p50", "cyclictest_late_us_p50")),
    "tickcpu": (_tickcpu, ("tick_cpu_us_p50", "tick_cpu_us_p50_mfc")),
    "lockstep": (_lockstep, ("lockstep_speedup", "lockstep_speedup_mfc")),
    "recorder": (_recorder, ("recorder_added_us_p50", "live_added_us_p50")),
    "parser": (_parser, ("parser_frames_per_s",)),
    "can": (_can, ("can_frames_per_s", "can_lost")),
    "bridge": (_bridge, ("bridge_added_us_p50", "bridge_added_us_p99")),
    "telemetry": (_telemetry, ("telemetry_budget_fraction", "rss_mib")),
    "memory": (_memory, ("rss_mib_mfc",)),
    "startup": (_startup, ("run_first_tick_ms_normalised", "jog_stop_frame_ms_normalised")),
    "sweep": (_sweep, ("sweep36_wall_s", "sweep36_wall_norm_s", "dask_speedup_2_workers")),
}


def headline(result: dict[str, Any]) -> dict[str, Any]:
    """Flat figures from ``result['details']``; for a missing part, its keys are null with ``<key>_reason``."""
    out: dict[str, Any] = {}
    for part, (flatten, keys) in _FLAT.items():
        d, why = _part(result, part)
        if d is not None:
            try:
                out.update(flatten(d))
                continue
            except (KeyError, TypeError, ValueError) as exc:
                why = f"the {part} part's figures are incomplete ({type(exc).__name__}: {exc})"
        for k in keys:
            out[k] = None
            out[f"{k}_reason"] = why
    for k in CONTRACT_KEYS:
        out.setdefault(k, None)
    out.update(normalised({**result, **out}))
    return out
