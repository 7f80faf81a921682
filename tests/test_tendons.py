"""The dolphin's tendons and spine: what makes the plant differ from the firmware's constant curvature.

Each effect is checked on its own against what its physics says (stretch lowers the gain by the
stiffness ratio; friction makes up and down strokes differ; slack makes a dead band; weight droops
the pitch plane only; an external moment bends the tail), and with the defaults together: a planar
sweep as in caudal identify has the seed's kind of misfit (R² 0.99-0.9999, RMSE 0.2-2 deg).
"""
from __future__ import annotations

import dataclasses
import math

import pytest

from firmware_py.config.schema import ConfigError
from firmware_py.models.identification import fit_tendon_offset
from firmware_py.models.kinematics import joint_from_drive_deg
from sim_hal.plant.tail import TailPlant, TailPlantConfig
from sim_hal.plant.tail_spine import SpineConfig, TendonSpine
from sim_hal.plant.tendons import TendonConfig, stretch_for_tension_mm, tension_n
from sim_hal.plant_config import load_plant_config

KIN = TailPlantConfig().kinematics
WEIGHTLESS = SpineConfig(tail_mass_kg=0.0, displaced_volume_l=0.0)
FRICTIONLESS = TendonConfig(friction=0.0)


def _spine(tendons: TendonConfig = TendonConfig(), spine: SpineConfig = SpineConfig()) -> TendonSpine:
    return TendonSpine(KIN, tendons, spine)


def _move(ts: TendonSpine, g1: tuple[float, float], g2: tuple[float, float], n: int = 200) -> tuple[float, float]:
    """Drive the discs from g1 to g2 in small steps, as the actuators do; the last pose."""
    for i in range(1, n + 1):
        pose = ts.pose_deg(g1[0] + (g2[0] - g1[0]) * i / n, g1[1] + (g2[1] - g1[1]) * i / n)
    return pose


def _yaw(pose: tuple[float, float]) -> float:
    return pose[0] * math.cos(math.radians(pose[1]))


def _pitch(pose: tuple[float, float]) -> float:
    return pose[0] * math.sin(math.radians(pose[1]))


def test_ideal_tendons_are_exactly_eq_7():
    ts = _spine(TendonConfig(ideal=True))
    for g in ((30.0, -20.0), (0.0, 0.0), (90.0, 90.0), (-45.0, 10.0)):
        assert ts.pose_deg(*g) == joint_from_drive_deg(*g, KIN)


def test_tendon_law_toe_then_linear_and_its_inverse():
    k, toe = 2.5, 1.5
    assert tension_n(-0.1, k, toe) == (0.0, 0.0)  # slack: a thread pushes nothing
    t, s = tension_n(0.75, k, toe)
    assert t == pytest.approx(0.5 * k * 0.75 ** 2 / toe) and s == pytest.approx(k * 0.5)
    assert tension_n(3.0, k, toe) == (pytest.approx(k * (3.0 - 0.75)), k)
    for t in (0.5, 1.875, 6.0):
        assert tension_n(stretch_for_tension_mm(t, k, toe), k, toe)[0] == pytest.approx(t)


def test_stretch_makes_the_tail_bend_less_than_constant_curvature_by_the_stiffness_ratio():
    tendons = dataclasses.replace(FRICTIONLESS, toe_mm=0.0, pretension_n=20.0)  # both taut, linear
    ts = _spine(tendons, WEIGHTLESS)
    theta = _yaw(ts.pose_deg(10.0, 0.0))
    ideal = joint_from_drive_deg(10.0, 0.0, KIN)[0]
    k_spine = WEIGHTLESS.stiffness_nmm_per_rad(KIN.l_mm)
    k_tendons = 2.0 * tendons.stiffness_n_per_mm * KIN.b_mm ** 2
    assert theta == pytest.approx(ideal * k_tendons / (k_tendons + k_spine), rel=1e-9)


def test_friction_makes_up_and_down_strokes_differ_and_leaves_a_bend_at_zero():
    ts = _spine(spine=WEIGHTLESS)
    up = _move(ts, (0.0, 0.0), (40.0, 0.0))
    _move(ts, (40.0, 0.0), (80.0, 0.0))
    down = _move(ts, (80.0, 0.0), (40.0, 0.0))
    assert _yaw(down) - _yaw(up) > 0.5  # the down stroke ends higher: hysteresis
    rest = _move(ts, (40.0, 0.0), (0.0, 0.0))
    assert 0.05 < _yaw(rest) < 1.0  # stuck on the side it came from
    neg = _move(ts, (0.0, 0.0), (-80.0, 0.0))
    back = _move(ts, (-80.0, 0.0), (0.0, 0.0))
    assert -1.0 < _yaw(back) < -0.05 and _yaw(neg) < -60.0
    still = _spine(dataclasses.replace(FRICTIONLESS), WEIGHTLESS)
    a = _move(still, (0.0, 0.0), (40.0, 0.0))
    _move(still, (40.0, 0.0), (80.0, 0.0))
    assert _move(still, (80.0, 0.0), (40.0, 0.0)) == pytest.approx(a, abs=1e-9)  # no friction, no loop


def test_slack_is_a_dead_band_and_pretension_is_not():
    slack = _spine(TendonConfig(pretension_n=0.0, slack_mm=1.0, friction=0.0), WEIGHTLESS)
    inside = 0.8 / (KIN.r_mm * math.cos(KIN.eps_rad))  # disc angle (rad) taking up 0.8 of the 1 mm slack
    assert slack.pose_deg(math.degrees(inside), 0.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert slack.pose_deg(5.0, 0.0)[0] > 0.5
    taut = _spine(TendonConfig(friction=0.0), WEIGHTLESS)
    assert taut.pose_deg(math.degrees(inside), 0.0)[0] > 0.5 * joint_from_drive_deg(math.degrees(inside), 0.0, KIN)[0]
    with pytest.raises(ValueError, match="set one of them to 0"):
        TendonConfig(pretension_n=2.0, slack_mm=0.5)
    with pytest.raises(ConfigError, match=r"plant\.tendons"):
        load_plant_config({"tendons": {"pretension_n": 2.0, "slack_mm": 0.5}})


def test_weight_droops_the_pitch_plane_only_and_buoyancy_carries_some_of_it():
    ts = _spine(FRICTIONLESS)
    rest = ts.pose_deg(0.0, 0.0)
    assert _pitch(rest) < -1.0 and abs(_yaw(rest)) < 1e-9
    in_air = _spine(FRICTIONLESS, dataclasses.replace(SpineConfig(), fluid_density_kg_m3=1.2))
    assert _pitch(in_air.pose_deg(0.0, 0.0)) < 1.5 * _pitch(rest)
    neutral = _spine(FRICTIONLESS, dataclasses.replace(SpineConfig(), tail_mass_kg=0.5, cg_mm=215.0))
    assert neutral.pose_deg(0.0, 0.0)[0] == pytest.approx(0.0, abs=1e-9)  # 0.5 kg in 0.5 l at one point


def test_an_external_moment_bends_the_tail_and_defaults_to_zero():
    ts = _spine(FRICTIONLESS, WEIGHTLESS)
    assert ts.external_moment_nm == (0.0, 0.0) and ts.pose_deg(0.0, 0.0) == (0.0, 0.0)
    ts.set_external_moment_nm(0.0, 0.2)  # 0.2 N m lifting the tail
    lifted = ts.pose_deg(0.0, 0.0)
    assert _pitch(lifted) > 0.5 and abs(_yaw(lifted)) < 1e-9
    ts.set_external_moment_nm(-0.1, math.nan)  # not finite: ignored
    assert ts.external_moment_nm == (0.0, 0.2)
    ts.set_external_moment_nm(0.0, 0.0)
    assert ts.pose_deg(0.0, 0.0)[0] == pytest.approx(0.0, abs=1e-9)


def test_the_tail_plant_maps_drive_angles_through_the_tendons():
    plant = TailPlant()
    plant.set_gamma1_deg(60.0)
    plant.advance_to(0)
    theta, _phi = plant.joint_deg()
    assert theta < joint_from_drive_deg(60.0, 0.0, plant.params)[0] and theta > 40.0
    assert plant.state().theta_deg == theta and plant.spine is not None


@pytest.mark.parametrize("plane, step", [(0, 10.0), (1, 5.0)])
def test_with_the_defaults_a_planar_sweep_misfits_as_the_seeds_did(plane, step):
    ts = _spine()
    rest = _move(ts, (0.0, 0.0), (0.0, 0.0))
    gammas, thetas, at = [], [], (0.0, 0.0)
    for i in range(int(90 / step) + 1):
        g = i * step
        nxt = (g, 0.0) if plane == 0 else (0.0, g)
        pose = _move(ts, at, nxt)
        at = nxt
        gammas.append(g)
        thetas.append((_yaw if plane == 0 else _pitch)(pose) - (_yaw if plane == 0 else _pitch)(rest))
    slant = KIN.eps_rad if plane == 0 else KIN.delta_rad
    fit = fit_tendon_offset(gammas, thetas, KIN.r_mm, slant)
    assert 0.99 < fit.r2 < 0.9999 and 0.2 < fit.rmse_deg < 2.0
    offset = KIN.b_mm if plane == 0 else KIN.a_mm
    assert 1.05 * offset < fit.offset_mm < 1.4 * offset  # effective: the stretch makes it look longer


def _height_mm(s_mm: float, theta_rad: float, l_mm: float) -> float:
    """How high the point at arc length ``s_mm`` is on a tail bent by ``theta_rad`` (constant curvature along
    the spine of length ``l_mm``, then straight)."""
    on_arc = min(s_mm, l_mm)
    u = theta_rad * on_arc / l_mm
    z = on_arc * (1.0 - math.cos(u)) / u if u != 0.0 else 0.0
    return z + max(s_mm - l_mm, 0.0) * math.sin(theta_rad)


@pytest.mark.parametrize("cg_mm, cb_mm", [(240.0, 215.0), (150.0, 120.0), (240.0, 180.0)])
@pytest.mark.parametrize("theta_deg", [-60.0, -8.0, 0.01, 3.0, 45.0, 85.0])
def test_weight_and_buoyancy_do_their_virtual_work_on_the_pitch_bend(cg_mm, cb_mm, theta_deg):
    """The generalized force of gravity is -(W dz_cg/dtheta - B dz_cb/dtheta), the points on the fluke or on the
    spine (derivative of the heights by central differences)."""
    cfg = SpineConfig(cg_mm=cg_mm, cb_mm=cb_mm)
    ts = _spine(spine=cfg)
    th, h = math.radians(theta_deg), 1e-6
    rise = [(_height_mm(s, th + h, KIN.l_mm) - _height_mm(s, th - h, KIN.l_mm)) / (2 * h) for s in (cg_mm, cb_mm)]
    weight = cfg.tail_mass_kg * 9.80665
    buoyancy = cfg.fluid_density_kg_m3 * cfg.displaced_volume_l * 1e-3 * 9.80665
    assert ts.gravity_pitch_nmm(th) == pytest.approx(-(weight * rise[0] - buoyancy * rise[1]), rel=1e-6, abs=1e-6)
