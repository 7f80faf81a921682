"""An amplifier channel's ePWM grid, tabulated: for each CMPA count, the pulse it writes and the volts it encodes.

The interlock asks "what voltage does count c put out?" several times per update (the
target, the slew step, the write), and each answer is a chain of exact integer and
piecewise-linear arithmetic: :func:`~drivers.amd2012.count_volts`. At one update every
5 ms on four channels that chain was most of the amplifier task's CPU time on a Pi-class
host. The answers only depend on the calibration table and the ePWM time base, both fixed
for a running interlock, so they are computed once, by the same functions, and looked up:
the same numbers bit for bit, as a firmware on the F28069 would keep its calibration in a
table. Counts outside the table (pulses beyond the calibration's ends) are computed as before.

The tables are tuples of ints and floats (no reference the garbage collector has to follow)
and shared by every channel with the same calibration and time base.
"""
from __future__ import annotations

import functools
import math

from drivers.amd2012 import Calibration, count_volts
from drivers.f28069_epwm import EpwmTiming


class AmpGrid:
    """Counts ``first .. first + len - 1``: the pulse each writes (whole ns) and the volts it encodes."""

    __slots__ = ("cal", "timing", "first", "last", "pulse_ns", "volts", "_ns_num", "_ns_den")

    def __init__(self, cal: Calibration, timing: EpwmTiming) -> None:
        self.cal = cal
        self.timing = timing
        self.first, self.last = table_counts(cal, timing)
        self.pulse_ns: tuple[int, ...] = tuple(timing.counts_to_int_ns(c) for c in range(self.first, self.last + 1))
        self.volts: tuple[float, ...] = tuple(cal.pulse_ns_to_volts(ns) for ns in self.pulse_ns)
        # timing.ns_to_counts_nearest(ns) = (ns * _ns_num + den) // _ns_den, den = _ns_den // 2: the same integers
        self._ns_num = 2 * timing.sysclk_hz
        self._ns_den = 2 * timing.prescale * 1_000_000_000

    def nearest_count(self, volts: float) -> int:
        """:func:`drivers.amd2012.nearest_count` of ``volts``: the count whose pulse is nearest the one it asks for."""
        den = self._ns_den
        return (round(self.cal.volts_to_pulse_us(volts) * 1000) * self._ns_num + den // 2) // den

    def count_pulse_ns(self, count: int) -> int:
        """``timing.counts_to_int_ns(count)``."""
        i = count - self.first
        if 0 <= i <= self.last - self.first:
            return self.pulse_ns[i]
        return self.timing.counts_to_int_ns(count)

    def count_volts(self, count: int) -> float:
        """:func:`drivers.amd2012.count_volts` of ``count``."""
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
