"""The CPG (SPEC §3, seed 000 eq. 8): seed coupling as written, default coupling meets the command."""
from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.config import ConfigError, parse_config
from firmware_py.models.cpg import CpgCommand, CpgCommandError, CpgParams, HopfCpg
from firmware_py.models.cpg_measure import Tolerances, check_tolerances, command_errors, measure, simulate

DEFAULT = CpgParams()
SEED = CpgParams(coupling="seed")
TOL = Tolerances()
assert (TOL.amp_rel, TOL.amp_abs_deg, TOL.dir_deg, TOL.freq_rel, TOL.lag_deg) == (0.02, 0.5, 1.0, 0.005, 2.0)


def converged(params: CpgParams, cmd: CpgCommand, dt_s: float = 1e-3, cycles_after: float = 2.6):
    """Measure the swing over the whole cycles that follow the first two."""
    t, xi = simulate(params, cmd, (2.0 + cycles_after) / cmd.freq_hz, dt_s)
    return measure(t, xi, settle_s=2.0 / cmd.freq_hz, ref=cmd)


def assert_meets(m, cmd: CpgCommand) -> None:
    checks = check_tolerances(m, cmd)
    assert all(v is not False for v in checks.values()), (cmd, m, command_errors(m, cmd), checks)


# ---- the seed's equation, as written -------------------------------------------------

def eq8_rhs(s: np.ndarray, m1: float, m2: float, w: float, lag: float, h1=4.0, h2=5.0) -> np.ndarray:
    x1, y1, x2, y2 = s
    c, sn = math.cos(lag), math.sin(lag)
    r1, r2 = m1 - x1 * x1 - y1 * y1, m2 - x2 * x2 - y2 * y2
    return np.array([
        -w * y1 + x1 * r1,                                 # no oscillator 0: h1 term is zero
        w * x1 + y1 * r1 + h2 * (x2 * sn + y2 * c),
        -w * y2 + x2 * r2 + h1 * (x1 * c + y1 * sn),
        w * x2 + y2 * r2,                                  # no oscillator 3: h2 term is zero
    ])


def test_seed_coupling_integrates_eq8_as_printed() -> None:
    cmd = CpgCommand(freq_hz=1.0, amp_deg=30.0, dir_deg=30.0, lag_deg=40.0)
    cpg = HopfCpg(SEED, cmd)
    s = np.array(cpg.state())
    c1, c2 = cmd.components_deg()
    args = ((c1 / 6) ** 2, (c2 / 6) ** 2, 2 * math.pi, math.radians(40.0))
    h = 1e-4  # reference: RK4 at a tenth of the tick
    for _ in range(2000):
        for _ in range(10):
            k1 = eq8_rhs(s, *args)
            k2 = eq8_rhs(s + h / 2 * k1, *args)
            k3 = eq8_rhs(s + h / 2 * k2, *args)
            k4 = eq8_rhs(s + h * k3, *args)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        cpg.step(1e-3)
    assert cpg.xi1_deg == pytest.approx(6 * s[1], abs=0.02)
    assert cpg.xi2_deg == pytest.approx(6 * s[3], abs=0.02)
    assert np.abs(np.array(cpg.state()) - s).max() < 0.005


def test_seed_coupling_pulls_the_amplitudes_as_spec_measured() -> None:
    # SPEC §3: 30/0 deg at 1 Hz -> about 31 deg yaw and 10 deg pitch; 30/30 -> about 32.5/30
    m = converged(SEED, CpgCommand(freq_hz=1.0, amp_deg=30.0, dir_deg=0.0))
    assert m.yaw_amp_deg == pytest.approx(31.0, abs=0.5)
    assert m.pitch_amp_deg == pytest.approx(10.0, abs=0.5)
    m = converged(SEED, CpgCommand(freq_hz=1.0, amp_deg=30.0 * math.sqrt(2), dir_deg=45.0))
    assert m.yaw_amp_deg == pytest.approx(32.5, abs=0.5)
    assert m.pitch_amp_deg == pytest.approx(30.0, abs=0.5)
    assert not check_tolerances(m, CpgCommand(freq_hz=1.0, amp_deg=30.0 * math.sqrt(2), dir_deg=45.0))["yaw_amp"]


# ---- the default coupling meets the command ------------------------------------------

GRID = list(itertools.product([0.5, 1.5, 3.0], [0.0, 90.0, -90.0]))


@pytest.mark.parametrize("freq_hz,lag_deg", GRID)
def test_default_meets_the_command_over_the_grid(freq_hz: float, lag_deg: float) -> None:
    for amp, direction in itertools.product([10.0, 35.0, 60.0], range(0, 360, 30)):
        cmd = CpgCommand(freq_hz=freq_hz, amp_deg=amp, dir_deg=float(direction), lag_deg=lag_deg)
        assert_meets(converged(DEFAULT, cmd), cmd)


@settings(max_examples=30, deadline=None)
@given(st.floats(10, 60), st.floats(0.5, 3.0), st.floats(0, 360), st.sampled_from([0.0, 90.0, -90.0]))
def test_default_meets_any_command_in_the_ranges(amp: float, freq: float, direction: float, lag: float) -> None:
    cmd = CpgCommand(freq_hz=freq, amp_deg=amp, dir_deg=direction, lag_deg=lag)
    assert_meets(converged(DEFAULT, cmd), cmd)


@pytest.mark.parametrize("direction", [0.0, 180.0])
def test_yaw_only_command_does_not_swing_in_pitch(direction: float) -> None:
    for freq in (0.5, 1.0, 3.0):
        cmd = CpgCommand(freq_hz=freq, amp_deg=60.0, dir_deg=direction)
        m = converged(DEFAULT, cmd)
        assert m.pitch_amp_deg < 0.5
        assert m.yaw_amp_deg == pytest.approx(60.0, rel=0.02)
    assert converged(SEED, CpgCommand(amp_deg=30.0, dir_deg=0.0)).pitch_amp_deg > 5  # the seed's does


def test_ellipse_lag_sign_sets_the_sense_of_rotation() -> None:
    for lag in (90.0, -90.0):
        cmd = CpgCommand(freq_hz=1.0, amp_deg=40.0, dir_deg=45.0, lag_deg=lag)
        t, xi = simulate(DEFAULT, cmd, 4.0)
        tail = xi[t > 2.0]
        # signed area of the fluke trace in the (yaw, pitch) plane: lag +90 (pitch a quarter cycle behind
        # yaw) runs counterclockwise, -90 clockwise; the area is that of the commanded ellipse
        area = 0.5 * np.sum(tail[:-1, 0] * tail[1:, 1] - tail[1:, 0] * tail[:-1, 1]) / 2.0  # two cycles
        assert math.copysign(1.0, area) == math.copysign(1.0, lag)
        assert abs(area) == pytest.approx(math.pi * (40.0 / math.sqrt(2)) ** 2, rel=0.01)
        assert measure(t, xi, 2.0, cmd).lag_deg == pytest.approx(lag, abs=TOL.lag_deg)


@pytest.mark.parametrize("dt_ms", [0.25, 1.0, 2.0, 5.0, 10.0])
def test_tick_rate_is_a_parameter(dt_ms: float) -> None:
    cmd = CpgCommand(freq_hz=2.0, amp_deg=45.0, dir_deg=60.0, lag_deg=90.0)
    assert_meets(converged(DEFAULT, cmd, dt_s=dt_ms / 1e3, cycles_after=4.0), cmd)


def test_integration_is_stable_with_coarse_substeps() -> None:
    coarse = dataclasses.replace(DEFAULT, max_substep_s=0.05)
    for params in (coarse, dataclasses.replace(coarse, coupling="seed")):
        cpg = HopfCpg(params, CpgCommand(freq_hz=1.0, amp_deg=80.0, dir_deg=30.0))
        peak = 0.0
        for _ in range(400):
            cpg.step(0.05)  # 2 m h = 2 * (80/6)^2 * 0.05 = 17.8: explicit Euler would explode
            peak = max(peak, abs(cpg.xi1_deg), abs(cpg.xi2_deg))
        assert math.isfinite(peak) and peak < 120.0
    cpg = HopfCpg(coarse, CpgCommand(freq_hz=1.0, amp_deg=60.0, dir_deg=30.0))
    for _ in range(200):
        cpg.step(0.05)
    r1 = math.hypot(cpg.x1, cpg.y1) * 6
    assert r1 == pytest.approx(60.0 * math.cos(math.radians(30.0)), rel=1e-9)  # the limit cycle is kept exactly


# ---- smooth changes --------------------------------------------------------------------

cmd_s = st.builds(CpgCommand, freq_hz=st.floats(0.5, 3.0), amp_deg=st.floats(0.0, 60.0), dir_deg=st.floats(0, 360),
                  lag_deg=st.sampled_from([0.0, 90.0, -90.0, 30.0]), bias1_deg=st.floats(-10, 10),
                  bias2_deg=st.floats(-10, 10))


def run_switch(params: CpgParams, a: CpgCommand, b: CpgCommand, dt_s: float, after_cycles: float):
    cpg = HopfCpg(params, a)
    for _ in range(round(2.3 / a.freq_hz / dt_s)):
        cpg.step(dt_s)
    before = (cpg.xi1_deg, cpg.xi2_deg)
    cpg.set_command(b)
    xs = [before]
    for _ in range(round(after_cycles / b.freq_hz / dt_s)):
        cpg.step(dt_s)
        xs.append((cpg.xi1_deg, cpg.xi2_deg))
    return np.arange(len(xs)) * dt_s, np.array(xs)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cmd_s, cmd_s)
def test_a_change_of_command_never_steps_and_is_met_after_two_cycles(a: CpgCommand, b: CpgCommand) -> None:
    settle_s = 2.0 / b.freq_hz + 0.4  # two cycles, and time for the biases to slew (<= 20 deg at 60 deg/s)
    t, xi = run_switch(DEFAULT, a, b, 1e-3, settle_s * b.freq_hz + 2.6)
    # no step: no tick moves the output faster than the faster of the two swings (plus the bias slew)
    speed_bound = 2 * math.pi * max(a.freq_hz, b.freq_hz) * max(a.amp_deg, b.amp_deg) + DEFAULT.bias_slew_dps
    assert np.abs(np.diff(xi, axis=0)).max() <= 1.25 * speed_bound * 1e-3 + 1e-9
    if b.amp_deg >= 10.0 and abs(b.bias1_deg) + abs(b.bias2_deg) < 20:
        m = measure(t, xi, settle_s=settle_s, ref=b)
        checks = check_tolerances(m, b)
        assert all(checks[k] is not False for k in ("yaw_amp", "pitch_amp", "freq", "dir", "lag")), (a, b, m, checks)


def test_the_largest_jump_at_a_change_shrinks_with_the_tick() -> None:
    a = CpgCommand(freq_hz=1.0, amp_deg=20.0, dir_deg=10.0, lag_deg=90.0, bias1_deg=-5.0)
    b = CpgCommand(freq_hz=2.5, amp_deg=60.0, dir_deg=-10.0, lag_deg=-90.0, bias1_deg=5.0)
    jumps = []
    for dt in (1e-3, 0.5e-3, 0.25e-3):
        _, xi = run_switch(DEFAULT, a, b, dt, 0.2)
        jumps.append(np.abs(np.diff(xi, axis=0)).max())
    assert jumps[1] == pytest.approx(jumps[0] / 2, rel=0.15)  # a step would not shrink with dt
    assert jumps[2] == pytest.approx(jumps[0] / 4, rel=0.15)


def test_sign_flips_and_lag_flips_pass_through_zero_not_antiphase() -> None:
    # each would leave a Hopf oscillator held in antiphase by its own radial term
    for a, b in [(CpgCommand(amp_deg=50.0, dir_deg=20.0), CpgCommand(amp_deg=50.0, dir_deg=-20.0)),
                 (CpgCommand(amp_deg=50.0, dir_deg=155.0), CpgCommand(amp_deg=50.0, dir_deg=213.0)),
                 (CpgCommand(amp_deg=50.0, dir_deg=45.0, lag_deg=90.0), CpgCommand(amp_deg=50.0, dir_deg=45.0, lag_deg=-90.0))]:
        t, xi = run_switch(DEFAULT, a, b, 1e-3, 4.6)
        assert_meets(measure(t, xi, settle_s=2.0, ref=b), b)


def test_biases_slew_and_are_met() -> None:
    cmd = CpgCommand(freq_hz=1.0, amp_deg=20.0, dir_deg=45.0, bias1_deg=12.0, bias2_deg=-6.0)
    t, xi = simulate(DEFAULT, cmd, 6.0)
    assert np.abs(np.diff(xi, axis=0)).max() < 1e-3 * (2 * math.pi * 20 + 60 + 40)
    m = measure(t, xi, settle_s=2.0, ref=cmd)
    assert m.yaw_bias_deg == pytest.approx(12.0, abs=0.1)
    assert m.pitch_bias_deg == pytest.approx(-6.0, abs=0.1)
    assert_meets(m, cmd)


def test_zero_amplitude_holds_straight_and_restarts() -> None:
    cpg = HopfCpg(DEFAULT, CpgCommand(amp_deg=0.0))
    for _ in range(2000):
        cpg.step(1e-3)
    assert (cpg.xi1_deg, cpg.xi2_deg) == (0.0, 0.0)
    cpg.set_command(CpgCommand(amp_deg=30.0, dir_deg=90.0))
    xs = []
    for _ in range(4000):
        cpg.step(1e-3)
        xs.append(cpg.xi2_deg)
    assert max(xs[2000:]) == pytest.approx(30.0, rel=1e-3)
    assert abs(xs[0]) < 0.2  # it starts from straight


def test_starts_from_rest_without_a_step() -> None:
    for params in (DEFAULT, SEED):
        cpg = HopfCpg(params, CpgCommand(amp_deg=60.0, freq_hz=3.0, dir_deg=45.0, lag_deg=90.0))
        assert (cpg.xi1_deg, cpg.xi2_deg) == (0.0, 0.0)
        cpg.step(1e-3)
        assert abs(cpg.xi1_deg) < 1.2 and abs(cpg.xi2_deg) < 1.2


# ---- commands are checked ----------------------------------------------------------------

@pytest.mark.parametrize("field,value", [("freq_hz", math.nan), ("freq_hz", 0.0), ("freq_hz", 50.0),
                                         ("amp_deg", -1.0), ("amp_deg", math.inf), ("amp_deg", 100.0),
                                         ("dir_deg", math.nan), ("lag_deg", -math.inf), ("bias1_deg", 90.0),
                                         ("bias2_deg", math.nan), ("amp_deg", True), ("freq_hz", "1")])
def test_bad_commands_are_refused_and_nothing_changes(field: str, value: object) -> None:
    cpg = HopfCpg(DEFAULT, CpgCommand(amp_deg=30.0))
    for _ in range(500):
        cpg.step(1e-3)
    before = (cpg.command, cpg.state())
    with pytest.raises(CpgCommandError, match=f"{field} = .* refused: give a finite number.*previous command stays"):
        cpg.set_command(dataclasses.replace(cpg.command, **{field: value}))
    assert (cpg.command, cpg.state()) == before
    cpg.step(1e-3)
    assert all(math.isfinite(v) for v in cpg.state())


def test_commands_are_normalised() -> None:
    cpg = HopfCpg(DEFAULT)
    c = cpg.set_command(CpgCommand(freq_hz=1, amp_deg=10, dir_deg=-90, lag_deg=270))
    assert (c.dir_deg, c.lag_deg, type(c.freq_hz)) == (270.0, -90.0, float)
    assert cpg.set_command(CpgCommand(lag_deg=-180.0)).lag_deg == 180.0
    with pytest.raises(ValueError, match="dt_s"):
        cpg.step(0.0)
    with pytest.raises(ValueError, match="dt_s"):
        cpg.step(math.nan)


def test_config_section() -> None:
    cfg = parse_config({"cpg": {"coupling": "seed", "amp_deg": 20.0, "dir_deg": 0.0}}).cpg
    assert cfg.params().coupling == "seed" and (cfg.params().h1, cfg.params().h2, cfg.params().k) == (4.0, 5.0, 6.0)
    assert cfg.command() == CpgCommand(amp_deg=20.0, dir_deg=0.0)
    for bad in ({"coupling": "other"}, {"freq_hz": 6.0}, {"amp_deg": 90.0}, {"freq_min_hz": 2.0, "freq_max_hz": 1.0},
                {"h1": math.nan}):
        with pytest.raises(ConfigError, match="cpg"):
            parse_config({"cpg": bad})


def test_runs_are_bit_identical() -> None:
    cmd = CpgCommand(freq_hz=1.7, amp_deg=33.0, dir_deg=123.0, lag_deg=90.0, bias1_deg=3.0)
    a = simulate(DEFAULT, cmd, 3.0)[1]
    b = simulate(DEFAULT, cmd, 3.0)[1]
    assert np.array_equal(a, b)
