"""AMD2012-CE3 high-voltage amplifier: volts <-> PWM pulse, and its configuration.

The amplifier's output follows the width of a PWM pulse (1-2 ms in a 5 ms
period, 3.3 V logic). The map is a calibration table of (pulse_us, volts)
points, piecewise linear between them; SPEC §6 decides the default: linear,
1.000 ms -> -500 V, 2.000 ms -> +1500 V (2 V per µs, 0 V at 1.250 ms).

The MFC P1 actuators it drives are destroyed outside -500 V ... +1500 V
(the dielectric depolarises or breaks down): those are :data:`HARD_MIN_VOLTS`
and :data:`HARD_MAX_VOLTS`, physical limits and therefore constants. The
configured envelope must lie inside them; a configuration that says otherwise
is refused. This module only encodes; :mod:`drivers.interlock` is the one path
through which a pulse reaches an amplifier.
"""
from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass, field

from drivers.f28069_epwm import DEFAULT_SYSCLK_HZ, EpwmError, EpwmTiming, choose_timing

HARD_MIN_VOLTS = -500.0
HARD_MAX_VOLTS = 1500.0
#: how far the volts a pulse really encodes (its ePWM count, decoded back through the table) may
#: be from the volts asked for and still count as them: the safe level must be reachable within
#: it, and a request the grid misses by more is reported as clamped (docs/mfc.md)
VOLTS_TOLERANCE_V = 1.0


class AmplifierConfigError(ValueError):
    """An amplifier configuration that could put the MFCs at risk or cannot be encoded."""


@dataclass(frozen=True, slots=True)
class AmplifierConfig:
    """``[amplifier]``: the four AMD2012 channels (same settings for each)."""

    period_us: float = field(default=5000.0, metadata={"min": 2500.0, "max": 20000.0, "unit": "us",
        "doc": "PWM period the amplifier expects (AMD2012: 5 ms)"})
    calibration: tuple[tuple[float, float], ...] = field(
        default=((1000.0, -500.0), (2000.0, 1500.0)),
        metadata={"doc": "[[pulse_us, volts], ...] points of the amplifier's map, both strictly increasing; linear between points"})
    min_volts: float = field(default=-500.0, metadata={"live": "floor", "min": HARD_MIN_VOLTS, "max": HARD_MAX_VOLTS, "unit": "V",
        "doc": "lowest voltage the interlock lets through (MFC P1 limit: -500 V)"})
    max_volts: float = field(default=1500.0, metadata={"live": "ceiling", "min": HARD_MIN_VOLTS, "max": HARD_MAX_VOLTS, "unit": "V",
        "doc": "highest voltage the interlock lets through (MFC P1 limit: +1500 V)"})
    slew_v_per_s: float = field(default=50_000.0, metadata={"live": "ceiling", "min": 100.0, "max": 1_000_000.0, "unit": "V/s",
        "doc": "fastest voltage change the interlock lets through"})
    safe_volts: float = field(default=0.0, metadata={"min": HARD_MIN_VOLTS, "max": HARD_MAX_VOLTS, "unit": "V",
        "doc": "level held when disarmed or stopped (inside the envelope)"})
    epwm_sysclk_hz: int = field(default=DEFAULT_SYSCLK_HZ, metadata={"min": 1_000_000, "max": 200_000_000, "unit": "Hz",
        "doc": "F28069 SYSCLKOUT; pulses are quantised to its ePWM time base"})
    stale_command_ms: float = field(default=50.0, metadata={"live": "ceiling", "min": 1.0, "max": 10_000.0, "unit": "ms",
        "doc": "a drive command older than this disarms the channels (ramp to the safe level)"})

    def __post_init__(self) -> None:
        for name in ("period_us", "min_volts", "max_volts", "slew_v_per_s", "safe_volts", "stale_command_ms"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise AmplifierConfigError(f"amplifier.{name} must be a finite number, got {v!r}")
        if not (HARD_MIN_VOLTS <= self.min_volts < self.max_volts <= HARD_MAX_VOLTS):
            raise AmplifierConfigError(
                f"amplifier envelope {self.min_volts}..{self.max_volts} V is not allowed: it must satisfy "
                f"{HARD_MIN_VOLTS:g} <= min_volts < max_volts <= {HARD_MAX_VOLTS:g} V (MFC P1 limits)")
        if not self.min_volts <= self.safe_volts <= self.max_volts:
            raise AmplifierConfigError(
                f"amplifier.safe_volts {self.safe_volts} V is outside the envelope "
                f"{self.min_volts}..{self.max_volts} V; put the safe level inside it")
        if not self.slew_v_per_s > 0:
            raise AmplifierConfigError(f"amplifier.slew_v_per_s must be > 0, got {self.slew_v_per_s}")
        cal = Calibration(self.calibration)  # validates the table
        if not self.max_volts <= cal.volts[-1] or not cal.volts[0] <= self.min_volts:
            raise AmplifierConfigError(
                f"amplifier.calibration covers {cal.volts[0]}..{cal.volts[-1]} V, not the whole envelope "
                f"{self.min_volts}..{self.max_volts} V; extend the table or narrow the envelope")
        if not cal.pulses_us[-1] < self.period_us:
            raise AmplifierConfigError(
                f"amplifier.calibration reaches {cal.pulses_us[-1]} us, not shorter than the "
                f"{self.period_us} us period; fix the table or the period")
        try:
            timing = choose_timing(self.period_ns, self.epwm_sysclk_hz)
        except EpwmError as exc:
            raise AmplifierConfigError(f"amplifier.period_us: {exc}") from exc
        check_grid(self, cal, timing, nearest_count(cal, timing, self.safe_volts))

    @property
    def period_ns(self) -> int:
        return round(self.period_us * 1000)


def nearest_count(cal: Calibration, timing: EpwmTiming, volts: float) -> int:
    """The ePWM count whose pulse is nearest the one ``volts`` asks for (no envelope applied)."""
    return timing.ns_to_counts_nearest(round(cal.volts_to_pulse_us(volts) * 1000))


def count_volts(cal: Calibration, timing: EpwmTiming, count: int) -> float:
    """The volts that count really puts out: its pulse as the port is given it (whole ns), decoded."""
    return cal.pulse_ns_to_volts(timing.counts_to_int_ns(count))


def check_grid(cfg: AmplifierConfig, cal: Calibration, timing: EpwmTiming, safe_count: int) -> None:
    """Refuse a table the ePWM grid cannot follow: the safe level held at ``safe_count`` must be within
    :data:`VOLTS_TOLERANCE_V` of ``safe_volts``, and one count must never step more volts than the
    slew limit allows in a period (the interlock could not ramp across it, not even to the safe level)."""
    held = count_volts(cal, timing, safe_count)
    if not abs(held - cfg.safe_volts) <= VOLTS_TOLERANCE_V:
        raise AmplifierConfigError(
            f"amplifier.calibration {_table(cal)} cannot hold the safe level: on the ePWM grid "
            f"({timing.tick_ns:.1f} ns a count at SYSCLKOUT {timing.sysclk_hz} Hz) the pulse nearest "
            f"{cfg.safe_volts:g} V is CMPA {safe_count} = {timing.counts_to_int_ns(safe_count) / 1000:.4f} us, which "
            f"encodes {held:.1f} V, more than {VOLTS_TOLERANCE_V:g} V from amplifier.safe_volts; spread the "
            "table's points further apart (or fix the calibration)")
    budget_v = cfg.slew_v_per_s * cfg.period_us / 1e6
    for i in range(1, len(cal.pulses_us)):
        slope = (cal.volts[i] - cal.volts[i - 1]) / (cal.pulses_us[i] - cal.pulses_us[i - 1])  # V per us
        step_v = slope * (timing.tick_ns + 1.0) / 1000.0  # one count, and the port's whole-ns rounding
        if step_v > budget_v:
            raise AmplifierConfigError(
                f"amplifier.calibration {_table(cal)}: between points {i - 1} and {i} one ePWM count "
                f"({timing.tick_ns:.1f} ns) steps about {step_v:.1f} V, more than the slew limit allows in one "
                f"{cfg.period_us:g} us period ({budget_v:.1f} V at amplifier.slew_v_per_s = {cfg.slew_v_per_s:g}): "
                "the interlock could not ramp across it; spread the points or raise slew_v_per_s")


def _table(cal: Calibration) -> str:
    return "[" + ", ".join(f"[{p:g}, {v:g}]" for p, v in zip(cal.pulses_us, cal.volts)) + "]"


class Calibration:
    """Piecewise-linear (pulse_us, volts) table, strictly increasing in both."""

    __slots__ = ("pulses_us", "volts")

    def __init__(self, points: tuple[tuple[float, float], ...]) -> None:
        pts = tuple(points)
        if len(pts) < 2:
            raise AmplifierConfigError(f"amplifier.calibration needs at least 2 [pulse_us, volts] points, got {len(pts)}")
        for i, p in enumerate(pts):
            if len(p) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in p):
                raise AmplifierConfigError(f"amplifier.calibration[{i}] = {p!r}: each point is [pulse_us, volts], finite numbers")
        self.pulses_us = tuple(float(p[0]) for p in pts)
        self.volts = tuple(float(p[1]) for p in pts)
        if self.pulses_us[0] <= 0:
            raise AmplifierConfigError(f"amplifier.calibration pulses must be > 0 us, got {self.pulses_us[0]}")
        for i in range(1, len(pts)):
            if not (self.pulses_us[i] > self.pulses_us[i - 1] and self.volts[i] > self.volts[i - 1]):
                raise AmplifierConfigError(
                    f"amplifier.calibration must be strictly increasing in pulse and in volts; "
                    f"points {i - 1} and {i} are {pts[i - 1]!r}, {pts[i]!r}")

    def volts_to_pulse_us(self, volts: float) -> float:
        """Pulse for ``volts``; the table's ends extend flat (clamped), never extrapolated."""
        return _interp(volts, self.volts, self.pulses_us)

    def pulse_us_to_volts(self, pulse_us: float) -> float:
        """Voltage that a pulse of ``pulse_us`` commands (flat beyond the table's ends)."""
        return _interp(pulse_us, self.pulses_us, self.volts)

    def pulse_ns_to_volts(self, pulse_ns: int) -> float:
        return _interp(pulse_ns / 1000.0, self.pulses_us, self.volts)


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """Piecewise-linear y(x) on increasing ``xs``, flat beyond the ends (NaN gives the first point)."""
    if not x > xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect.bisect_right(xs, x)
    f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + f * (ys[i] - ys[i - 1])


class AmpGrid:
    """An amplifier channel's ePWM grid, tabulated: for each CMPA count, the pulse it writes and the volts it encodes.

    The interlock asks "what voltage does count c put out?" several times per update (the
    target, the slew step, the write), and each answer is a chain of exact integer and
    piecewise-linear arithmetic (:func:`count_volts`); at an update every 5 ms on four channels
    that chain would be most of the amplifier task's CPU time on a Pi-class host. The answers only
    depend on the calibration table and the ePWM time base, fixed for a running interlock, so
    they are computed once, by the same functions, and looked up: the same numbers bit for bit
    (as a firmware on the F28069 would keep its calibration in a table). Counts outside the
    table (pulses beyond the calibration's ends) are computed as before. The tables are tuples
    of ints and floats (nothing the garbage collector follows), shared by every channel with
    the same calibration and time base (:func:`amp_grid`). Tabulated: counts ``first .. last``."""

    __slots__ = ("cal", "timing", "first", "last", "pulse_ns", "volts", "_ns_num", "_ns_den")

    def __init__(self, cal: Calibration, timing: EpwmTiming) -> None:
        self.cal = cal
        self.timing = timing
        self.first, self.last = table_counts(cal, timing)
        # timing.counts_to_int_ns(c) and cal.pulse_ns_to_volts(ns), the same integer and float operations, unrolled
        num, sysclk, xs, ys = timing.prescale * 2_000_000_000, timing.sysclk_hz, cal.pulses_us, cal.volts
        self.pulse_ns: tuple[int, ...] = tuple([(c * num + sysclk) // (2 * sysclk) for c in range(self.first, self.last + 1)])
        self.volts: tuple[float, ...] = tuple([_interp(ns / 1000.0, xs, ys) for ns in self.pulse_ns])
        # timing.ns_to_counts_nearest(ns) = (ns * _ns_num + den) // _ns_den, den = _ns_den // 2: the same integers
        self._ns_num = 2 * timing.sysclk_hz
        self._ns_den = 2 * timing.prescale * 1_000_000_000

    def nearest_count(self, volts: float) -> int:
        """:func:`nearest_count` of ``volts``: the count whose pulse is nearest the one it asks for."""
        den = self._ns_den
        cal = self.cal
        return (round(_interp(volts, cal.volts, cal.pulses_us) * 1000) * self._ns_num + den // 2) // den

    def count_pulse_ns(self, count: int) -> int:
        """``timing.counts_to_int_ns(count)``."""
        i = count - self.first
        if 0 <= i <= self.last - self.first:
            return self.pulse_ns[i]
        return self.timing.counts_to_int_ns(count)

    def count_volts(self, count: int) -> float:
        """:func:`count_volts` of ``count``."""
        i = count - self.first
        if 0 <= i <= self.last - self.first:
            return self.volts[i]
        return count_volts(self.cal, self.timing, count)


def table_counts(cal: Calibration, timing: EpwmTiming) -> tuple[int, int]:
    """The first and last count whose whole-ns pulse lies inside the calibration table's pulse range."""
    ns_lo = math.ceil(cal.pulses_us[0] * 1000)
    ns_hi = math.floor(cal.pulses_us[-1] * 1000)
    c_lo = timing.ns_to_counts_floor(ns_lo)
    while timing.counts_to_int_ns(c_lo) < ns_lo:
        c_lo += 1
    c_hi = min(timing.ns_to_counts_floor(ns_hi) + 1, timing.tbprd)
    while c_hi > 0 and timing.counts_to_int_ns(c_hi) > ns_hi:
        c_hi -= 1
    return c_lo, c_hi


def amp_grid(cal: Calibration, timing: EpwmTiming) -> AmpGrid:
    """The grid of ``cal`` on ``timing``, built once per distinct table and time base."""
    return _grid(cal.pulses_us, cal.volts, timing)


@functools.lru_cache(maxsize=16)
def _grid(pulses_us: tuple[float, ...], volts: tuple[float, ...], timing: EpwmTiming) -> AmpGrid:
    return AmpGrid(Calibration(tuple(zip(pulses_us, volts))), timing)
