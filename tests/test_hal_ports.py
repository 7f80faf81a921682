"""The HAL ports: the registry, Linux sysfs PWM / IIO ADC on a fake tree, open errors."""
from __future__ import annotations

import pytest

from hal.config import AdcPortConfig, CanPortConfig, HalConfig, PwmPortConfig, SerialPortConfig
from hal.errors import PortConfigError, PortUnavailableError
from hal.linux import open_linux_ports
from hal.linux.can_bus import open_can
from hal.linux.iio_adc import IioAdc
from hal.linux.serial_port import open_serial
from hal.linux.sysfs_pwm import SysfsPwm
from sim_hal.adc import SimAdc
from sim_hal.clock import VirtualClock
from sim_hal.pwm import PwmEdge, RecordingPwm
from sim_hal.serial_pipe import PtyPair, memory_pair


def fake_pwm_tree(root, chip=0, channel=0, exported=True):
    d = root / f"pwmchip{chip}"
    d.mkdir(parents=True)
    (d / "export").write_text("")
    if exported:
        ch = d / f"pwm{channel}"
        ch.mkdir()
        for attr in ("period", "duty_cycle", "enable"):
            (ch / attr).write_text("0")
    return d


def test_sysfs_pwm_writes_period_duty_and_enable(tmp_path):
    fake_pwm_tree(tmp_path)
    pwm = SysfsPwm("servo", PwmPortConfig(chip=0, channel=0, sysfs_root=str(tmp_path)))
    pwm.set_period_ns(20_000_000)
    pwm.write_pulse_ns(1_500_000)
    pwm.enable(True)
    ch = tmp_path / "pwmchip0" / "pwm0"
    assert (ch / "period").read_text() == "20000000"
    assert (ch / "duty_cycle").read_text() == "1500000"
    assert (ch / "enable").read_text() == "1"
    with pytest.raises(ValueError, match="outside"):
        pwm.write_pulse_ns(30_000_000)
    assert (ch / "duty_cycle").read_text() == "1500000"  # nothing written


def test_sysfs_pwm_missing_chip_says_what_to_do(tmp_path):
    with pytest.raises(PortUnavailableError, match="dtoverlay"):
        SysfsPwm("servo", PwmPortConfig(chip=3, sysfs_root=str(tmp_path)))


def test_iio_adc_scales_raw_counts(tmp_path):
    dev = tmp_path / "iio:device0"
    dev.mkdir()
    (dev / "in_voltage1_raw").write_text("2048\n")
    (dev / "in_voltage_scale").write_text("0.805664062\n")
    adc = IioAdc("strain1", AdcPortConfig(device=0, channel=1, sysfs_root=str(tmp_path)))
    assert adc.read_volts() == pytest.approx(2048 * 0.805664062 / 1000)
    with pytest.raises(PortUnavailableError, match="in_voltage7_raw"):
        IioAdc("strain2", AdcPortConfig(device=0, channel=7, sysfs_root=str(tmp_path)))


def test_serial_open_errors_say_what_to_do(tmp_path):
    with pytest.raises(PortUnavailableError, match="plug the device in"):
        open_serial("imu_peduncle", SerialPortConfig(port=str(tmp_path / "ttyUSB9")))


@pytest.mark.live
def test_serial_opens_a_real_pty():
    from procs import wait_until

    pty = PtyPair()
    try:
        s = open_serial("imu", SerialPortConfig(port=pty.slave_path, baud=115200))
        pty.write(b"\x55\x51")
        wait_until(lambda: s.in_waiting >= 2, "two bytes through the pty")  # the kernel moves them in its own time
        assert s.read(2) == b"\x55\x51"
        s.close()
    finally:
        pty.close()


def test_can_open_errors_say_how_to_bring_the_link_up():
    with pytest.raises(PortUnavailableError, match=r"ip link add dev vcan7 type vcan|ip link"):
        open_can("motor", CanPortConfig(interface="socketcan", channel="vcan7"))


def test_linux_ports_registry_opens_lazily_and_names_missing_ports(tmp_path):
    fake_pwm_tree(tmp_path)
    cfg = HalConfig(can={"motor": CanPortConfig(interface="virtual", channel="t-linux-ports")},
                    pwm={"servo": PwmPortConfig(sysfs_root=str(tmp_path))})
    ports = open_linux_ports(cfg, VirtualClock())
    assert ports.opened() == []
    bus = ports.can("motor")
    assert ports.can("motor") is bus
    ports.pwm("servo")
    with pytest.raises(PortConfigError, match=r"\[hal.serial.imu_fluke\]"):
        ports.serial("imu_fluke")
    ports.close()
    assert ports.opened() == []


def test_memory_serial_pair_is_a_null_modem_cable():
    dev, host = memory_pair("imu")
    dev.write(b"abc")
    dev.write(b"def")
    assert host.in_waiting == 6
    assert host.read(4) == b"abcd"
    assert host.read(10) == b"ef"
    assert host.read(1) == b""
    host.write(b"\xff\xaa")
    assert dev.read(2) == b"\xff\xaa"
    host.unplugged = True
    import serial
    with pytest.raises(serial.SerialException, match="disconnected"):
        host.read(1)
    assert dev.write(b"lost") == 4 and dev.bytes_dropped == 4


def test_recording_pwm_keeps_the_last_changes_oldest_first():
    clock = VirtualClock()
    pwm = RecordingPwm("amp1", clock, period_ns=5_000_000, history=3)
    pwm.enable(True)
    for k in range(1, 6):
        clock.advance_ns(10)
        pwm.write_pulse_ns(1_000_000 + k)
        pwm.write_pulse_ns(1_000_000 + k)  # the same pulse again: not a change
    assert pwm.writes == 10 and pwm.changes == 6 and len(pwm.trace) == 3
    assert list(pwm.trace) == [PwmEdge(30, 1_000_003, 5_000_000, True), PwmEdge(40, 1_000_004, 5_000_000, True),
                               PwmEdge(50, 1_000_005, 5_000_000, True)]
    assert pwm.trace[0] == pwm.trace[-3] and pwm.trace[-1].pulse_ns == 1_000_005
    with pytest.raises(IndexError):
        pwm.trace[3]
    pwm.enable(False)
    assert pwm.trace[-1] == PwmEdge(50, 1_000_005, 5_000_000, False) and len(pwm.trace) == 3
    pwm.trace.clear()
    assert list(pwm.trace) == [] and len(pwm.trace) == 0
    clock.advance_ns(5)
    pwm.set_period_ns(4_000_000)
    assert list(pwm.trace) == [PwmEdge(55, 1_000_005, 4_000_000, False)]
    quiet = RecordingPwm("amp2", clock, history=0)  # keeps nothing, counts everything
    quiet.write_pulse_ns(1000)
    assert quiet.changes == 1 and list(quiet.trace) == []


def test_recording_pwm_and_sim_adc():
    clock = VirtualClock()
    pwm = RecordingPwm("amp1", clock, period_ns=5_000_000)
    pwm.enable(True)
    clock.advance_ns(1000)
    pwm.write_pulse_ns(1_250_000)
    assert pwm.trace[-1].t_ns == 1000 and pwm.trace[-1].pulse_ns == 1_250_000
    with pytest.raises(ValueError):
        pwm.write_pulse_ns(6_000_000)
    adc = SimAdc("strain1", vref=3.3, bits=12)
    adc.set_volts(5.0)
    assert adc.read_volts() == pytest.approx(3.3)
    adc.set_volts(1.65)
    assert abs(adc.read_volts() - 1.65) <= adc.lsb / 2 + 1e-12
