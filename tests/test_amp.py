"""AMD2012: calibration table, the [amplifier] section's refusals, jog amp --dry-run."""
from __future__ import annotations

import json
import math
import subprocess

import pytest

from hypothesis import given, settings, strategies as st

from drivers.amd2012 import (AmplifierConfig, AmplifierConfigError, Calibration, amp_grid, count_volts,
                             nearest_count)
from drivers.f28069_epwm import choose_timing
from firmware_py.config import ConfigError, parse_config
from conftest import caudal_cmd


def test_spec_default_map():
    cal = Calibration(AmplifierConfig().calibration)
    assert cal.volts_to_pulse_us(-500) == 1000.0 and cal.volts_to_pulse_us(1500) == 2000.0
    assert cal.volts_to_pulse_us(0) == pytest.approx(1250.0) and cal.volts_to_pulse_us(500) == pytest.approx(1500.0)
    assert cal.pulse_us_to_volts(1100.0) == pytest.approx(-300.0)  # 2 V per us
    # never extrapolated: beyond the table the ends hold
    assert cal.volts_to_pulse_us(1e9) == 2000.0 and cal.pulse_us_to_volts(500.0) == -500.0


def test_piecewise_table():
    cal = Calibration(((1000.0, -500.0), (1400.0, 0.0), (2000.0, 1500.0)))
    assert cal.volts_to_pulse_us(0.0) == pytest.approx(1400.0)
    assert cal.pulse_us_to_volts(1700.0) == pytest.approx(750.0)
    for v in (-500, -250, 0, 700, 1500):
        assert cal.pulse_us_to_volts(cal.volts_to_pulse_us(v)) == pytest.approx(v)


TABLES = [((1000.0, -500.0), (2000.0, 1500.0)), ((950.0, -500.0), (1300.0, 100.0), (2050.0, 1500.0)),
          ((1000.0, -500.0), (1250.0, 0.0), (1500.0, 400.0), (2000.0, 1500.0))]


@pytest.mark.parametrize("table", TABLES)
@pytest.mark.parametrize("period_ns, sysclk_hz", [(5_000_000, 90_000_000), (2_500_000, 90_000_000),
                                                  (7_300_000, 60_000_001)])
def test_the_tabulated_grid_is_the_calibration_bit_for_bit(table, period_ns, sysclk_hz):
    cal, timing = Calibration(table), choose_timing(period_ns, sysclk_hz)
    grid = amp_grid(cal, timing)
    assert grid is amp_grid(Calibration(table), timing)  # one table for every channel alike
    assert grid.first > 0 and grid.last < timing.tbprd and grid.last - grid.first > 1000
    for c in range(timing.tbprd + 1):  # inside the table and beyond its ends, every count
        assert grid.count_pulse_ns(c) == timing.counts_to_int_ns(c)
        v = grid.count_volts(c)
        assert v == count_volts(cal, timing, c) and math.copysign(1.0, v) == math.copysign(1.0, count_volts(cal, timing, c))


@settings(max_examples=400, deadline=None)
@given(table=st.sampled_from(TABLES), volts=st.one_of(st.floats(-2000.0, 3000.0), st.sampled_from([-500.0, 0.0, -0.0, 1500.0])))
def test_the_grids_nearest_count_is_the_calibrations(table, volts):
    cal, timing = Calibration(table), choose_timing(5_000_000)
    assert amp_grid(cal, timing).nearest_count(volts) == nearest_count(cal, timing, volts)


@pytest.mark.parametrize("table, match", [
    ({"max_volts": 1600.0}, "amplifier.max_volts"),
    ({"min_volts": -600.0}, "amplifier.min_volts"),
    ({"min_volts": 800.0, "max_volts": 700.0}, "envelope"),
    ({"safe_volts": 1400.0, "max_volts": 1000.0}, "safe_volts"),
    ({"slew_v_per_s": 0.0}, "amplifier.slew_v_per_s"),
    ({"max_volts": math.nan}, "amplifier.max_volts"),
    ({"calibration": [[1000.0, 1500.0], [2000.0, -500.0]]}, "strictly increasing"),
    ({"calibration": [[1000.0, -100.0], [2000.0, 1000.0]]}, "not the whole envelope"),
    ({"calibration": [[1000.0, -500.0]]}, "at least 2"),
    ({"calibration": [[1000.0, -500.0], [6000.0, 1500.0]]}, "period"),
    ({"period_us": 100000.0}, "amplifier.period_us"),
])
def test_bad_amplifier_config_is_refused(table, match):
    with pytest.raises(ConfigError, match=match):
        parse_config({"amplifier": table})


def test_direct_construction_refuses_too():
    with pytest.raises(AmplifierConfigError, match="MFC P1"):
        AmplifierConfig(max_volts=2000.0)
    assert AmplifierConfig(min_volts=-100.0, max_volts=900.0, safe_volts=0.0).max_volts == 900.0


def _jog(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*caudal_cmd(), "jog", "amp", *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("volts, cmpa, pulse_us", [(-500, 11250, 1000.0), (500, 16875, 1500.0), (1500, 22500, 2000.0)])
def test_jog_amp_dry_run_spec_numbers(volts, cmpa, pulse_us):
    r = _jog("--channel", "3", "--volts", str(volts), "--dry-run", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["tbprd"] == 56249 and d["cmpa"] == cmpa and d["pulse_us"] == pytest.approx(pulse_us)
    assert d["volts_applied"] == pytest.approx(volts) and d["clamped"] is False
    assert (d["hspclkdiv"], d["clkdiv"]) == (1, 8) and d["channel"] == 3


def test_jog_amp_clamps_outside_the_envelope():
    d = json.loads(_jog("--channel", "1", "--volts", "2000", "--dry-run", "--json").stdout)
    assert d["clamped"] is True and d["volts_applied"] == pytest.approx(1500.0) and d["cmpa"] == 22500
    d = json.loads(_jog("--channel", "1", "--volts", "-900", "--dry-run", "--json").stdout)
    assert d["clamped"] is True and d["volts_applied"] == pytest.approx(-500.0)
    d = json.loads(_jog("--channel", "2", "--volts", "0", "--dry-run", "--json").stdout)
    assert d["clamped"] is False and abs(d["volts_applied"]) < 0.1  # 1.25 ms is 14062.5 counts: the nearest is 0.088 V
    assert abs(d["quantisation_error_ns"]) <= 8 / 90e6 * 1e9 / 2 + 1e-6


def test_jog_amp_uses_the_configured_envelope(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text("[amplifier]\nmin_volts = -200.0\nmax_volts = 1000.0\n")
    d = json.loads(_jog("--channel", "4", "--volts", "1200", "--dry-run", "--json", "--config", str(f)).stdout)
    assert d["clamped"] is True and d["volts_applied"] <= 1000.0 and d["volts_applied"] == pytest.approx(1000.0, abs=0.2)
    f.write_text("[amplifier]\nmax_volts = 1700.0\n")
    r = _jog("--channel", "4", "--volts", "100", "--dry-run", "--json", "--config", str(f))
    assert r.returncode == 2 and "max_volts" in r.stderr and json.loads(r.stdout)["error"] == "usage"


def test_jog_amp_bad_input():
    assert _jog("--channel", "5", "--volts", "0", "--dry-run").returncode == 2
    r = _jog("--channel", "1", "--volts", "inf", "--dry-run", "--json")
    assert r.returncode == 2 and "finite" in r.stderr and json.loads(r.stdout)["error"] == "usage"  # the error object
