"""Typed configuration: defaults, validation errors that name the key, dump round trip."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field

import pytest

from firmware_py.config import ConfigError, RobotConfig, dump_config, load_config, parse_config
from firmware_py.config.schema import load_section


def test_defaults_are_valid_and_dump_round_trips(tmp_path):
    cfg = load_config()
    assert cfg.scheduler.base_tick_hz == 1000.0
    text = dump_config(cfg)
    p = tmp_path / "c.toml"
    p.write_text(text)
    again = load_config(p)
    assert again == cfg
    assert dump_config(again) == text


@pytest.mark.parametrize("table, key, allowed", [
    ({"scheduler": {"base_tick_hz": 0}}, "scheduler.base_tick_hz", "from 10.0 to 10000.0"),
    ({"scheduler": {"base_tick_hz": "fast"}}, "scheduler.base_tick_hz", "a number"),
    ({"scheduler": {"overrun_policy": "explode"}}, "scheduler.overrun_policy", "one of 'count', 'warn', 'fault'"),
    ({"scheduler": {"spin_us": 1.5}}, "scheduler.spin_us", "an integer"),
    ({"scheduler": {"base_tick_hz": float("nan")}}, "scheduler.base_tick_hz", "finite"),
    ({"robot": {"profile": "shark"}}, "robot.profile", "'dolphin', 'mfc-fish'"),
    ({"supervisor": {"safe_stop_timeout_s": -1}}, "supervisor.safe_stop_timeout_s", "from 0.05"),
    ({"tasks": {"cpg": {"period_ms": 0}}}, "tasks.cpg.period_ms", "from 0.1"),
    ({"hal": {"can": {"motor": {"bitrate": 5}}}}, "hal.can.motor.bitrate", "from 10000"),
    ({"hal": {"serial": {"imu": {"baud": True}}}}, "hal.serial.imu.baud", "an integer"),
    ({"scheduler": []}, "scheduler", "a table"),
])
def test_invalid_values_name_the_key_the_value_and_what_is_allowed(table, key, allowed):
    with pytest.raises(ConfigError) as ei:
        parse_config(table)
    e = ei.value
    assert e.key == key
    assert allowed in e.allowed
    assert key in str(e) and repr(e.value) in str(e)


def test_unknown_keys_are_refused_with_a_suggestion():
    with pytest.raises(ConfigError, match="did you mean 'base_tick_hz'") as ei:
        parse_config({"scheduler": {"base_tick_hx": 500}})
    assert ei.value.key == "scheduler.base_tick_hx"
    with pytest.raises(ConfigError, match="keys of \\[top level\\]"):
        parse_config({"schedular": {}})


def test_file_errors_say_which_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scheduler]\nbase_tick_hz = 5\n")
    with pytest.raises(ConfigError) as ei:
        load_config(bad)
    assert str(bad) in str(ei.value)
    broken = tmp_path / "broken.toml"
    broken.write_text("[scheduler\n")
    with pytest.raises(ConfigError, match="valid TOML"):
        load_config(broken)
    with pytest.raises(ConfigError, match="an existing TOML file"):
        load_config(tmp_path / "missing.toml")


def test_profile_argument_overrides_the_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[robot]\nprofile = "dolphin"\n')
    assert load_config(p, profile="mfc-fish").robot.profile == "mfc-fish"


@dataclass(frozen=True, slots=True)
class Envelope:
    lo_v: float = field(default=-500.0, metadata={"min": -500.0, "max": 1500.0})
    hi_v: float = field(default=1500.0, metadata={"min": -500.0, "max": 1500.0})
    points: tuple[float, ...] = (1.0, 2.0)

    def __post_init__(self) -> None:
        if self.lo_v >= self.hi_v:
            raise ValueError(f"lo_v ({self.lo_v}) must be below hi_v ({self.hi_v})")


def test_cross_field_checks_and_arrays():
    with pytest.raises(ConfigError, match="must be below"):
        load_section(Envelope, {"lo_v": 100.0, "hi_v": 0.0}, "amp")
    assert load_section(Envelope, {"points": [1, 2.5]}, "amp").points == (1.0, 2.5)
    with pytest.raises(ConfigError) as ei:
        load_section(Envelope, {"points": [1, "x"]}, "amp")
    assert ei.value.key == "amp.points[1]"


def test_dump_is_valid_toml_with_every_section():
    t = tomllib.loads(dump_config(RobotConfig()))
    for section in ("robot", "scheduler", "supervisor", "hal"):
        assert section in t


def test_task_overrides_change_the_table_and_unknown_tasks_are_refused():
    from tools.runner import open_session

    cfg = parse_config({"tasks": {"supervisor": {"period_ms": 20, "priority": 3, "budget_us": 50}}})
    s = open_session(cfg, hal="sim")
    try:
        spec = next(t for t in s.firmware.scheduler.tasks if t.name == "supervisor")
        assert (spec.period_s, spec.priority, spec.budget_us) == (0.02, 3, 50)
    finally:
        s.close()
    with pytest.raises(ConfigError, match="a task of the dolphin profile") as ei:
        open_session(parse_config({"tasks": {"supervisr": {"period_ms": 20}}}), hal="sim")
    assert ei.value.value == "supervisr"
