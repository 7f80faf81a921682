"""The seed's thrust findings (seed 000 §IV.B-C, SPEC §10) that the model shows, through the firmware's own chain.

Each point is a sweep point (tools.sweep.point.run_point: CPG -> IK -> motor and servo -> the tail on its tendons in
the tank -> the F/T box -> the rig task), with the defaults. What is asserted is the model's behaviour with stated
tolerances, not a timing. The flexible fluke's lower thrust and moment is asserted at 1 Hz and 30 deg, the one
condition the seed compares the flukes at (Fig. 9). The 60 deg row is asserted as the model gives it: rising then
falling, its maximum at 1.5-2 Hz and about 2.2 N (the seed's 2.90 N at 1.5 Hz is not reached), its pitch moment
largest at 3 Hz near the seed's 4.61 N m (the joint's travel is calibrated to that); and what makes it fall: the
drive (with the swing prescribed, ``[plant.tendons] ideal``, the thrust keeps rising). docs/thrust.md has the numbers
and why. Each margin below is about half of what the model gives today, so a change of physics that flips a finding
fails, and noise does not.
"""
from __future__ import annotations

import copy
from typing import Any

import pytest

from firmware_py.config import load_config
from tools.sweep.point import Plan, Point, run_point
from tools.sweep.run import base_table

pytestmark = pytest.mark.slow

PLAN = Plan(settle_cycles=1.0, measure_cycles=2.0, rest_s=0.3)


@pytest.fixture(scope="module")
def points() -> dict[tuple[float, float, str, str], dict[str, Any]]:
    table = base_table(load_config(profile="dolphin"))
    want = [(1.0, 30.0, j, k) for j in ("free", "locked") for k in ("rigid", "flexible")]
    want += [(1.0, 10.0, "free", "rigid"), (1.0, 50.0, "free", "rigid")]
    out = {}
    for f, a, j, k in want:
        r = run_point(table, Point(f, a, 90.0, j, k), PLAN)
        assert r["status"] == "ok", r
        out[(f, a, j, k)] = r
    return out


def test_with_the_joint_free_the_thrust_is_positive_and_grows_with_amplitude(points) -> None:
    row = [points[(1.0, a, "free", "rigid")] for a in (10.0, 30.0, 50.0)]
    thrust = [r["thrust_mean_n"] for r in row]
    assert 0.0 < thrust[0] < thrust[1] < thrust[2]
    assert thrust[1] > 0.2  # N: clearly positive at Fig. 9's 30 deg, 1 Hz
    moment = [r["pitch_moment_abs_mean_nm"] for r in row]
    assert moment[0] < moment[1] < moment[2]  # mean |T_x| grows with amplitude too


def test_with_the_joint_locked_the_rigid_fluke_makes_next_to_no_thrust(points) -> None:
    free, locked = points[(1.0, 30.0, "free", "rigid")], points[(1.0, 30.0, "locked", "rigid")]
    assert abs(locked["thrust_mean_n"]) < 0.1 * free["thrust_mean_n"]
    assert locked["alpha_amp_deg"] < 3.0  # no attack angle: the fluke stays square to the flow


def test_locked_the_flexible_fluke_pushes_a_little_and_more_than_the_rigid_one(points) -> None:
    rigid, flexible = points[(1.0, 30.0, "locked", "rigid")], points[(1.0, 30.0, "locked", "flexible")]
    assert 0.0 < flexible["thrust_mean_n"] and flexible["thrust_mean_n"] > rigid["thrust_mean_n"] + 0.03
    assert flexible["thrust_mean_n"] < 0.6 * points[(1.0, 30.0, "free", "rigid")]["thrust_mean_n"]  # slightly


def test_with_the_joint_free_the_flexible_fluke_lowers_both_the_pitch_moment_and_the_thrust(points) -> None:
    rigid, flexible = points[(1.0, 30.0, "free", "rigid")], points[(1.0, 30.0, "free", "flexible")]
    assert flexible["thrust_mean_n"] < 0.95 * rigid["thrust_mean_n"]
    assert flexible["pitch_moment_abs_mean_nm"] < 0.9 * rigid["pitch_moment_abs_mean_nm"]
    assert flexible["thrust_mean_n"] > 0.0  # still clearly positive


def test_at_30_deg_and_1_hz_the_pitch_moments_stay_within_6_nm(points) -> None:
    for (f, a, _, _), r in points.items():
        if (f, a) == (1.0, 30.0):
            assert -6.0 < r["pitch_moment_min_nm"] and r["pitch_moment_max_nm"] < 6.0


def test_the_force_cycle_follows_the_attack_angle_cycle(points) -> None:
    assert points[(1.0, 30.0, "free", "rigid")]["sync_corr"] > 0.5  # thrust against 90 - alpha


SEED_MOMENT_MAX_NM = 4.6113  # seed 000 sec. IV.B: mean |T_x| at 3 Hz and 60 deg, the maximum of Fig. 10
SEED_THRUST_MAX_N = 2.8996   # the same, the thrust at 1.5 Hz and 60 deg


@pytest.fixture(scope="module")
def row60() -> dict[tuple[str, float, str], dict[str, Any]]:
    """The 60 deg row: the defaults, and with the swing prescribed by the discs (ideal tendons, an unloaded spine)."""
    table = base_table(load_config(profile="dolphin"))
    ideal = copy.deepcopy(table)
    ideal.setdefault("plant", {}).setdefault("tendons", {})["ideal"] = True
    want = [("tendons", f, "rigid") for f in (1.0, 1.5, 2.0, 3.0)] + [("tendons", 2.5, "flexible")]
    want += [("ideal", f, "rigid") for f in (1.0, 2.0, 3.0)] + [("ideal", f, "flexible") for f in (2.0, 3.0)]
    out = {}
    for drive, f, fluke in want:
        r = run_point(table if drive == "tendons" else ideal, Point(f, 60.0, 90.0, "free", fluke), PLAN)
        assert r["status"] == "ok", r
        out[(drive, f, fluke)] = r
    return out


def test_at_60_deg_the_thrust_rises_then_falls_with_frequency(row60) -> None:
    thrust = {f: row60[("tendons", f, "rigid")]["thrust_mean_n"] for f in (1.0, 1.5, 2.0, 3.0)}
    top = max(thrust[1.5], thrust[2.0])
    assert thrust[1.0] < thrust[1.5] and top > 1.05 * thrust[3.0]  # the model falls 10 % from 2 to 3 Hz
    assert top > 0.6 * SEED_THRUST_MAX_N  # the model's ~2.2 N: 23 % under the seed's maximum


def test_at_60_deg_the_pitch_moment_is_largest_at_3_hz_near_the_seeds_maximum(row60) -> None:
    moment = {f: row60[("tendons", f, "rigid")]["pitch_moment_abs_mean_nm"] for f in (1.0, 1.5, 2.0, 3.0)}
    assert moment[1.0] < moment[1.5] < moment[2.0] < moment[3.0]
    assert abs(moment[3.0] - SEED_MOMENT_MAX_NM) < 0.15 * SEED_MOMENT_MAX_NM  # the joint's travel is calibrated to it


def test_the_fall_at_60_deg_comes_from_the_drive_not_from_the_fluke(row60) -> None:
    swing = {f: row60[("tendons", f, "rigid")]["amp_achieved_deg"] for f in (1.0, 3.0)}
    assert swing[3.0] < 0.8 * swing[1.0]  # on its tendons, under the water's load, the tail swings less (55 -> 37 deg)
    prescribed = [row60[("ideal", f, "rigid")] for f in (1.0, 2.0, 3.0)]
    assert max(r["amp_achieved_deg"] for r in prescribed) < 1.02 * min(r["amp_achieved_deg"] for r in prescribed)
    thrust = [r["thrust_mean_n"] for r in prescribed]
    assert thrust[0] < thrust[1] < thrust[2] and thrust[2] > 2.0 * row60[("tendons", 3.0, "rigid")]["thrust_mean_n"]


def test_with_the_swing_prescribed_the_flexible_fluke_lowers_both_the_thrust_and_the_moment(row60) -> None:
    for f in (2.0, 3.0):
        rigid, flexible = row60[("ideal", f, "rigid")], row60[("ideal", f, "flexible")]
        assert flexible["thrust_mean_n"] < 0.9 * rigid["thrust_mean_n"]
        assert flexible["pitch_moment_abs_mean_nm"] < 0.9 * rigid["pitch_moment_abs_mean_nm"]


def test_on_its_tendons_the_flexible_fluke_lets_the_tail_swing_past_the_command(row60) -> None:
    """The model's, not the seed's (docs/thrust.md): the folded fluke is a light load, and the tail on its tendons rings."""
    prescribed = row60[("ideal", 2.0, "rigid")]["amp_achieved_deg"]  # eq. 7's swing with the plant's geometry
    assert row60[("tendons", 2.5, "flexible")]["amp_achieved_deg"] > 1.05 * prescribed
