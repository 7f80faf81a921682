"""The simulated MFC fish's plant: the strain law fitted to the seed, hysteresis, creep, the bending mode.

Each effect is measured through the plant's public interface (PWM in, strain / gauge / tip / markers
out) and checked against what its model says: the static law and the gauge equation; the seed's
largest bend (u1 = 0.40 V, 33 mm); a full-drive loop opening by the configured fraction of its stroke
and a decaying sine bringing it back; creep reaching its fraction with its time constant; the bending
mode's resonance where the added mass of water puts it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sim_hal.adc import SimAdc
from sim_hal.clock import VirtualClock
from sim_hal.mfc_plant import MfcPlant, MfcPlantConfig, seed_anchor
from sim_hal.pwm import RecordingPwm

MS = 1_000_000
STATIC = {"hysteresis_fraction": 0.0, "creep_fraction": 0.0, "mode_air_hz": 400.0, "added_mass_ratio": 0.0, "mode_damping": 0.7}


class Rig:
    """The plant with its four PWM inputs driven by X per pair (complementary, -500...+1500 V)."""

    def __init__(self, **cfg: float) -> None:
        self.pwms = [RecordingPwm(f"amp{i}", VirtualClock(), period_ns=5_000_000) for i in range(1, 5)]
        for p in self.pwms:
            p.write_pulse_ns(1_500_000)  # +500 V each: no difference, no strain
            p.enable(True)
        self.adcs = [SimAdc("strain1"), SimAdc("strain2")]
        self.cfg = MfcPlantConfig(**{"gauge_noise_v": 0.0, **cfg})
        self.plant = MfcPlant(self.pwms, self.adcs, self.cfg, seed=1)
        self.t = 0

    def drive(self, x1: float, x2: float = 0.0) -> None:
        for j, x in enumerate((x1, x2)):
            for i, v in enumerate((500.0 + 1000.0 * x, 500.0 - 1000.0 * x)):
                self.pwms[2 * j + i].write_pulse_ns(round((1000.0 + (v + 500.0) / 2.0) * 1000.0))

    def run(self, ms: int, x=None) -> list[float]:
        out = []
        for _ in range(ms):
            if x is not None:
                self.drive(x(self.t / 1e3))
            self.plant.step(self.t * MS)
            out.append(self.plant.strains[0])
            self.t += 1
        return out

    def reset(self, amp: float = 1.0, cycles: int = 20, freq_hz: float = 2.0) -> None:
        """A sine decaying linearly from ``amp`` to 0 (the seed's reset before each static point)."""
        total, t0 = cycles / freq_hz, self.t / 1e3
        self.run(round(total * 1e3),
                 lambda t: amp * max(0.0, 1.0 - (t - t0) / total) * math.sin(2 * math.pi * freq_hz * (t - t0)))


def test_the_static_law_and_the_gauge_equation():
    r = Rig(**STATIC)
    r.drive(1.0, -0.25)
    r.run(200)
    full = r.cfg.full_drive_strain
    assert r.plant.strains[0] == pytest.approx(full, rel=1e-6)
    assert r.plant.strains[1] == pytest.approx(-0.25 * full, rel=1e-6)
    assert r.adcs[0].volts == pytest.approx(1.4464 + full / 0.00383, rel=1e-6)
    assert r.adcs[1].volts == pytest.approx(1.6156 - 0.25 * full / 0.00330, rel=1e-6)
    r.pwms[2].enable(False)  # no command: that amplifier goes to 0 V
    r.run(200)
    assert r.plant.strains[1] == pytest.approx(full * (0.0 - (500.0 + 250.0)) / 2000.0, rel=1e-4)  # 0 V - 750 V
    assert r.plant.out_of_limit_steps == 0
    r.pwms[3].write_pulse_ns(2_300_000)  # beyond the table: an unknown amplifier output, counted
    r.run(3)
    assert r.plant.out_of_limit_steps == 3


def test_the_default_plant_reaches_the_seeds_largest_bend():
    s, strain = seed_anchor()
    assert s == pytest.approx(1.3208, abs=1e-4) and strain == pytest.approx(0.00401, abs=5e-6)
    c = MfcPlantConfig()
    assert (c.k1_per_v, c.k2_per_v, c.full_drive_strain) == (round(0.0029 * s, 5), round(0.0025 * s, 5), round(strain, 5))
    assert (c.hysteresis_fraction, c.creep_fraction) == (0.15, 0.06) and c.mode_hz < 5.0  # on by default
    r = Rig()
    r.reset()
    r.drive(-1.0)  # bimorph I at full drive, as the seed's 100 % of X1; bimorph II unpowered (no difference)
    r.run(10_000)  # a static hold: the creep settles
    assert r.adcs[0].volts == pytest.approx(0.40, abs=0.01) and r.adcs[1].volts == pytest.approx(1.6156, abs=0.002)
    x, y = r.plant.true_tip_mm()
    assert abs(y) == pytest.approx(33.9, abs=0.2) and 183.0 < x < 186.0  # the seed: almost 33 mm (u2 = 1.73 V there)


def test_a_full_drive_cycle_opens_by_the_hysteresis_fraction_and_a_decaying_sine_resets_it():
    r = Rig(hysteresis_fraction=0.15, creep_fraction=0.0, mode_air_hz=400.0, added_mass_ratio=0.0, mode_damping=0.7)
    period_ms = 4000
    xs, eps = [], []
    for k in range(3 * period_ms):  # slow: the mode plays no part
        x = math.sin(2 * math.pi * k / period_ms)
        r.drive(x)
        r.plant.step(r.t * MS)
        r.t += 1
        if k >= 2 * period_ms:
            xs.append(x)
            eps.append(r.plant.strains[0])
    xs, eps = np.array(xs), np.array(eps)
    near0 = np.abs(xs) < 0.002
    opening = np.ptp(eps[near0])
    assert opening / np.ptp(eps) == pytest.approx(0.15, abs=0.01)
    assert eps.max() == pytest.approx(r.cfg.full_drive_strain, rel=0.01)  # loop tips on the first-loading curve
    r.drive(1.0)
    r.run(500)
    r.drive(0.0)
    r.run(500)
    remanent = r.plant.strains[0]
    assert remanent > 0.04 * r.cfg.full_drive_strain  # does not return to neutral (the seed's observation)
    r.reset()
    assert abs(r.plant.strains[0]) < 0.01 * r.cfg.full_drive_strain


def test_creep_reaches_its_fraction_with_its_time_constant():
    r = Rig(hysteresis_fraction=0.0, creep_fraction=0.2, creep_time_constant_s=0.5, mode_air_hz=400.0,
            added_mass_ratio=0.0, mode_damping=0.7)
    inst = r.cfg.full_drive_strain / 1.2  # the static law holds once the creep has settled
    r.drive(1.0)
    r.run(50)
    assert r.plant.strains[0] < 1.03 * inst
    r.run(450)  # one time constant
    assert r.plant.strains[0] == pytest.approx(inst * (1 + 0.2 * (1 - math.exp(-1))), rel=0.01)
    r.run(5000)
    assert r.plant.strains[0] == pytest.approx(r.cfg.full_drive_strain, rel=1e-3)


def _gain(freq_hz: float, **cfg: float) -> tuple[float, float]:
    """(amplitude ratio, phase lag deg) of strain against the linear law for a small sine drive."""
    r = Rig(hysteresis_fraction=0.0, creep_fraction=0.0, **cfg)
    n = round(12 / freq_hz * 1000)
    out = np.array(r.run(n, lambda t: 0.2 * math.sin(2 * math.pi * freq_hz * t)))[n // 2:]
    t = (np.arange(n)[n // 2:]) / 1e3
    s, c = np.sin(2 * math.pi * freq_hz * t), np.cos(2 * math.pi * freq_hz * t)
    a, b = 2 * np.mean(out * s), 2 * np.mean(out * c)
    return math.hypot(a, b) / (0.2 * r.cfg.full_drive_strain), -math.degrees(math.atan2(b, a))


def test_the_bending_mode_with_the_added_mass_of_water_makes_the_frequency_matter():
    c = MfcPlantConfig()
    assert c.mode_hz == pytest.approx(8.0 / math.sqrt(5.0))
    zeta = c.mode_damping
    for f in (0.2, 1.0, c.mode_hz, 8.0):
        r = f / c.mode_hz
        want = 1.0 / math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
        gain, lag = _gain(f)
        assert gain == pytest.approx(want, rel=0.02), f  # the amplifier's 200 Hz lag adds a little
        assert lag == pytest.approx(math.degrees(math.atan2(2 * zeta * r, 1 - r * r)), abs=2.0), f
    in_air = _gain(8.0, added_mass_ratio=0.0)[0]
    assert in_air == pytest.approx(1.0 / (2 * zeta), rel=0.03)  # in air the resonance is at 8 Hz


def test_the_simulated_camera_sees_the_markers_with_the_seeds_optical_noise():
    r = Rig(**STATIC)
    r.drive(0.5, -0.5)
    r.run(200)
    l_mm = [188.0 - 22.5 * (7 - i) for i in range(8)]
    true_y = r.plant.true_spine_y_mm(np.array(l_mm))
    seen = np.array([r.plant.markers_mm(l_mm) for _ in range(200)])  # (shots, markers, xy)
    assert np.allclose(seen[:, :, 1].mean(axis=0), true_y, atol=0.003)
    assert np.std(seen[:, :, 1] - true_y) == pytest.approx(0.007, rel=0.15)
    assert r.plant.true_tip_mm()[1] == pytest.approx(float(r.plant.true_spine_y_mm(188.0)))


def test_the_gauge_noise_is_the_seeded_normal_stream_sample_by_sample():
    """Each gauge reading carries the next draw of ``default_rng(seed).normal(0, sd)``, gauge 1 then gauge 2 per
    step, over many steps (the plant draws them in blocks: the same numbers as one draw at a time)."""
    sd = 0.002
    r = Rig(gauge_noise_v=sd, **STATIC)
    ref = np.random.default_rng(1)
    for _ in range(700):
        r.run(1)
        for adc, (k, u_off), eps in zip(r.adcs, ((r.cfg.k1_per_v, r.cfg.u_off1_v), (r.cfg.k2_per_v, r.cfg.u_off2_v)),
                                        r.plant.strains):
            assert adc.volts == min(max(u_off + eps / k + ref.normal(0.0, sd), 0.0), 3.3)


def test_a_pulse_held_still_counts_its_breach_at_every_step():
    r = Rig(**STATIC)
    r.pwms[0].write_pulse_ns(2_100_000)  # beyond the table's 2000 us: counted as a breach, asked at +1500 V
    r.run(5)
    assert r.plant.out_of_limit_steps == 5
    assert r.plant.max_commanded[0] == 1500.0
    r.pwms[0].write_pulse_ns(1_500_000)
    r.run(3)
    assert r.plant.out_of_limit_steps == 5
    assert r.plant.min_commanded[0] == 500.0 and r.plant.max_commanded[0] == 1500.0


def test_the_hysteresis_is_rate_independent_an_input_held_changes_nothing():
    """Holding an input for any number of steps gives the output of one step with it: the path, not the time."""
    from sim_hal.plant.bimorph import PrandtlIshlinskii

    inputs = [1500.0 * math.sin(k / 7.0) * math.exp(-k / 90.0) for k in range(200)]
    once, held = PrandtlIshlinskii.for_fraction(0.15, 2000.0), PrandtlIshlinskii.for_fraction(0.15, 2000.0)
    for k, v in enumerate(inputs):
        out = once(v)
        for _ in range(1 + k % 4):
            assert held(v) == out
