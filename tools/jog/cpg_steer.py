"""Rate-limited steering of the CPG: a commanded swing moves toward its target at bounded rates.

Pure and deterministic (the caller gives ``dt_s``). Each field of the applied
:class:`~firmware_py.models.cpg.CpgCommand` moves toward the target at most at
its rate; the direction and the lag take the short way round the circle. On
top, the CPG itself ramps amplitude, direction and lag in over
``[cpg] transition_cycles`` and slews the biases, so the output never steps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from firmware_py.models.cpg import CpgCommand, CpgLimits, check_command
from firmware_py.models.cpg_command import clip_command


@dataclass(frozen=True, slots=True)
class SteerRates:
    freq_hz_per_s: float = 0.5
    amp_deg_per_s: float = 20.0
    dir_deg_per_s: float = 45.0
    lag_deg_per_s: float = 45.0
    bias_deg_per_s: float = 20.0

    def __post_init__(self) -> None:
        for name in ("freq_hz_per_s", "amp_deg_per_s", "dir_deg_per_s", "lag_deg_per_s", "bias_deg_per_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"steering rate {name} = {v!r}: give a finite number > 0")


def _toward(x: float, goal: float, step: float) -> float:
    d = goal - x
    return goal if abs(d) <= step else x + math.copysign(step, d)


def _toward_angle(x: float, goal: float, step: float) -> float:
    d = (goal - x + 180.0) % 360.0 - 180.0
    return x + d if abs(d) <= step else x + math.copysign(step, d)


class CommandSlew:
    """The applied command chases the target; :meth:`step` returns it when it changed, else None."""

    def __init__(self, start: CpgCommand, target: CpgCommand, limits: CpgLimits, rates: SteerRates | None = None) -> None:
        self.limits = limits
        self.rates = rates or SteerRates()
        self.applied = check_command(start, limits)
        self.target = check_command(target, limits)

    def set_target(self, target: CpgCommand) -> CpgCommand:
        """Validate (``CpgCommandError`` names the field and the range) and aim at ``target``."""
        self.target = check_command(target, self.limits)
        return self.target

    def clamp(self, cmd: CpgCommand) -> CpgCommand:
        """``cmd`` with frequency, amplitude and biases brought inside the limits (for keys)."""
        return replace(clip_command(cmd, self.limits),
                       dir_deg=cmd.dir_deg % 360.0, lag_deg=math.remainder(cmd.lag_deg, 360.0))

    @property
    def settled(self) -> bool:
        return self.applied == self.target

    def step(self, dt_s: float) -> CpgCommand | None:
        if self.settled:
            return None
        a, t, r = self.applied, self.target, self.rates
        new = CpgCommand(
            freq_hz=_toward(a.freq_hz, t.freq_hz, r.freq_hz_per_s * dt_s),
            amp_deg=_toward(a.amp_deg, t.amp_deg, r.amp_deg_per_s * dt_s),
            dir_deg=_toward_angle(a.dir_deg, t.dir_deg, r.dir_deg_per_s * dt_s) % 360.0,
            lag_deg=math.remainder(_toward_angle(a.lag_deg, t.lag_deg, r.lag_deg_per_s * dt_s), 360.0),
            bias1_deg=_toward(a.bias1_deg, t.bias1_deg, r.bias_deg_per_s * dt_s),
            bias2_deg=_toward(a.bias2_deg, t.bias2_deg, r.bias_deg_per_s * dt_s))
        if abs((new.dir_deg - t.dir_deg + 180.0) % 360.0 - 180.0) < 1e-9:
            new = replace(new, dir_deg=t.dir_deg)
        if abs(math.remainder(new.lag_deg - t.lag_deg, 360.0)) < 1e-9:
            new = replace(new, lag_deg=t.lag_deg)
        self.applied = check_command(new, self.limits)
        return self.applied
