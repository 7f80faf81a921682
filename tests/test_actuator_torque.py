"""The HT-S-6025 and HS-7940TN plants against a load: the torque-speed line bounds their speed, a load beyond stall
drives them back, and without a load they move exactly as before (sim_hal/ht_motor_plant.py, servo_plant.py)."""
from __future__ import annotations

import math

import pytest

from firmware_py.config import parse_config
from sim_hal.clock import VirtualClock
from sim_hal.ht_motor_plant import MotorPlant, MotorPlantConfig
from sim_hal.pwm import RecordingPwm
from sim_hal.servo_plant import ServoPlant, ServoPlantConfig
from tools.runner import open_session


def _constant(torque_nm: float):
    return lambda angle_deg: (torque_nm, 0.0)


def _motor_speed_rpm(load) -> float:
    m = MotorPlant(MotorPlantConfig())
    m.load = load
    m.command("position", 3600.0)  # far: the loop asks for full speed
    for _ in range(300):
        m.advance(0.001)
    return m.vel_dps / 6.0


def test_the_motor_slows_along_its_torque_speed_line_and_a_load_past_stall_drives_it_back() -> None:
    cfg = MotorPlantConfig()
    assert _motor_speed_rpm(None) == pytest.approx(cfg.max_speed_rpm)
    half = _motor_speed_rpm(_constant(0.5 * cfg.peak_torque_nm))
    assert half == pytest.approx(0.5 * cfg.no_load_speed_rpm, rel=1e-6)
    assert _motor_speed_rpm(_constant(1.25 * cfg.peak_torque_nm)) == pytest.approx(-0.25 * cfg.no_load_speed_rpm, rel=1e-6)
    assert _motor_speed_rpm(_constant(-0.5 * cfg.peak_torque_nm)) == pytest.approx(cfg.max_speed_rpm)  # a helping load: the loop's cap


def _load_current_a(load_x_stall: float) -> float:
    """The share of the motor's current its load draws, after 0.3 s against a constant load (x the stall torque)."""
    cfg = MotorPlantConfig()
    m = MotorPlant(cfg)
    m.load = _constant(load_x_stall * cfg.peak_torque_nm)
    m.command("position", 3600.0)
    for _ in range(300):
        m.advance(0.001)
    rest = (cfg.idle_current_a + cfg.peak_current_a * abs(m.accel_dps2) / cfg.max_accel_dps2
            + 0.5 * abs(m.vel_dps) / (cfg.max_speed_rpm * 6.0))
    return m.current_a - rest


def test_a_load_past_stall_back_drives_the_motor_at_its_current_limit_not_beyond() -> None:
    """The load's current is the torque the motor gives against it over the torque constant; a load heavier than the
    stall torque back-drives the motor at its current limit (it drew the load's whole torque, and with stiff tendons
    tripped the over-temperature fault in seconds)."""
    limit = _load_current_a(1.0)
    assert limit == pytest.approx(5.24, rel=0.01)  # 3 N m at 0.573 N m/A (400 rpm no-load from 24 V): the plant's doc
    assert _load_current_a(0.5) == pytest.approx(0.5 * limit)
    assert _load_current_a(1.25) == pytest.approx(limit) and _load_current_a(3.0) == pytest.approx(limit)


def test_the_motor_with_a_zero_load_moves_bit_for_bit_as_without_one() -> None:
    a, b = MotorPlant(MotorPlantConfig()), MotorPlant(MotorPlantConfig())
    b.load = _constant(0.0)
    for pl in (a, b):
        pl.command("position", 40.0)
    for _ in range(200):
        a.advance(0.001)
        b.advance(0.001)
        assert (a.pos_deg, a.vel_dps) == (b.pos_deg, b.vel_dps)


@pytest.mark.parametrize("mode,value", [("position", 90.0), ("speed", 900.0), ("power", -800)])
def test_the_loaded_substep_loop_matches_one_substep_at_a_time_bit_for_bit(mode: str, value: float) -> None:
    fast, slow = MotorPlant(MotorPlantConfig()), MotorPlant(MotorPlantConfig())
    for pl in (fast, slow):
        pl.load = lambda g: (0.02 * g, 0.02)  # a spring: 0.02 N m per deg
        pl.command(mode, value)
    dt = fast.substep_s
    for n in (1, 3, 10, 7, 25):
        fast.advance(n * dt)  # takes the load once, then n substeps in advance's loop
        slow.take_load()
        for _ in range(n):
            slow.substep(dt)
        assert (fast.pos_deg, fast.vel_dps, fast.accel_dps2) == (slow.pos_deg, slow.vel_dps, slow.accel_dps2)


def _servo_speed_dps(torque_nm: float | None) -> float:
    clock = VirtualClock()
    pwm = RecordingPwm("servo", clock)
    plant = ServoPlant(pwm, object(), ServoPlantConfig(time_constant_s=0.0))
    if torque_nm is not None:
        plant.load = _constant(torque_nm)
    pwm.write_pulse_ns(2_400_000)
    pwm.enable(True)
    plant.step(0)
    plant.step(10_000_000)
    a = plant.angle_deg
    plant.step(20_000_000)
    return (plant.angle_deg - a) / 0.01


def test_the_servo_slows_along_its_torque_speed_line() -> None:
    cfg = ServoPlantConfig()
    assert _servo_speed_dps(None) == pytest.approx(cfg.speed_deg_per_s)
    assert _servo_speed_dps(0.5 * cfg.stall_torque_nm) == pytest.approx(0.5 * cfg.speed_deg_per_s)
    assert _servo_speed_dps(1.5 * cfg.stall_torque_nm) == pytest.approx(-0.5 * cfg.speed_deg_per_s)


def test_in_the_simulated_robot_the_tendons_load_both_actuators() -> None:
    cfg = parse_config({"robot": {"profile": "dolphin"}, "cpg": {"amp_deg": 40.0, "dir_deg": 45.0, "freq_hz": 1.0}})
    s = open_session(cfg)
    try:
        motor, servo = s.world.device("motor").plant, s.world.device("servo")
        seen = []
        s.firmware.scheduler.add_after_tick(lambda k, now: seen.append((motor.load_torque_nm, servo.load_torque_nm)))
        s.firmware.run(2.0)
        assert max(abs(m) for m, _ in seen[1000:]) > 0.1 and max(abs(v) for _, v in seen[1000:]) > 0.1
        assert motor.current_a > MotorPlantConfig().idle_current_a
    finally:
        s.close()


def test_a_weak_motor_cannot_swing_the_tail_in_water_as_far() -> None:
    """The same swing in the tank with the default motor and with one of a tenth of its torque."""
    from tools.sweep.point import Plan, Point, run_point
    from tools.sweep.run import base_table
    from firmware_py.config import load_config

    table = base_table(load_config(profile="dolphin"))
    plan = Plan(settle_cycles=1.0, measure_cycles=1.0, rest_s=0.2)
    point = Point(1.0, 40.0, 90.0, "free", "rigid")
    strong = run_point(table, point, plan)
    table["plant"].setdefault("motor", {})["peak_torque_nm"] = 0.1 * MotorPlantConfig().peak_torque_nm
    weak = run_point(table, point, plan)
    assert strong["status"] == weak["status"] == "ok"
    assert weak["amp_achieved_deg"] < 0.8 * strong["amp_achieved_deg"]
    assert weak["thrust_mean_n"] < strong["thrust_mean_n"]
    assert math.isfinite(weak["thrust_mean_n"])
