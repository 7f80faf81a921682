"""The simulated MFC fish: four AMD2012 amplifiers, two MFC bimorphs, two strain gauges.

Signal path (SPEC §9), each step:

1. amplifier i reads its PWM port ``amp<i>`` and decodes the pulse through the
   plant's own ("true") calibration table; a disabled channel or a pulse
   outside the table's range is no command and the output goes to 0 V; the
   output follows as a first-order lag (``amp_bandwidth_hz``);
2. bimorph j's strain is proportional to the voltage difference of its pair
   (I: amp1 - amp2, II: amp3 - amp4), ``strain_per_volt`` (MFC P1: about
   0.75-0.9 ppm/V). Optional, off by default: *hysteresis* as a play (backlash)
   operator of width ``hysteresis_v`` on the voltage difference, the simplest
   rate-independent loop, which leaves the strain where it was when the drive
   reverses; *creep* as a slow extra strain ``creep_fraction`` of the
   instantaneous one, reached with time constant ``creep_time_constant_s`` (the
   seed saw the MFCs creep at the end of quasi-static moves);
3. gauge j reads ``u = u_off + ε/k`` (the plant's k, u_off; SPEC §6 values by
   default) plus seeded Gaussian noise, clipped to 0..3.3 V, into ``SimAdc``.

The plant also watches what the amplifiers are asked for, independently of
the firmware: the lowest and highest voltage each pulse encodes, and how many
steps saw a pulse encoding a voltage outside the MFC P1 limits
(-500 ... +1500 V), ``out_of_limit_steps``.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.models.spine import SpineGeometry, spine_xy
from sim_hal.adc import SimAdc
from sim_hal.pwm import RecordingPwm

P1_MIN_VOLTS = -500.0
P1_MAX_VOLTS = 1500.0


@dataclass(frozen=True, slots=True)
class MfcPlantConfig:
    """``[plant.mfc]``: the simulated amplifiers', MFCs' and gauges' true parameters."""

    amp_calibration: tuple[tuple[float, float], ...] = field(default=((1000.0, -500.0), (2000.0, 1500.0)), metadata={"doc": "[[pulse_us, volts], ...] the amplifiers really follow"})
    amp_bandwidth_hz: float = field(default=200.0, metadata={"min": 0.1, "max": 100_000.0, "unit": "Hz", "doc": "first-order bandwidth of each amplifier"})
    strain_per_volt: float = field(default=0.8e-6, metadata={"min": 0.0, "max": 1e-4, "unit": "1/V", "doc": "bimorph strain per volt of pair difference (P1: 0.75-0.9 ppm/V)"})
    hysteresis_v: float = field(default=0.0, metadata={"min": 0.0, "max": 2000.0, "unit": "V", "doc": "width of the play operator on the voltage difference (0 = no hysteresis)"})
    creep_fraction: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0, "doc": "extra strain creep adds, as a fraction of the instantaneous strain (0 = no creep)"})
    creep_time_constant_s: float = field(default=2.0, metadata={"min": 0.001, "max": 1000.0, "unit": "s", "doc": "time constant of the creep"})
    k1_per_v: float = field(default=0.0029, metadata={"min": -1.0, "max": 1.0, "unit": "1/V", "doc": "true gauge 1 gain"})
    u_off1_v: float = field(default=1.4464, metadata={"min": 0.0, "max": 3.3, "unit": "V", "doc": "true gauge 1 offset"})
    k2_per_v: float = field(default=0.0025, metadata={"min": -1.0, "max": 1.0, "unit": "1/V", "doc": "true gauge 2 gain"})
    u_off2_v: float = field(default=1.6156, metadata={"min": 0.0, "max": 3.3, "unit": "V", "doc": "true gauge 2 offset"})
    gauge_noise_v: float = field(default=0.0005, metadata={"min": 0.0, "max": 1.0, "unit": "V", "doc": "standard deviation of the gauge noise (seeded)"})
    b_mm: float = field(default=1.45, metadata={"min": 0.01, "max": 50.0, "unit": "mm", "doc": "true distance of the strained surface from the neutral fibre"})
    segment_mm: float = field(default=85.0, metadata={"min": 1.0, "max": 1000.0, "unit": "mm", "doc": "true bimorph length"})
    passive_mm: float = field(default=18.0, metadata={"min": 0.0, "max": 1000.0, "unit": "mm", "doc": "true passive part length"})

    def __post_init__(self) -> None:
        cal = self.amp_calibration
        if len(cal) < 2 or any(len(p) != 2 for p in cal):
            raise ValueError("plant.mfc.amp_calibration needs at least 2 [pulse_us, volts] points")
        if any(b[0] <= a[0] or b[1] <= a[1] for a, b in zip(cal, cal[1:])):
            raise ValueError("plant.mfc.amp_calibration must be strictly increasing in pulse and volts")
        if self.k1_per_v == 0 or self.k2_per_v == 0:
            raise ValueError("plant.mfc.k1_per_v and k2_per_v must be non-zero")


class _Play:
    """Play (backlash) operator of width ``w``."""

    def __init__(self, w: float) -> None:
        self.half = 0.5 * w
        self.y = 0.0

    def __call__(self, x: float) -> float:
        self.y = min(max(self.y, x - self.half), x + self.half)
        return self.y


class MfcPlant:
    name = "mfc"

    def __init__(self, pwms: list[RecordingPwm], adcs: list[SimAdc], cfg: MfcPlantConfig, seed: int) -> None:
        self.pwms = pwms
        self.adcs = adcs
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self._cal_p = [p for p, _ in cfg.amp_calibration]
        self._cal_v = [v for _, v in cfg.amp_calibration]
        self.volts = [0.0] * len(pwms)  # amplifier outputs
        self.commanded = [0.0] * len(pwms)
        self.min_commanded = [math.inf] * len(pwms)
        self.max_commanded = [-math.inf] * len(pwms)
        self.out_of_limit_steps = 0
        self._play = [_Play(cfg.hysteresis_v), _Play(cfg.hysteresis_v)]
        self._creep = [0.0, 0.0]
        self.strains = [0.0, 0.0]
        self._last_ns: int | None = None
        self.geometry = SpineGeometry(cfg.segment_mm, cfg.passive_mm, cfg.b_mm)

    def decode(self, pwm: RecordingPwm) -> float | None:
        """The voltage a channel's pulse commands, or None (no command)."""
        if not pwm.enabled:
            return None
        p_us = pwm.pulse_ns / 1000.0
        cp, cv = self._cal_p, self._cal_v
        if not cp[0] <= p_us <= cp[-1]:
            return None
        i = min(max(bisect.bisect_right(cp, p_us), 1), len(cp) - 1)
        return cv[i - 1] + (p_us - cp[i - 1]) * (cv[i] - cv[i - 1]) / (cp[i] - cp[i - 1])

    def step(self, now_ns: int) -> None:
        c = self.cfg
        dt = 0.0 if self._last_ns is None else max(0, now_ns - self._last_ns) / 1e9
        self._last_ns = now_ns
        a = 1.0 - math.exp(-2.0 * math.pi * c.amp_bandwidth_hz * dt)
        for i, pwm in enumerate(self.pwms):
            v = self.decode(pwm)
            if pwm.enabled and pwm.pulse_ns > 0:
                if v is None:  # beyond the table: what the amplifier does is unknown, so it counts as a breach
                    self.out_of_limit_steps += 1
                    ask = self._cal_v[0] if pwm.pulse_ns / 1000.0 < self._cal_p[0] else self._cal_v[-1]
                else:
                    ask = v
                    self.out_of_limit_steps += not P1_MIN_VOLTS <= v <= P1_MAX_VOLTS
                self.min_commanded[i] = min(self.min_commanded[i], ask)
                self.max_commanded[i] = max(self.max_commanded[i], ask)
            self.commanded[i] = 0.0 if v is None else v
            self.volts[i] += (self.commanded[i] - self.volts[i]) * a
        kc = 1.0 - math.exp(-dt / c.creep_time_constant_s)
        gains = ((c.k1_per_v, c.u_off1_v), (c.k2_per_v, c.u_off2_v))
        for j in range(2):
            diff = self.volts[2 * j] - self.volts[2 * j + 1]
            inst = c.strain_per_volt * (self._play[j](diff) if c.hysteresis_v > 0 else diff)
            self._creep[j] += (c.creep_fraction * inst - self._creep[j]) * kc
            eps = inst + self._creep[j]
            self.strains[j] = eps
            k, u_off = gains[j]
            u = u_off + eps / k + (self.rng.normal(0.0, c.gauge_noise_v) if c.gauge_noise_v > 0 else 0.0)
            if j < len(self.adcs):
                self.adcs[j].set_volts(min(max(u, 0.0), 3.3))

    def true_spine_y_mm(self, l_mm: Any) -> Any:
        """The real lateral displacement along the spine (for tests and plots)."""
        return spine_xy(l_mm, self.strains[0], self.strains[1], self.geometry)[1]

    def close(self) -> None:
        """Nothing to release."""


def install(world: Any) -> MfcPlant:
    """The four amplifier PWM ports, the two gauge ADC ports and the plant, for ``_build_mfc_fish``."""
    pwms = [RecordingPwm(f"amp{i}", world.clock, period_ns=5_000_000) for i in range(1, 5)]
    adcs = [SimAdc(f"strain{j}", volts=1.65) for j in (1, 2)]
    for p in pwms:
        world.ports.add("pwm", p.name, lambda p=p: p)
    for a in adcs:
        world.ports.add("adc", a.name, lambda a=a: a)
    plant = MfcPlant(pwms, adcs, world.plant.mfc, world.plant.seed)
    world.add_device(plant)
    return plant
