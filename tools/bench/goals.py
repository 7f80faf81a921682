"""The benchmark's goals (from SPEC §8): each met or missed, and by how much."""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

Sense = Literal["<=", ">="]


@dataclass(frozen=True, slots=True)
class GoalResult:
    name: str
    what: str
    value: float | None
    limit: float | None
    sense: Sense
    unit: str
    met: bool | None  # None: not measured (see ``note``)
    margin: float | None  # value - limit, signed
    factor: float | None  # how many times better (>1) or worse (<1) than the limit
    note: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _fmt(x: float, unit: str) -> str:
    if unit == "%":
        return f"{x * 100:.1f} %"
    if abs(x) >= 1000:
        return f"{x:,.0f}{(' ' + unit) if unit else ''}"
    return f"{x:.3g}{(' ' + unit) if unit else ''}"


def check(name: str, what: str, value: float | None, limit: float | None, sense: Sense, unit: str = "",
          why_missing: str = "", extra_ok: bool = True, extra_note: str = "") -> GoalResult:
    """Compare ``value`` with ``limit``; ``extra_ok`` False fails the goal whatever the value (e.g. lost frames)."""
    if value is None or limit is None:
        return GoalResult(name, what, value, limit, sense, unit, None, None, None,
                          f"not measured: {why_missing or 'no figure'}")
    ok = (value <= limit) if sense == "<=" else (value >= limit)
    margin = value - limit
    if sense == "<=":
        factor = (limit / value) if value > 0 else None
    else:
        factor = (value / limit) if limit > 0 else None
    if ok:
        note = f"{_fmt(value, unit)} {sense} {_fmt(limit, unit)} ({_fmt(abs(margin), unit)} to spare"
        note += f", {factor:.2f}x the goal)" if factor is not None else ")"
    else:
        word = "over" if sense == "<=" else "short of"
        note = f"by {_fmt(abs(margin), unit)}: {_fmt(value, unit)} is {word} {_fmt(limit, unit)}"
        if factor is not None and factor > 0:
            note += f" (needs {1 / factor:.2f}x {'less' if sense == '<=' else 'more'})"
    if ok and not extra_ok:
        note = f"MISSED: {extra_note} (the figure itself is met: {_fmt(value, unit)} {sense} {_fmt(limit, unit)})"
    else:
        note = ("met: " if ok else "MISSED ") + note + (f"; {extra_note}" if extra_note else "")
    return GoalResult(name, what, round(value, 4), round(limit, 4), sense, unit, ok and extra_ok,
                      round(margin, 4), None if factor is None else round(factor, 3), note)


def evaluate(fig: dict[str, Any]) -> list[GoalResult]:
    """The goals against the headline figures of a bench result (``fig`` is the flat JSON)."""
    # CPU goals on the figures normalised to the 70 ns reference host (SPEC §8) when the run measured its host
    # pure Python's figure: the running build's, or the pure-Python child's when the compiled build runs
    tick = "tick_cpu_us_p50_pure" if fig.get("lockstep_build", "pure") != "pure" else "tick_cpu_us_p50"
    norm = fig.get(f"{tick}_normalised") is not None
    out = [check("tick_cpu", "tick CPU p50, dolphin task set (firmware only), pure Python" + (", normalised" if norm else ""),
                 fig.get(f"{tick}_normalised") if norm else fig.get(tick), 100.0,
                 "<=", "us", fig.get("tick_cpu_us_p50_reason", ""))]
    for name, what, key, limit in (
            ("lockstep", "lockstep speed, dolphin at 1 kHz, pure Python (simulated s per wall s)", "lockstep_speedup_pure", 20.0),
            ("lockstep_mfc", "lockstep speed, MFC fish at 1 kHz, pure Python", "lockstep_speedup_mfc_pure", 50.0),
            ("lockstep_compiled", "lockstep speed, dolphin at 1 kHz, compiled build (mypyc)", "lockstep_speedup_compiled", 50.0)):
        norm = fig.get(f"{key}_normalised") is not None
        out.append(check(name, what + (", normalised" if norm else ""), fig.get(f"{key}_normalised") if norm else fig.get(key),
                         limit, ">=", "x", fig.get(f"{key}_reason", "") or fig.get("lockstep_speedup_reason", "")))
    norm = fig.get("recorder_added_us_p50_normalised") is not None
    dropped = fig.get("recorder_dropped")
    out.append(check("recorder", "recording (--log) adds to the tick, real time 1 kHz, p50, dolphin" + (", normalised" if norm else ""),
                     fig.get("recorder_added_us_p50_normalised") if norm else fig.get("recorder_added_us_p50"), 10.0,
                     "<=", "us", fig.get("recorder_added_us_p50_reason", ""), extra_ok=not dropped,
                     extra_note=(f"{dropped} tick records dropped" if dropped else "no record dropped") +
                     f"; {fig.get('recorder_rt_skipped')} of {fig.get('recorder_rt_ticks')} ticks skipped "
                     f"({fig.get('recorder_rt_skipped_without')} without --log); the writer's own work "
                     f"{fig.get('recorder_take_us_per_tick_normalised', fig.get('recorder_take_us_per_tick'))} us a tick"
                     + (" normalised" if fig.get("recorder_take_us_per_tick_normalised") is not None else "")))
    for key, who in (("live_added_us_p50", "no client"), ("live_slow_added_us_p50", "a client that reads nothing"),
                     ("live_dead_added_us_p50", "a client that died")):
        norm = fig.get(f"{key}_normalised") is not None
        out.append(check(key.removesuffix("_us_p50"), f"live view (--foxglove) with {who} adds to the tick thread, p50 per "
                         "tick" + (", normalised" if norm else ""), fig.get(f"{key}_normalised") if norm else fig.get(key),
                         10.0, "<=", "us", fig.get("live_added_us_p50_reason", "")))
    cyc = fig.get("cyclictest_late_us_p50")
    ours = fig.get("loop_late_us_p50")
    limit = None if cyc is None else 1.5 * cyc + 10.0
    out.append(check("loop_lateness", "loop start lateness p50 at 1 kHz <= 1.5 x cyclictest's p50 + 10 us",
                     ours if cyc is not None else None, limit, "<=", "us",
                     fig.get("lateness_ratio_p50_reason", "") or "the loop was not measured"))
    out.append(check("parser", "JY901 parser frames/s", fig.get("parser_frames_per_s"), 1_000_000.0, ">=",
                     "frames/s", fig.get("parser_frames_per_s_reason", "")))
    lost = fig.get("can_lost")
    out.append(check("can", "CAN driver + emulator frames/s, zero loss", fig.get("can_frames_per_s"), 8000.0, ">=",
                     "frames/s", fig.get("can_frames_per_s_reason", ""), extra_ok=lost == 0,
                     extra_note=f"{lost} frames lost or unanswered" if lost else "zero loss"))
    out.append(check("telemetry", "telemetry at 9600 baud, fullest second, fraction of the radio's 960 B/s",
                     fig.get("telemetry_budget_fraction"), 0.8, "<=", "%",
                     fig.get("telemetry_budget_fraction_reason", "")))
    out.append(check("jog_stop", "caudal jog motor --stop, exec to its motor-off frame on SocketCAN (normalised)",
                     fig.get("jog_stop_frame_ms_normalised"), 150.0, "<=", "ms",
                     fig.get("jog_stop_frame_ms_normalised_reason", "")))
    ok36 = fig.get("sweep36_ok")
    out.append(check("sweep36", "thrust study: 36 points x 3 measured cycles, local pool, wall s normalised to a "
                     "70 ns host", fig.get("sweep36_wall_norm_s"), 60.0, "<=", "s",
                     fig.get("sweep36_wall_norm_s_reason", ""), extra_ok=ok36 in (None, 36),
                     extra_note=f"{36 - (ok36 or 0)} points failed" if ok36 not in (None, 36) else
                     f"raw wall {fig.get('sweep36_wall_s')} s at {fig.get('sweep36_host_ns')} ns/iteration"))
    out.append(check("dask_speedup", "thrust study on Dask: two workers over one on loopback",
                     fig.get("dask_speedup_2_workers"), 1.8, ">=", "x", fig.get("dask_speedup_2_workers_reason", "")))
    return out
