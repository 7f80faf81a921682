"""Eq. 11: k_i, u_off,i from marker displacements; the caudal strain CLI."""
from __future__ import annotations

import json
import subprocess
import tomllib

import numpy as np
import pytest

from firmware_py.models.spine import GaugeParams, SpineGeometry
from firmware_py.models.strain_calibration import (
    SEED_MARKERS_MM, CalibrationData, CalibrationError, _linear_start, calibrate, seed_protocol_tests, synthesize,
)
from conftest import caudal_cmd

TRUE = GaugeParams(k1_per_v=0.0031, u_off1_v=1.52, k2_per_v=0.0022, u_off2_v=1.58)


def test_markers_are_the_seeds():
    assert len(SEED_MARKERS_MM) == 8 and SEED_MARKERS_MM[-1] == 188.0
    assert np.allclose(np.diff(SEED_MARKERS_MM), 22.5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_known_parameters_from_noisy_markers(seed):
    d = synthesize(TRUE, SEED_MARKERS_MM, seed_protocol_tests(), noise_mm=0.1, seed=seed)
    r = calibrate(d)
    p = r.params
    assert r.converged
    assert p.k1_per_v == pytest.approx(TRUE.k1_per_v, rel=0.01) and p.k2_per_v == pytest.approx(TRUE.k2_per_v, rel=0.03)
    assert p.u_off1_v == pytest.approx(TRUE.u_off1_v, abs=0.005) and p.u_off2_v == pytest.approx(TRUE.u_off2_v, abs=0.02)
    assert r.rmse_mm == pytest.approx(0.1, rel=0.15) and r.r2 > 0.999
    # the truth lies within a few standard errors
    for est, true, se in zip((p.k1_per_v, p.u_off1_v, p.k2_per_v, p.u_off2_v),
                             (TRUE.k1_per_v, TRUE.u_off1_v, TRUE.k2_per_v, TRUE.u_off2_v), r.stderr):
        assert abs(est - true) < 5 * se


def test_exact_data_give_exact_parameters():
    d = synthesize(TRUE, SEED_MARKERS_MM, seed_protocol_tests(10), noise_mm=0.0)
    r = calibrate(d)
    assert r.rmse_mm < 1e-6
    assert r.params.k1_per_v == pytest.approx(TRUE.k1_per_v, rel=1e-6)
    assert r.params.u_off2_v == pytest.approx(TRUE.u_off2_v, abs=1e-6)


def test_large_bends_need_the_exact_model():
    strong = GaugeParams(0.012, 1.60, 0.011, 1.70)  # segment rotations near 25 deg
    d = synthesize(strong, SEED_MARKERS_MM, seed_protocol_tests(), noise_mm=0.05, seed=4)
    r = calibrate(d)
    assert 20.0 < r.max_rotation_deg < 45.0
    assert r.params.k1_per_v == pytest.approx(strong.k1_per_v, rel=0.01) and r.rmse_mm < 0.07
    start = _linear_start(d, SpineGeometry())  # the small-angle model alone is clearly off
    assert abs(start[0] - strong.k1_per_v) > 5 * abs(r.params.k1_per_v - strong.k1_per_v)


def test_degenerate_data_are_refused_with_what_to_measure():
    only_one = [(u, 1.6) for u in np.linspace(1.0, 2.2, 15)]  # bimorph II never actuated
    d = synthesize(TRUE, SEED_MARKERS_MM, only_one, noise_mm=0.05)
    with pytest.raises(CalibrationError, match="u2_v varies"):
        calibrate(d)
    near = CalibrationData.of([10.0, 20.0, 30.0, 40.0], [1, 2, 1, 2], [1, 2, 1, 2], [0, 0, 0, 0])
    with pytest.raises(CalibrationError, match="bimorph II"):
        calibrate(near)
    with pytest.raises(CalibrationError, match="non-finite"):
        CalibrationData.of([1.0], [np.nan], [1.0], [0.0])
    with pytest.raises(CalibrationError, match="4 parameters"):
        calibrate(CalibrationData.of([100.0] * 3, [1, 2, 3], [1, 2, 3], [0, 1, 2]))


def _strain(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*caudal_cmd(), "strain", *args], capture_output=True, text=True, timeout=60)


def test_cli_synth_calibrate_and_write_config(tmp_path):
    csv_path = tmp_path / "markers.csv"
    r = _strain("synth", "--out", str(csv_path), "--k1", "0.0031", "--u-off1", "1.52", "--k2", "0.0022",
                "--u-off2", "1.58", "--noise-mm", "0.05", "--seed", "3")
    assert r.returncode == 0, r.stderr
    cfg = tmp_path / "robot.toml"
    cfg.write_text('# my fish\n[robot]\nprofile = "mfc-fish"\n')
    r = _strain("calibrate", str(csv_path), "--json", "--write-config", str(cfg))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["k1_per_v"] == pytest.approx(0.0031, rel=0.01) and d["u_off1_v"] == pytest.approx(1.52, abs=0.005)
    assert d["rmse_mm"] == pytest.approx(0.05, rel=0.2) and d["written_to"] == str(cfg)
    t = tomllib.loads(cfg.read_text())
    assert t["robot"]["profile"] == "mfc-fish" and t["strain"]["k2_per_v"] == pytest.approx(d["k2_per_v"])
    assert cfg.read_text().startswith("# my fish\n")  # the rest of the file is kept as written
    r = _strain("calibrate", str(csv_path))
    assert r.returncode == 0 and "eps1 = " in r.stdout


def test_cli_bad_files(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("l_mm,u1_v,y_mm\n1,2,3\n")
    r = _strain("calibrate", str(bad))
    assert r.returncode == 2 and "u2_v" in r.stderr
    r = _strain("calibrate", str(tmp_path / "missing.csv"))
    assert r.returncode == 2 and "cannot read" in r.stderr


def test_cli_shape():
    r = _strain("shape", "--u1", "0.4", "--u2", "1.73", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["tip_y_mm"] == pytest.approx(-25.06, abs=0.01) and len(d["points_mm"]) == 9
