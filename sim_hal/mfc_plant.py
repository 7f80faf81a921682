"""The simulated MFC fish: four AMD2012 amplifiers, two MFC bimorphs, two strain gauges.

Signal path (SPEC §9), each step:

1. amplifier i reads its PWM port ``amp<i>`` and decodes the pulse through the
   plant's own ("true") calibration table; a disabled channel or a pulse
   outside the table's range is no command and the output goes to 0 V; the
   output follows as a first-order lag (``amp_bandwidth_hz``);
2. bimorph j's strain follows the voltage difference of its pair (I: amp1 - amp2,
   II: amp3 - amp4) through :mod:`sim_hal.plant.bimorph`: piezo hysteresis (a
   Prandtl-Ishlinskii operator, ``hysteresis_fraction`` of the stroke), creep, and the
   first bending mode with the added mass of water, all on by default;
3. gauge j reads ``u = u_off + ε/k`` (the plant's own k, u_off) plus seeded Gaussian
   noise, clipped to 0..3.3 V, into ``SimAdc``.

**The strain law, fitted to the seed's numbers** (seed 001 §6.3): at its largest
quasi-static bend the seed's gauges read u1 = 0.4 V, u2 = 1.73 V and the last marker
(the end of bimorph II) was almost 33 mm off the axis. The seed's own calibration (eq. 12)
with b = 1.45 mm puts that pose at 25.1 mm: the seed's numbers do not agree with each
other, and a plant that reaches its data must differ from its model. We keep the geometry
(L = 85, z = 18, b = 1.45 mm) and the offsets u_off of eq. 12 and scale both gauge gains by
the one factor s that puts the tip at 33.0 mm for (0.4 V, 1.73 V): s = 1.3208 (bisection on
eqs. 5-10, :func:`seed_anchor`), so k1 = 0.00383, k2 = 0.00330 V⁻¹. That bend was bimorph I
at full drive (X1 = 100 %), so the settled static strain at a 2000 V pair difference is
ε = k1·(1.4464 − 0.4) = 0.00401 (``full_drive_strain``): 2.0 ppm/V, more than a free P1
strain (0.75-0.9 ppm/V), as SPEC §9 notes. Held at X1 = −1 the plant's gauge 1 then reads
0.40 V and its tip is 33.9 mm off the axis (gauge 2 at its offset: bimorph II straight).
The firmware's nominal ``[strain]`` is eq. 12: until ``caudal strain record`` and
``calibrate`` find these k, it sees this fish's bends 24 % short.

The plant also watches what the amplifiers are asked for, independently of
the firmware: the lowest and highest voltage each pulse encodes, and how many
steps saw a pulse encoding a voltage outside the MFC P1 limits
(-500 ... +1500 V), ``out_of_limit_steps``. It is the simulated camera of the
calibration experiment too (:meth:`MfcPlant.markers_mm`: the markers' true positions
plus the seed's optical noise).
"""
from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.models.spine import SpineGeometry, spine_xy
from sim_hal.adc import SimAdc
from sim_hal.plant.bimorph import BendingMode, Creep, PrandtlIshlinskii, static_gain_per_volt, water_mode_hz
from sim_hal.pwm import RecordingPwm

P1_MIN_VOLTS = -500.0
P1_MAX_VOLTS = 1500.0


@dataclass(frozen=True, slots=True)
class MfcPlantConfig:
    """``[plant.mfc]``: the simulated amplifiers', MFCs' and gauges' true parameters."""

    amp_calibration: tuple[tuple[float, float], ...] = field(default=((1000.0, -500.0), (2000.0, 1500.0)),
        metadata={"doc": "[[pulse_us, volts], ...] the amplifiers really follow"})
    amp_bandwidth_hz: float = field(default=200.0, metadata={"min": 0.1, "max": 100_000.0, "unit": "Hz",
        "doc": "first-order bandwidth of each amplifier"})
    full_drive_strain: float = field(default=0.00401, metadata={"min": 0.0, "max": 0.05,
        "doc": "settled static strain at full_drive_volts from rest (fitted to the seed's largest bend: 33 mm at u1 = 0.4 V)"})
    full_drive_volts: float = field(default=2000.0, metadata={"min": 1.0, "max": 2000.0, "unit": "V",
        "doc": "the pair difference full_drive_strain is stated at (X = 1 of -500...+1500 V)"})
    hysteresis_fraction: float = field(default=0.15, metadata={"min": 0.0, "max": 0.5,
        "doc": "opening of a full-drive hysteresis loop at zero, as a fraction of its stroke (piezo: 0.10-0.20; 0 = none)"})
    creep_fraction: float = field(default=0.06, metadata={"min": 0.0, "max": 1.0,
        "doc": "extra strain creep adds, as a fraction of the instantaneous strain (0 = no creep)"})
    creep_time_constant_s: float = field(default=1.5, metadata={"min": 0.001, "max": 1000.0, "unit": "s", "doc": "time constant of the creep"})
    mode_air_hz: float = field(default=8.0, metadata={"min": 0.1, "max": 1000.0, "unit": "Hz",
        "doc": "first bending mode in air (the CFC plate with its MFCs and tail fin)"})
    added_mass_ratio: float = field(default=4.0, metadata={"min": 0.0, "max": 100.0,
        "doc": "the water's added mass over the body's own, per length: rho*pi*h^2/4 for a body h high (0 = in air)"})
    mode_damping: float = field(default=0.25, metadata={"min": 0.01, "max": 5.0, "doc": "damping ratio of the first bending mode (in water)"})
    k1_per_v: float = field(default=0.00383, metadata={"min": -1.0, "max": 1.0, "unit": "1/V",
        "doc": "true gauge 1 gain (eq. 12's 0.0029 scaled by 1.3208 to the seed's 33 mm)"})
    u_off1_v: float = field(default=1.4464, metadata={"min": 0.0, "max": 3.3, "unit": "V", "doc": "true gauge 1 offset"})
    k2_per_v: float = field(default=0.00330, metadata={"min": -1.0, "max": 1.0, "unit": "1/V",
        "doc": "true gauge 2 gain (eq. 12's 0.0025 scaled by 1.3208)"})
    u_off2_v: float = field(default=1.6156, metadata={"min": 0.0, "max": 3.3, "unit": "V", "doc": "true gauge 2 offset"})
    gauge_noise_v: float = field(default=0.0005, metadata={"min": 0.0, "max": 1.0, "unit": "V",
        "doc": "standard deviation of the gauge noise (seeded)"})
    marker_noise_mm: float = field(default=0.007, metadata={"min": 0.0, "max": 10.0, "unit": "mm",
        "doc": "standard deviation of the simulated camera's marker positions (the seed's optical RMS error)"})
    b_mm: float = field(default=1.45, metadata={"min": 0.01, "max": 50.0, "unit": "mm",
        "doc": "true distance of the strained surface from the neutral fibre"})
    segment_mm: float = field(default=85.0, metadata={"min": 1.0, "max": 1000.0, "unit": "mm", "doc": "true bimorph length"})
    passive_mm: float = field(default=18.0, metadata={"min": 0.0, "max": 1000.0, "unit": "mm", "doc": "true passive part length"})

    def __post_init__(self) -> None:
        cal = self.amp_calibration
        if len(cal) < 2 or any(len(p) != 2 for p in cal):
            raise ValueError("plant.mfc.amp_calibration needs at least 2 [pulse_us, volts] points")
        if any(b[0] <= a[0] or b[1] <= a[1] for a, b in itertools.pairwise(cal)):
            raise ValueError("plant.mfc.amp_calibration must be strictly increasing in pulse and volts")
        if self.k1_per_v == 0 or self.k2_per_v == 0:
            raise ValueError("plant.mfc.k1_per_v and k2_per_v must be non-zero")

    @property
    def mode_hz(self) -> float:
        """The first bending mode where the fish is (in water, unless added_mass_ratio = 0)."""
        return water_mode_hz(self.mode_air_hz, self.added_mass_ratio)


def seed_anchor(tip_mm: float = 33.0, u1_v: float = 0.4, u2_v: float = 1.73,
                geom: SpineGeometry = SpineGeometry()) -> tuple[float, float]:
    """(s, strain): the factor on eq. 12's gains that puts the tip ``tip_mm`` off the axis for the
    seed's gauge readings, and bimorph I's strain there (see the module doc)."""
    k1, off1, k2, off2 = 0.0029, 1.4464, 0.0025, 1.6156

    def tip(s: float) -> float:
        return abs(float(spine_xy(geom.length_mm, s * k1 * (u1_v - off1), s * k2 * (u2_v - off2), geom)[1]))

    lo, hi = 0.1, 10.0
    for _ in range(100):  # the tip grows with s over this range
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if tip(mid) < tip_mm else (lo, mid)
    s = 0.5 * (lo + hi)
    return s, abs(s * k1 * (u1_v - off1))


class MfcPlant:
    name = "mfc"

    def __init__(self, pwms: list[RecordingPwm], adcs: list[SimAdc], cfg: MfcPlantConfig, seed: int) -> None:
        self.pwms = pwms
        self.adcs = adcs
        self.cfg = cfg
        self.rng = np.random.default_rng(seed)
        self._camera = np.random.default_rng([seed, 7])  # its own stream: the gauges' noise does not depend on it
        self._cal_p = [p for p, _ in cfg.amp_calibration]
        self._cal_v = [v for _, v in cfg.amp_calibration]
        self.volts = [0.0] * len(pwms)  # amplifier outputs
        self.commanded = [0.0] * len(pwms)
        self.min_commanded = [math.inf] * len(pwms)
        self.max_commanded = [-math.inf] * len(pwms)
        self.out_of_limit_steps = 0
        self.hysteresis = [PrandtlIshlinskii.for_fraction(cfg.hysteresis_fraction, cfg.full_drive_volts)
                           if cfg.hysteresis_fraction > 0 else None for _ in range(2)]
        self.creep = [Creep(cfg.creep_fraction, cfg.creep_time_constant_s) for _ in range(2)]
        self.modes = [BendingMode(cfg.mode_hz, cfg.mode_damping) for _ in range(2)]
        self.gain_per_volt = static_gain_per_volt(cfg.full_drive_strain, cfg.full_drive_volts, self.hysteresis[0],
                                                  cfg.creep_fraction)
        self.strains = [0.0, 0.0]
        self._last_ns: int | None = None
        self.geometry = SpineGeometry(cfg.segment_mm, cfg.passive_mm, cfg.b_mm)
        self._gains = ((cfg.k1_per_v, cfg.u_off1_v), (cfg.k2_per_v, cfg.u_off2_v))
        self._lag: tuple[float, float] = (-1.0, 0.0)  # (dt, the amplifiers' lag factor at that dt): once per dt
        # per channel: (enabled, pulse_ns) last seen -> (commanded volts or None, asked volts or None, breach 0/1)
        self._decoded: list[tuple[tuple[bool, int], tuple[float | None, float | None, int]] | None] = [None] * len(pwms)
        self._noise: list[float] = []  # the gauges' noise, drawn in blocks: the same numbers, in the same order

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

    def _channel(self, pwm: RecordingPwm) -> tuple[float | None, float | None, int]:
        """(commanded volts or None, volts asked for or None when no pulse, 1 if that is a breach) of a channel."""
        v = self.decode(pwm)
        if not (pwm.enabled and pwm.pulse_ns > 0):
            return v, None, 0
        if v is None:  # beyond the table: what the amplifier does is unknown, so it counts as a breach
            return v, self._cal_v[0] if pwm.pulse_ns / 1000.0 < self._cal_p[0] else self._cal_v[-1], 1
        return v, v, int(not P1_MIN_VOLTS <= v <= P1_MAX_VOLTS)

    def _gauge_noise_v(self) -> float:
        """The next gauge noise sample: ``rng.normal`` drawn 256 at a time (numpy's Generator gives a block the
        same numbers as as many single draws: one call instead of one per gauge and tick)."""
        if not self._noise:
            self._noise = self.rng.normal(0.0, self.cfg.gauge_noise_v, size=256).tolist()
            self._noise.reverse()
        return self._noise.pop()

    def step(self, now_ns: int) -> None:
        c = self.cfg
        dt = 0.0 if self._last_ns is None else max(0, now_ns - self._last_ns) / 1e9
        self._last_ns = now_ns
        if self._lag[0] != dt:  # the same every lockstep tick
            self._lag = (dt, 1.0 - math.exp(-2.0 * math.pi * c.amp_bandwidth_hz * dt))
        a = self._lag[1]
        volts, commanded, decoded = self.volts, self.commanded, self._decoded
        for i, pwm in enumerate(self.pwms):
            key = (pwm.enabled, pwm.pulse_ns)
            seen = decoded[i]
            if seen is not None and seen[0] == key:  # the same pulse: min/max already hold its voltage
                v, ask, breach = seen[1]
                self.out_of_limit_steps += breach
            else:
                v, ask, breach = found = self._channel(pwm)
                decoded[i] = (key, found)
                if ask is not None:
                    self.out_of_limit_steps += breach
                    self.min_commanded[i] = min(self.min_commanded[i], ask)
                    self.max_commanded[i] = max(self.max_commanded[i], ask)
            commanded[i] = 0.0 if v is None else v
            volts[i] += (commanded[i] - volts[i]) * a
        noisy = c.gauge_noise_v > 0
        for j in range(2):
            diff = volts[2 * j] - volts[2 * j + 1]
            hyst = self.hysteresis[j]
            inst = self.gain_per_volt * (hyst(diff) if hyst is not None else diff)
            eps = self.modes[j](self.creep[j](inst, dt), dt)
            self.strains[j] = eps
            k, u_off = self._gains[j]
            u = u_off + eps / k + (self._gauge_noise_v() if noisy else 0.0)
            if j < len(self.adcs):
                self.adcs[j].set_volts(min(max(u, 0.0), 3.3))

    def true_spine_y_mm(self, l_mm: Any) -> Any:
        """The real lateral displacement along the spine (for tests and plots)."""
        return spine_xy(l_mm, self.strains[0], self.strains[1], self.geometry)[1]

    def true_tip_mm(self) -> tuple[float, float]:
        """Where the spine's tip (the end of bimorph II) really is, (x, y) mm."""
        x, y = spine_xy(self.geometry.length_mm, self.strains[0], self.strains[1], self.geometry)
        return float(x), float(y)

    def markers_mm(self, l_mm: list[float]) -> list[tuple[float, float]]:
        """The simulated camera: the markers at arc lengths ``l_mm``, (x, y) mm, with optical noise."""
        x, y = spine_xy(np.asarray(l_mm, dtype=float), self.strains[0], self.strains[1], self.geometry)
        sd = self.cfg.marker_noise_mm
        noise = self._camera.normal(0.0, sd, size=(2, len(l_mm))) if sd > 0 else np.zeros((2, len(l_mm)))
        return [(float(a + da), float(b + db)) for a, b, da, db in zip(x, y, noise[0], noise[1])]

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
