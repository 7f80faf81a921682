"""An MFC bimorph's strain from its pair's voltage difference: hysteresis, creep, a bending mode (SPEC §9).

Three stages, each a small model with its parameters in ``[plant.mfc]``:

1. **Hysteresis** (:class:`PrandtlIshlinskii`): the voltage difference ``v`` passes a
   Prandtl-Ishlinskii operator, the classic rate-independent model of piezo hysteresis: a
   linear part ``(1 − c)·v`` plus ``c`` times the mean of ``n`` play (backlash) operators with
   thresholds spread evenly up to half the full-drive voltage. Its loops are smooth, close
   on themselves, and their tips lie on the first-loading curve; a full ±drive cycle opens by
   ``hysteresis_fraction`` of its stroke at zero (piezo: 10-20 %), and a decaying sine brings
   it back to zero (what the seed applied before each static point). ``c`` follows from the
   fraction: ``c = 4h / (1 + h)`` (derivation in :meth:`PrandtlIshlinskii.for_fraction`).
2. **Creep** (:class:`Creep`): an extra strain of ``creep_fraction`` times the
   instantaneous one, reached with time constant ``creep_time_constant_s``; the seed saw
   its MFCs creep at the end of quasi-static moves.
3. **First bending mode** (:class:`BendingMode`): the segment's curvature follows the
   actuation through a second-order mode, ``ε'' = w²(ε_act − ε) − 2ζw·ε'``, stepped exactly
   (zero-order hold) over each step. In water the plate drags along the water it moves (the
   added mass of a strip of the body's height, ``m_a = ρπh²/4`` per length): ``w`` is the
   mode in air divided by ``√(1 + m_a/m_s)``, so the drive frequency matters.

Static gain: from rest, a settled hold at the full-drive voltage gives exactly
``full_drive_strain`` (the hysteresis' first-loading curve and the creep are divided out),
so the strain law is stated as the one number the seed's data fix.
"""
from __future__ import annotations

import math

from firmware_py.models.linear import discretise, mode_matrices


class PrandtlIshlinskii:
    """``(1 − c)·v + c·mean(play_r(v))`` over thresholds r_j = (j − ½)/n · r_max."""

    __slots__ = ("c", "r", "y", "_last")

    def __init__(self, c: float, r_max: float, n: int = 8) -> None:
        self.c = c
        self.r = [(j + 0.5) / n * r_max for j in range(n)]
        self.y = [0.0] * n
        self._last: tuple[float, float] | None = None  # (input, output) of the last call

    @classmethod
    def for_fraction(cls, fraction: float, full_volts: float, n: int = 8) -> PrandtlIshlinskii:
        """An operator whose ±``full_volts`` cycle opens by ``fraction`` of its stroke.

        With r_max = V/2 every play opens on a ±V cycle; at v = 0 a play of threshold r sits at
        ∓r on the two branches, so the loop's width there is 2c·mean(r) = c·V/2, and its stroke
        is 2(V − c·mean(r)) = 2V − c·V/2. Their ratio h = c/(4 − c) gives c = 4h/(1 + h)."""
        return cls(4.0 * fraction / (1.0 + fraction), 0.5 * full_volts, n)

    def __call__(self, v: float) -> float:
        last = self._last
        if last is not None and last[0] == v:  # every play already within v +- r: nothing moves
            return last[1]
        ys = self.y
        acc = 0.0
        for j, r in enumerate(self.r):
            y = ys[j]
            y = v - r if y < v - r else v + r if y > v + r else y
            ys[j] = y
            acc += y
        out = (1.0 - self.c) * v + self.c * acc / len(ys)
        self._last = (v, out)
        return out

    def first_loading(self, v: float) -> float:
        """The output reached from rest (every play at 0) by a monotonic move to ``v`` ≥ 0."""
        return (1.0 - self.c) * v + self.c * sum(max(v - r, 0.0) for r in self.r) / len(self.r)


class Creep:
    """A slow extra strain, ``fraction`` of the instantaneous one, with time constant ``tau_s``."""

    __slots__ = ("fraction", "tau_s", "value", "_dt", "_gain")

    def __init__(self, fraction: float, tau_s: float) -> None:
        self.fraction, self.tau_s, self.value = fraction, tau_s, 0.0
        self._dt, self._gain = -1.0, 0.0  # the step's gain, formed once per dt (the same every lockstep tick)

    def __call__(self, inst: float, dt_s: float) -> float:
        if self.fraction > 0.0:
            if dt_s != self._dt:
                self._dt, self._gain = dt_s, 1.0 - math.exp(-dt_s / self.tau_s)
            self.value += (self.fraction * inst - self.value) * self._gain
        return inst + self.value


class BendingMode:
    """The segment's first bending mode; ``freq_hz`` already the one in its medium."""

    __slots__ = ("freq_hz", "damping", "x", "_dt", "_ad", "_bd")

    def __init__(self, freq_hz: float, damping: float) -> None:
        self.freq_hz, self.damping = freq_hz, damping
        self.x = (0.0, 0.0)  # strain and its rate
        self._dt = -1.0
        self._ad = ((1.0, 0.0), (0.0, 1.0))
        self._bd = (0.0, 0.0)

    def __call__(self, target: float, dt_s: float) -> float:
        if dt_s <= 0.0:
            return self.x[0]
        if dt_s != self._dt:  # the same every lockstep tick: once
            ad, bd = discretise(*mode_matrices(self.freq_hz, self.damping), dt_s)
            self._dt = dt_s
            self._ad = ((float(ad[0, 0]), float(ad[0, 1])), (float(ad[1, 0]), float(ad[1, 1])))
            self._bd = (float(bd[0, 0]), float(bd[1, 0]))
        (a00, a01), (a10, a11) = self._ad
        e, v = self.x
        self.x = (a00 * e + a01 * v + self._bd[0] * target, a10 * e + a11 * v + self._bd[1] * target)
        return self.x[0]


def water_mode_hz(air_hz: float, added_mass_ratio: float) -> float:
    """The mode in water: the air mode lowered by the added mass (m_a / m_s)."""
    return air_hz / math.sqrt(1.0 + added_mass_ratio)


def static_gain_per_volt(full_drive_strain: float, full_volts: float, hysteresis: PrandtlIshlinskii | None,
                         creep_fraction: float) -> float:
    """Strain per volt before the hysteresis so that a settled hold at ``full_volts`` from rest
    gives ``full_drive_strain``."""
    loaded = hysteresis.first_loading(full_volts) if hysteresis is not None else full_volts
    return full_drive_strain / ((1.0 + creep_fraction) * loaded)
