"""The high-voltage interlock: the one path from a voltage request to an amplifier's PWM port.

Every pulse an AMD2012 channel receives is written here, by :meth:`AmpInterlock.update`,
after every other computation. Whatever the request (a number, NaN, infinity,
``None``, a burst of calls in the same instant), the pulse written

* encodes (through the calibration table) a voltage inside the configured
  envelope, which lies inside the MFC P1 limits -500 ... +1500 V;
* differs from the previous pulse by at most ``slew_v_per_s * min(dt, period)``
  volts, where ``dt`` is the time since the previous *change* of the output
  (the amplifier sees one pulse per period, so a change is never steeper than
  the slew limit over one period, and never more than the limit over a gap);
* lies on the F28069 ePWM grid (a whole CMPA count), as the real controller
  would produce it, written as the nearest integer ns.

Time comes from the HAL clock, not from the caller. Disarmed (or given
``None``, or a non-finite request) the target is the safe level: the output
ramps there at the slew limit and holds it. A write the port refuses latches a
fault and disarms; the interlock then refuses to arm until :meth:`reset_fault`,
and keeps ramping from the last pulse known to be on the port. Nothing here
raises out of :meth:`update`: the caller's crash cannot stop the ramp.

At run time :meth:`AmpInterlock.retune` may narrow the envelope (never beyond the one
it started with) and lower the slew limit. Requests are clamped to the new envelope at
once; an output still outside it ramps in at the slew limit: until it is in, the
envelope checked is the new one stretched to the present output, shrinking as it moves.

A final gate re-checks each pulse from scratch (period, envelope, hard limits,
step) right before the port write and refuses to write one that fails; by
construction it never trips, and ``gate_refusals`` counts if it ever does.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

from drivers.amd2012 import (HARD_MAX_VOLTS, HARD_MIN_VOLTS, VOLTS_TOLERANCE_V, AmpGrid, AmplifierConfig,
                             AmplifierConfigError, Calibration, amp_grid, check_grid, table_counts)
from drivers.f28069_epwm import EpwmTiming, choose_timing
from hal.clock import Clock
from hal.pwm import PwmOutput

log = logging.getLogger(__name__)

_COUNTERS = ("updates", "writes", "clamped", "slew_limited", "nonfinite", "write_errors",
             "gate_refusals", "clock_backwards", "disarms", "arm_refused", "adopted_outside")


@dataclass(frozen=True, slots=True)
class AmpChannelOutput:
    """What one update put on the channel."""

    channel: str
    volts_requested: float | None
    volts_applied: float
    pulse_ns: int
    cmpa: int
    tbprd: int
    armed: bool
    clamped: bool
    slew_limited: bool
    at_safe_level: bool
    fault: str | None

    @property
    def pulse_us(self) -> float:
        return self.pulse_ns / 1000.0


class AmpInterlock:
    """One amplifier channel behind its interlock. Starts disarmed."""

    def __init__(self, channel: str, port: PwmOutput, cfg: AmplifierConfig, clock: Clock) -> None:
        if not isinstance(cfg, AmplifierConfig):
            raise AmplifierConfigError(f"amplifier channel {channel}: expected an AmplifierConfig, got {type(cfg).__name__}")
        cfg.__post_init__()  # re-validate: a mutated config must not slip through
        self.channel = channel
        self.port = port
        self.cfg = cfg
        self.clock = clock
        self.cal = Calibration(cfg.calibration)
        self.timing: EpwmTiming = choose_timing(cfg.period_ns, cfg.epwm_sysclk_hz)
        self.grid: AmpGrid = amp_grid(self.cal, self.timing)  # count -> pulse, volts: computed once
        self.period_ns = cfg.period_ns
        self._start = cfg  # retune() never goes beyond its envelope or its slew limit
        # the envelope requests are clamped to (volts, CMPA counts), and the one the gate checks:
        # the same, but stretched to the present output while it ramps into a narrowed envelope
        self._tmin, self._tmax = max(cfg.min_volts, HARD_MIN_VOLTS), min(cfg.max_volts, HARD_MAX_VOLTS)
        self._vmin, self._vmax = self._tmin, self._tmax
        self._slew_per_ns = cfg.slew_v_per_s / 1e9
        self._tlo, self._thi = self._lo, self._hi = self._envelope_counts(self._tmin, self._tmax)
        self.safe_count = self._nearest_count(cfg.safe_volts)
        check_grid(cfg, self.cal, self.timing, self.safe_count)  # the count held, inside the envelope
        self.safe_pulse_ns = self.timing.counts_to_int_ns(self.safe_count)
        self.armed = False
        self.fault: str | None = None
        self.counts: dict[str, int] = dict.fromkeys(_COUNTERS, 0)
        self._count: int | None = None  # CMPA on the port; None before the first write
        self._volts = 0.0
        self._t_change_ns = 0
        self._pulse_ns = 0  # what is on the port (may be off the grid when adopted)
        self._edge_count: int | None = None  # set when adopted outside the envelope
        self._adopt_port_state()

    # ---- derived limits ------------------------------------------------------
    def volts_of_count(self, count: int) -> float:
        """The voltage a CMPA count encodes, through the integer-ns pulse a port is given."""
        return self.grid.count_volts(count)

    def _envelope_counts(self, vmin: float, vmax: float) -> tuple[int, int]:
        c_lo, c_hi = table_counts(self.cal, self.timing)
        lo = self._search(c_lo, c_hi, lambda c: self.volts_of_count(c) >= vmin)
        hi = self._search(c_lo, c_hi, lambda c: self.volts_of_count(c) > vmax) - 1
        if lo > hi or lo < c_lo or hi > c_hi:
            raise AmplifierConfigError(
                f"amplifier channel {self.channel}: the envelope {vmin}..{vmax} V contains no "
                f"ePWM step of the calibration table; widen the envelope")
        return lo, hi

    @staticmethod
    def _search(lo: int, hi: int, pred: Any) -> int:
        """Smallest c in lo..hi+1 with pred(c) true (pred monotone)."""
        a, b = lo, hi + 1
        while a < b:
            m = (a + b) // 2
            if pred(m):
                b = m
            else:
                a = m + 1
        return a

    def _nearest_count(self, volts: float, target: bool = False) -> int:
        """The count nearest ``volts`` inside the gate's envelope (``target``: the requests' envelope)."""
        c = self.grid.nearest_count(volts)
        lo, hi = (self._tlo, self._thi) if target else (self._lo, self._hi)
        return lo if c < lo else hi if c > hi else c

    # ---- a narrower envelope, a lower slew limit while running -------------------
    def retune(self, cfg: AmplifierConfig) -> None:
        """Take ``cfg``'s envelope and slew limit from the next update on (see the module doc).

        Raises :class:`AmplifierConfigError` (nothing changed) for an envelope wider or a slew
        limit higher than at start-up, or a change of anything else (calibration, period,
        safe level, clock).
        """
        if not isinstance(cfg, AmplifierConfig):
            raise AmplifierConfigError(f"amplifier channel {self.channel}: expected an AmplifierConfig")
        cfg.__post_init__()
        for name in ("period_us", "calibration", "safe_volts", "epwm_sysclk_hz"):
            if getattr(cfg, name) != getattr(self.cfg, name):
                raise AmplifierConfigError(f"amplifier.{name} cannot change on a running interlock; restart with it")
        s = self._start
        if cfg.min_volts < s.min_volts or cfg.max_volts > s.max_volts or cfg.slew_v_per_s > s.slew_v_per_s:
            raise AmplifierConfigError(
                f"amplifier {self.channel}: {cfg.min_volts:g}..{cfg.max_volts:g} V at {cfg.slew_v_per_s:g} V/s is beyond "
                f"the start-up {s.min_volts:g}..{s.max_volts:g} V at {s.slew_v_per_s:g} V/s: only narrower, slower")
        tmin, tmax = max(cfg.min_volts, HARD_MIN_VOLTS), min(cfg.max_volts, HARD_MAX_VOLTS)
        tlo, thi = self._envelope_counts(tmin, tmax)
        self.cfg = cfg
        self._tmin, self._tmax, self._tlo, self._thi = tmin, tmax, tlo, thi
        self._slew_per_ns = cfg.slew_v_per_s / 1e9
        self.safe_count = self._nearest_count(cfg.safe_volts, target=True)
        check_grid(cfg, self.cal, self.timing, self.safe_count)
        self.safe_pulse_ns = self.timing.counts_to_int_ns(self.safe_count)
        self._stretch()

    def _stretch(self) -> None:
        """The gate's envelope: the requests' one stretched to the present output (never beyond start-up)."""
        c = self._count
        if c is None or self._tlo <= c <= self._thi:
            self._lo, self._hi, self._vmin, self._vmax = self._tlo, self._thi, self._tmin, self._tmax
            return
        v = self.volts_of_count(c)
        self._lo, self._hi = min(self._tlo, c), max(self._thi, c)
        self._vmin, self._vmax = min(self._tmin, v), max(self._tmax, v)

    @property
    def envelope_volts(self) -> tuple[float, float]:
        """The envelope in effect (the requests are clamped to it)."""
        return self._tmin, self._tmax

    def _adopt_port_state(self) -> None:
        """A channel already driven (a restart after a crash) ramps from where it is.

        The pulse on the port is taken as the present voltage, exactly (it may be
        off the ePWM grid). A pulse outside the envelope is not ramped from: the
        first update writes the nearest envelope edge (a step toward safety,
        counted in ``adopted_outside``), then the ramp goes on from there.
        """
        try:
            if not (self.port.enabled and self.port.period_ns == self.period_ns and self.port.pulse_ns > 0):
                return
            pulse_ns = int(self.port.pulse_ns)
        except Exception as exc:  # noqa: BLE001 - an unreadable port starts as unknown (safe level first)
            log.warning("amplifier %s: cannot read the port's state (%s)", self.channel, exc)
            return
        volts = self.cal.pulse_ns_to_volts(pulse_ns)
        p0, p1 = self.cal.pulses_us[0] * 1000, self.cal.pulses_us[-1] * 1000
        c = min(max(self.timing.ns_to_counts_nearest(pulse_ns), self._lo), self._hi)
        self._t_change_ns = self.clock.now_ns()
        if p0 <= pulse_ns <= p1 and self._vmin <= volts <= self._vmax:
            self._count, self._volts, self._pulse_ns = c, volts, pulse_ns
            log.warning("amplifier %s was already driven (%d ns): ramping from %.1f V", self.channel, pulse_ns, volts)
        else:
            self.counts["adopted_outside"] += 1
            self._count, self._volts, self._pulse_ns = c, volts, pulse_ns
            self._edge_count = c
            log.error("amplifier %s was driven outside the envelope (%d ns, %.1f V): writing the envelope edge",
                      self.channel, pulse_ns, volts)

    # ---- arming --------------------------------------------------------------
    def arm(self) -> bool:
        """Allow requests through. Refused (False) while a fault is latched."""
        if self.fault is not None:
            self.counts["arm_refused"] += 1
            return False
        self.armed = True
        return True

    def disarm(self, reason: str = "") -> None:
        """Ramp to the safe level at the slew limit and hold it (from the next update)."""
        if self.armed:
            self.counts["disarms"] += 1
            log.info("amplifier %s disarmed%s", self.channel, f": {reason}" if reason else "")
        self.armed = False

    def reset_fault(self) -> None:
        self.fault = None

    @property
    def volts_applied(self) -> float:
        return self._volts if self._count is not None else float("nan")

    @property
    def cmpa(self) -> int | None:
        return self._count

    @property
    def pulse_ns(self) -> int | None:
        """The pulse on the port as far as the interlock knows (None before the first write)."""
        return self._pulse_ns if self._count is not None else None

    @property
    def at_safe_level(self) -> bool:
        """At the safe count, judged on the volts applied: the port's pulse, decoded, within 1 V of the safe level."""
        if self._count != self.safe_count:  # not there yet: no need to ask the port
            return False
        try:
            on_port = self.port.pulse_ns if self.port.enabled else None
        except Exception:  # noqa: BLE001 - a port that cannot answer is not known safe
            return False
        return (on_port == self.safe_pulse_ns
                and abs(self.cal.pulse_ns_to_volts(on_port) - self.cfg.safe_volts) <= VOLTS_TOLERANCE_V)

    # ---- the one path to the port --------------------------------------------
    def update(self, volts: float | None) -> AmpChannelOutput:
        """Move the channel toward ``volts`` (``None``: the safe level) within every limit."""
        try:
            return self._update(volts)
        except Exception as exc:  # noqa: BLE001 - the interlock never lets a crash through
            self.counts["write_errors"] += 1
            self._latch(f"interlock error: {type(exc).__name__}: {exc}")
            return self._output(_as_request(volts), False, False)

    def _latch(self, why: str) -> None:
        if self.fault is None:
            log.error("amplifier %s: %s; disarmed until the fault is reset", self.channel, why)
            self.fault = why
        self.armed = False

    def _target(self, volts: float | None) -> tuple[int, bool]:
        if not self.armed or volts is None:
            return self.safe_count, False
        if ((type(volts) is not float and (isinstance(volts, bool) or not isinstance(volts, (int, float))))
                or not math.isfinite(volts)):
            self.counts["nonfinite"] += 1
            return self.safe_count, False
        v = float(volts)
        v = self._tmin if self._tmin > v else self._tmax if self._tmax < v else v  # min(max(v, tmin), tmax)
        c = self.grid.nearest_count(v)  # _nearest_count(v, target=True), inline: this runs four times a PWM frame
        count = self._tlo if c < self._tlo else self._thi if c > self._thi else c
        # clamped: what the channel puts out is not what was asked
        clamped = not (v == volts and abs(self.grid.count_volts(count) - v) <= VOLTS_TOLERANCE_V)
        if clamped:
            self.counts["clamped"] += 1
        return count, clamped

    def _step(self, target: int, budget_v: float) -> int | None:
        """The count nearest ``target`` whose voltage is within ``budget_v`` of the present one.

        ``None`` when no count is (the present pulse is off the grid and the budget
        is below the distance to either neighbour): nothing is written then.
        """
        v = self.grid.count_volts
        v0 = self._volts
        vt = v(target)
        if abs(vt - v0) <= budget_v:
            return target
        up = vt > v0
        limit = v0 + budget_v if up else v0 - budget_v
        c = self._nearest_count(limit)
        if up:
            c = min(c, target)
            while c > self._lo and v(c) > limit:
                c -= 1
            while c < target and v(c + 1) <= limit:
                c += 1
        else:
            c = max(c, target)
            while c < self._hi and v(c) < limit:
                c += 1
            while c > target and v(c - 1) >= limit:
                c -= 1
        return c if abs(v(c) - v0) <= budget_v else None

    def _update(self, volts: float | None) -> AmpChannelOutput:
        self.counts["updates"] += 1
        now = self.clock.now_ns()
        target, clamped = self._target(volts)
        first = self._count is None
        stepped: int | None
        if first:  # an undriven amplifier is taken to be at rest: its first pulse is the safe level
            stepped, budget = self.safe_count, math.inf
        elif self._edge_count is not None:  # adopted outside the envelope: back to its edge first
            stepped, budget = self._edge_count, math.inf
        else:
            dt = now - self._t_change_ns
            if dt < 0:
                self.counts["clock_backwards"] += 1
                dt = 0
            budget = self._slew_per_ns * (dt if dt <= self.period_ns else self.period_ns)
            stepped = self._step(target, budget)
        slew_limited = stepped != target
        if slew_limited and not first:
            self.counts["slew_limited"] += 1
        if stepped is not None:
            pulse_ns = self.grid.count_pulse_ns(stepped)
            if first or self._edge_count is not None or self._pulse_ns != pulse_ns:
                self._write(stepped, pulse_ns, budget, first)
        return self._output(volts if type(volts) is float else _as_request(volts), clamped, slew_limited)

    def _gate(self, count: int, pulse_ns: int, volts: float, budget: float) -> str | None:
        if not (isinstance(pulse_ns, int) and 0 <= pulse_ns < self.period_ns):
            return f"pulse {pulse_ns} ns outside 0..{self.period_ns} ns"
        if not (self._lo <= count <= self._hi):
            return f"CMPA {count} outside the envelope counts {self._lo}..{self._hi}"
        if not (self._vmin <= volts <= self._vmax and HARD_MIN_VOLTS <= volts <= HARD_MAX_VOLTS):
            return f"{volts:.3f} V outside the envelope {self._vmin}..{self._vmax} V"
        if self._count is not None and not abs(volts - self._volts) <= budget + 1e-9 * max(1.0, budget):
            return f"step of {volts - self._volts:.3f} V exceeds the slew budget {budget:.3f} V"
        return None

    def _write(self, count: int, pulse_ns: int, budget: float, first: bool) -> None:
        """Write ``count`` (whose pulse is ``pulse_ns``) if the final gate lets it through."""
        volts = self.cal.pulse_ns_to_volts(pulse_ns)  # through the calibration, not the grid: the gate's own decoding
        refused = self._gate(count, pulse_ns, volts, budget)
        if refused is not None:
            self.counts["gate_refusals"] += 1
            self._latch(f"final gate refused a pulse: {refused}")
            return
        try:
            if first:
                if self.port.period_ns != self.period_ns:
                    self.port.set_period_ns(self.period_ns)
                self.port.write_pulse_ns(pulse_ns)
                if not self.port.enabled:
                    self.port.enable(True)
            else:
                self.port.write_pulse_ns(pulse_ns)
        except Exception as exc:  # noqa: BLE001 - any failed write: the output is the last known one
            self.counts["write_errors"] += 1
            self._latch(f"PWM write failed ({type(exc).__name__}: {exc})")
            return
        self.counts["writes"] += 1
        self._count = count
        self._volts = volts
        self._pulse_ns = pulse_ns
        self._edge_count = None
        self._t_change_ns = self.clock.now_ns()
        if self._lo != self._tlo or self._hi != self._thi:
            self._stretch()

    def _output(self, requested: float | None, clamped: bool, slew_limited: bool) -> AmpChannelOutput:
        count = self._count
        written = count is not None
        return AmpChannelOutput(  # the fields in order (positional: this runs four times a PWM frame)
            self.channel, requested, self._volts if written else math.nan, self._pulse_ns if written else 0,
            count if count is not None else 0, self.timing.tbprd, self.armed, clamped, slew_limited,
            self.at_safe_level, self.fault)

    def counters(self) -> dict[str, int]:
        return dict(self.counts)


def _as_request(volts: object) -> float | None:
    if volts is None or (isinstance(volts, (int, float)) and not isinstance(volts, bool)):
        return None if volts is None else float(volts)
    return float("nan")
