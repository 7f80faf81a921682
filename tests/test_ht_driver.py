"""The HT-S-6025 driver against the emulated motor, back to back on a real python-can bus.

One test class (after python-can's back-to-back tests), run on the in-process
``virtual`` interface always and on SocketCAN ``vcan0`` whenever it exists.
Both ends step in lockstep on a virtual clock as the simulated world does; on
SocketCAN each step also waits a little real time so the kernel has passed
the frames on.
"""
from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace

import can
import pytest

from drivers.htmotor.config import MotorConfig
from drivers.htmotor.driver import HtMotor
from hal.clock import MonotonicClock
from drivers.htmotor.state import MotorBusError, MotorCommandError, MotorNotAnsweringError, MotorStateError
from sim_hal.clock import VirtualClock
from sim_hal.ht_motor_emulator import HtMotorEmulator
from sim_hal.ht_motor_plant import MotorPlantConfig
from conftest import vcan0_reason

_names = itertools.count(1)


def _vcan0_reason() -> str | None:
    return vcan0_reason(" (this kernel has no vcan, or it is not up): "
                        "sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0")


INTERFACES = [
    pytest.param("virtual", id="virtual"),
    pytest.param("socketcan", id="socketcan-vcan0",
                 marks=[pytest.mark.vcan, pytest.mark.skipif(_vcan0_reason() is not None, reason=str(_vcan0_reason()))]),
]


class Rig:
    """A driver and an emulated motor on two ends of one bus, stepped 1 ms at a time."""

    def __init__(self, interface: str, cfg: MotorConfig, plant: MotorPlantConfig) -> None:
        channel = "vcan0" if interface == "socketcan" else f"test-ht-driver-{next(_names)}"
        self.interface, self.channel = interface, channel
        self.settle_s = 0.0003 if interface == "socketcan" else 0.0
        self.clock = VirtualClock()
        self.motor_bus = can.Bus(interface=interface, channel=channel)
        self.ctrl_bus = can.Bus(interface=interface, channel=channel)
        self.emu = HtMotorEmulator(self.motor_bus, plant)
        self.drv = HtMotor(self.ctrl_bus, cfg, clock=self.clock)

    def tick(self, n: int = 1, each: Callable[[], object] | None = None) -> None:
        for _ in range(n):
            self.clock.advance_ns(1_000_000)
            if self.settle_s:
                time.sleep(self.settle_s)
            self.emu.step(self.clock.now_ns())
            if self.settle_s:
                time.sleep(self.settle_s)
            self.drv.poll()
            if each is not None:
                each()

    def close(self) -> None:
        for b in (self.ctrl_bus, self.motor_bus):
            b.shutdown()


@pytest.fixture(params=INTERFACES)
def rig_factory(request: pytest.FixtureRequest) -> Iterator[Callable[..., Rig]]:
    made: list[Rig] = []

    def make(cfg: MotorConfig | None = None, plant: MotorPlantConfig | None = None) -> Rig:
        r = Rig(request.param, cfg or MotorConfig(), plant or MotorPlantConfig())
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


@pytest.fixture
def rig(rig_factory: Callable[..., Rig]) -> Rig:
    return rig_factory()


class TestBackToBack:
    def test_a_motor_off_from_another_node_is_told_from_our_own_even_answered_late(self, rig: Rig) -> None:
        r = rig
        r.tick(5, each=lambda: r.drv.set_position(angle_deg=10.0))
        for _ in range(3):  # our own motor offs; the driver does not read the replies for 2 s
            r.drv.motor_off()
        for _ in range(2000):
            r.clock.advance_ns(1_000_000)
            if r.settle_s:
                time.sleep(r.settle_s)
            r.emu.step(r.clock.now_ns())
        if r.settle_s:
            time.sleep(r.settle_s)
        r.tick(5)  # the late replies: ours, every one
        assert "stopped-by-other" not in r.drv.faults and r.drv.off_confirmed
        r.tick(20, each=lambda: r.drv.set_position(angle_deg=10.0))
        other = HtMotor(can.Bus(interface=r.interface, channel=r.channel), MotorConfig(), clock=r.clock)
        other.motor_off()  # another controller on the bus
        r.tick(5, each=lambda: r.drv.read_position())
        assert "stopped-by-other" in r.drv.faults and r.drv.mode == "off" and r.emu.plant.mode == "off"
        r.drv.set_position(angle_deg=0.0)  # the next motion command clears it
        assert "stopped-by-other" not in r.drv.faults
        other.bus.shutdown()

    def test_power_up_state_is_off_and_status_reads(self, rig: Rig) -> None:
        rig.drv.read_status()
        rig.tick(2)
        st = rig.drv.state
        assert (st.run_state, st.fault_code, st.voltage_v) == (0, 0, pytest.approx(24.0))
        assert rig.drv.mode == "off" and rig.emu.plant.mode == "off"
        assert rig.drv.replies.replies == 1 and rig.drv.replies.lost == 0

    def test_absolute_position_reaches_target_within_speed_limit(self, rig_factory: Callable[..., Rig]) -> None:
        r = rig_factory(MotorConfig(max_angle_deg=360.0))
        speeds: list[float] = []
        r.tick(400, each=lambda: (r.drv.set_position(angle_deg=300.0), speeds.append(abs(r.drv.state.speed_rpm or 0))))
        assert r.drv.state.angle_deg == pytest.approx(300.0, abs=0.05)
        assert r.drv.state.loop_speed_rpm == pytest.approx(300.0)
        assert 299.0 <= max(speeds) <= 300.1  # the loop speed (max_speed_rpm), not the plant's 400 rpm
        assert r.drv.replies.lost == 0 and r.drv.replies.late == 0

    def test_per_command_max_speed(self, rig: Rig) -> None:
        rig.tick(100, each=lambda: rig.drv.set_position(angle_deg=60.0, max_speed_rpm=20.0))
        # 20 rpm is 120 deg/s: after 0.1 s the motor has covered at most 12 deg
        assert 5.0 < rig.drv.state.angle_deg <= 12.0
        assert rig.drv.state.loop_speed_rpm == pytest.approx(20.0)

    def test_targets_outside_the_bounds_are_clamped_and_counted(self, rig_factory: Callable[..., Rig]) -> None:
        r = rig_factory(MotorConfig(min_angle_deg=-20.0, max_angle_deg=20.0))
        sent: list[float] = []
        r.tick(200, each=lambda: sent.append(r.drv.set_position(angle_deg=75.0)))
        assert set(sent) == {20.0} and r.drv.counts["clamped"] == 200
        assert r.drv.state.angle_deg == pytest.approx(20.0, abs=0.05)
        assert r.emu.plant.output_deg <= 20.05

    def test_relative_position(self, rig: Rig) -> None:
        with pytest.raises(MotorStateError, match="read_position"):
            rig.drv.move_relative(delta_deg=10.0)
        rig.drv.read_position()
        rig.tick(2)
        rig.drv.move_relative(delta_deg=10.0)
        rig.tick(100, each=rig.drv.read_position)
        assert rig.drv.state.angle_deg == pytest.approx(10.0, abs=0.05)

    def test_speed_mode_stops_at_a_bound(self, rig_factory: Callable[..., Rig]) -> None:
        r = rig_factory(MotorConfig(max_angle_deg=30.0, max_speed_rpm=100.0))
        r.tick(400, each=lambda: r.drv.set_speed(speed_rpm=500.0))
        assert r.drv.counts["clamped"] >= 1 and r.drv.counts["bound_stops"] >= 1
        assert 29.0 < r.emu.plant.output_deg < 36.0  # stopped at the bound, less the braking distance
        assert abs(r.emu.plant.vel_dps) < 1.0

    def test_open_loop_power(self, rig: Rig) -> None:
        rig.tick(80, each=lambda: rig.drv.set_power(power=500))
        # half of the plant's full-scale power: half of its 400 rpm, reached at 30,000 deg/s^2 in 40 ms
        assert rig.drv.state.speed_rpm == pytest.approx(200.0, abs=0.2)
        assert rig.emu.plant.mode == "power" and rig.drv.counts["clamped"] == 0
        assert rig.drv.set_power(power=-5000) == -1000 and rig.drv.counts["clamped"] == 1

    def test_position_loop_speed_read_back(self, rig: Rig) -> None:
        rig.drv.set_position_loop_speed(speed_rpm=123.4)
        rig.tick(2)
        rig.drv.read_position_loop_speed()
        rig.tick(2)
        assert rig.drv.state.loop_speed_rpm == pytest.approx(123.4)
        assert rig.emu.plant.loop_speed_dps == pytest.approx(123.4 * 6)

    def test_watchdog_turns_the_motor_off(self, rig: Rig) -> None:
        rig.drv.set_position(angle_deg=30.0)
        rig.tick(45, each=rig.drv.read_position)  # reads do not feed the watchdog
        assert rig.drv.mode == "position" and rig.drv.counts["watchdog_trips"] == 0
        rig.tick(10, each=rig.drv.read_position)
        assert rig.drv.counts["watchdog_trips"] == 1 and "watchdog" in rig.drv.faults
        assert rig.drv.mode == "off" and rig.emu.plant.mode == "off" and rig.drv.off_confirmed
        rig.drv.set_position(angle_deg=0.0)  # a fresh command re-arms it
        assert "watchdog" not in rig.drv.faults

    def test_motor_off_is_confirmed_by_its_reply(self, rig: Rig) -> None:
        rig.tick(20, each=lambda: rig.drv.set_position(angle_deg=10.0))
        rig.drv.motor_off()
        assert not rig.drv.off_confirmed
        rig.tick(1)
        assert rig.drv.off_confirmed and rig.emu.plant.mode == "off"

    def test_set_origin(self, rig: Rig) -> None:
        rig.tick(150, each=lambda: rig.drv.set_position(angle_deg=40.0))
        with pytest.raises(MotorStateError, match="motor off"):
            rig.drv.set_origin()
        rig.drv.motor_off()
        rig.tick(200)
        rig.drv.set_origin()
        rig.tick(2)
        assert rig.drv.state.origin_ok is True
        rig.drv.read_position()
        rig.tick(2)
        assert rig.drv.state.angle_deg == pytest.approx(0.0, abs=0.03)

    def test_return_to_origin_multi_turn(self, rig: Rig) -> None:
        rig.tick(150, each=lambda: rig.drv.set_position(angle_deg=45.0))
        rig.tick(150, each=lambda: rig.drv.return_to_origin(shortest=False))
        assert rig.drv.state.angle_deg == pytest.approx(0.0, abs=0.03)

    def test_return_to_origin_shortest_goes_to_the_nearest_motor_turn(self, rig_factory: Callable[..., Rig]) -> None:
        r = rig_factory(MotorConfig(gear_ratio=10.0, max_speed_rpm=300.0), MotorPlantConfig(gear_ratio=10.0, max_speed_rpm=3000.0))
        r.tick(600, each=lambda: r.drv.set_position(angle_deg=50.0))  # 500 deg at the motor
        assert r.drv.state.angle_deg == pytest.approx(50.0, abs=0.01)
        r.tick(400, each=lambda: r.drv.return_to_origin(shortest=True))
        assert r.drv.state.angle_deg == pytest.approx(36.0, abs=0.01)  # 360 deg at the motor

    def test_fault_code_reported_motion_refused_and_cleared(self, rig: Rig) -> None:
        rig.emu.inject_fault(4)
        rig.drv.read_status()
        rig.tick(2)
        f = rig.drv.faults["motor-fault"]
        assert "over-current" in f.detail and "clear_faults" in f.fix
        rig.tick(50, each=lambda: rig.drv.set_position(angle_deg=30.0))
        assert rig.emu.plant.mode == "off" and abs(rig.emu.plant.output_deg) < 1e-9
        rig.drv.clear_faults()
        rig.tick(2)
        assert rig.drv.state.fault_code == 0 and "motor-fault" not in rig.drv.faults

    def test_silent_motor_becomes_a_fault_within_the_time(self, rig: Rig) -> None:
        rig.tick(10, each=lambda: rig.drv.set_position(angle_deg=5.0))
        rig.emu.stop_answering()
        rig.tick(45, each=lambda: rig.drv.set_position(angle_deg=5.0))
        assert "silent" not in rig.drv.faults
        rig.tick(10, each=lambda: rig.drv.set_position(angle_deg=5.0))
        f = rig.drv.faults["silent"]
        assert "check the motor id (1), the bitrate (1000 kbit/s)" in f.fix
        assert rig.drv.replies.lost > 30
        rig.emu.resume_answering()
        rig.tick(3, each=lambda: rig.drv.set_position(angle_deg=5.0))
        assert "silent" not in rig.drv.faults

    def test_delayed_replies_are_measured(self, rig: Rig) -> None:
        rig.emu.set_reply_delay_ms(5.0)
        rig.tick(50, each=rig.drv.read_position)
        assert rig.drv.replies.lost == 0
        assert rig.drv.latency.quantile_us(0.5) == pytest.approx(6000, abs=1000)

    def test_replies_later_than_the_timeout_are_lost_then_late(self, rig: Rig) -> None:
        rig.emu.set_reply_delay_ms(15.0)  # beyond reply_timeout_ms (10)
        rig.tick(5, each=rig.drv.read_position)
        rig.tick(30)
        assert rig.drv.replies.lost == 5 and rig.drv.replies.late == 5

    def test_latency_is_one_tick_in_lockstep(self, rig: Rig) -> None:
        rig.tick(100, each=rig.drv.read_position)
        assert rig.drv.latency.count == 99
        assert rig.drv.latency.quantile_us(0.5) == pytest.approx(1000.0, abs=1000.0 if rig.settle_s else 0.0)

    def test_other_ids_and_bad_frames_are_counted_not_used(self, rig: Rig) -> None:
        rig.motor_bus.send(can.Message(arbitration_id=0x2F2, data=bytes(8), is_extended_id=False))  # motor 2
        rig.motor_bus.send(can.Message(arbitration_id=0x2F1, data=bytes(3), is_extended_id=False))  # too short
        rig.tick(1)
        assert rig.drv.counts["foreign_frames"] == 1 and rig.drv.counts["bad_frames"] == 1
        assert rig.drv.state.angle_deg is None

    def test_invert_and_gear_ratio(self, rig_factory: Callable[..., Rig]) -> None:
        r = rig_factory(MotorConfig(gear_ratio=2.0, invert=True), MotorPlantConfig(gear_ratio=2.0))
        r.tick(300, each=lambda: r.drv.set_position(angle_deg=30.0))
        assert r.emu.plant.output_deg == pytest.approx(-30.0, abs=0.05)  # the motor turns the other way
        assert r.drv.state.angle_deg == pytest.approx(30.0, abs=0.02)

    def test_bus_error_says_what_to_do(self, rig: Rig) -> None:
        rig.ctrl_bus.shutdown()
        with pytest.raises(MotorBusError, match="check that the CAN interface is up"):
            rig.drv.set_position(angle_deg=1.0)
        assert rig.drv.counts["bus_errors"] == 1 and "bus-error" in rig.drv.faults

    def test_wait_reply_names_what_to_check(self, rig: Rig) -> None:
        rig.drv.read_status()  # nobody steps the emulator
        with pytest.raises(MotorNotAnsweringError, match=r"check the motor id \(1\).*bitrate.*wiring"):
            rig.drv.wait_reply("read_status", timeout_s=0.05)

    @pytest.mark.live
    def test_wait_reply_against_a_real_time_emulator(self, rig: Rig) -> None:
        stop = threading.Event()
        t = threading.Thread(target=rig.emu.serve, args=(stop.is_set,), daemon=True)
        t.start()
        try:
            rig.drv.clock = MonotonicClock(spin_ns=0)  # time moves on its own here
            rig.drv.read_status()
            r = rig.drv.wait_reply("read_status", timeout_s=60.0)  # returns when the reply comes
            assert r.values["voltage_v"] == pytest.approx(24.0)
        finally:
            stop.set()
            t.join(2.0)

    def test_context_manager_leaves_the_motor_off(self, rig: Rig) -> None:
        with rig.drv as m:
            rig.tick(20, each=lambda: m.set_position(angle_deg=20.0))
        rig.tick(1)
        assert rig.emu.plant.mode == "off" and rig.drv.off_confirmed


def test_commands_refuse_non_finite_values() -> None:
    bus = can.Bus(interface="virtual", channel=f"test-ht-driver-{next(_names)}")
    try:
        m = HtMotor(bus, MotorConfig(), clock=VirtualClock())
        for bad in (float("nan"), float("inf")):
            with pytest.raises(MotorCommandError, match="finite"):
                m.set_position(angle_deg=bad)
        with pytest.raises(MotorCommandError, match="integer"):
            m.set_power(power=1.5)  # type: ignore[arg-type]  # a wrong type on purpose
        with pytest.raises(TypeError):
            m.set_position(10.0)  # type: ignore[misc]  # keyword-only
        assert m.counts["sent"] == 0
    finally:
        bus.shutdown()


def test_lockstep_is_repeatable() -> None:
    def run() -> list[tuple[float | None, float | None]]:
        r = Rig("virtual", MotorConfig(), MotorPlantConfig())
        out = []
        for k in range(300):
            r.tick(1)
            r.drv.set_position(angle_deg=40.0 * (1 if (k // 100) % 2 == 0 else -1))
            out.append((r.drv.state.angle_deg, r.drv.state.speed_rpm))
        r.close()
        return out

    assert run() == run()


def test_config_refuses_inconsistent_limits() -> None:
    with pytest.raises(ValueError, match="min_angle_deg"):
        MotorConfig(min_angle_deg=10.0, max_angle_deg=0.0)
    with pytest.raises(ValueError, match="exceeds what the protocol carries"):
        MotorConfig(gear_ratio=20.0, max_speed_rpm=300.0)
    with pytest.raises(ValueError, match="silent_after_ms"):
        replace(MotorConfig(), reply_timeout_ms=100.0)


@pytest.mark.parametrize("mode,value", [("position", 40.0), ("position", -0.01), ("speed", 900.0), ("power", -300), ("off", 0)])
def test_plant_substep_loop_matches_one_substep_at_a_time_bit_for_bit(mode: str, value: float) -> None:
    from sim_hal.ht_motor_plant import MotorPlant

    fast, slow = MotorPlant(MotorPlantConfig()), MotorPlant(MotorPlantConfig())
    for pl in (fast, slow):
        pl.vel_dps = 500.0
        pl.command(mode, value)
    dt = fast.substep_s
    for n in (1, 3, 10, 7, 1, 25):
        fast.advance(n * dt)  # n substeps in advance's loop
        for _ in range(n):
            slow.substep(dt)
        assert (fast.pos_deg, fast.vel_dps, fast.accel_dps2) == (slow.pos_deg, slow.vel_dps, slow.accel_dps2)


@pytest.mark.parametrize("mode,value,vel", [("off", 0, 500.0), ("off", 0, -0.0), ("position", 12.0, 0.0), ("position", 0.0, 0.0),
                                            ("position", -3.0, 200.0), ("speed", 0.0, 80.0)])
def test_a_motor_coming_to_rest_moves_as_one_substep_at_a_time_bit_for_bit(mode: str, value: float, vel: float) -> None:
    """Long enough to come to rest (and stay there: a plant at rest skips the substeps that would move nothing),
    with and without the friction's deceleration; the sign of a zero included."""
    import math

    from sim_hal.ht_motor_plant import MotorPlant

    for cfg in (MotorPlantConfig(), MotorPlantConfig(freewheel_decel_dps2=0.0)):
        fast, slow = MotorPlant(cfg), MotorPlant(cfg)
        for pl in (fast, slow):
            pl.vel_dps = vel
            pl.command(mode, value)
        dt = fast.substep_s
        for _ in range(400):
            fast.advance(10 * dt)
            for _ in range(10):
                slow.substep(dt)
            got, want = (fast.pos_deg, fast.vel_dps, fast.accel_dps2), (slow.pos_deg, slow.vel_dps, slow.accel_dps2)
            assert got == want and [math.copysign(1.0, x) for x in got] == [math.copysign(1.0, x) for x in want]
        if mode != "speed" and cfg.freewheel_decel_dps2 > 0:
            assert fast.vel_dps == 0.0  # it did come to rest
