"""The HT-S-6025 reply decoder and the driver's receive path under random frames (hypothesis):
the codec either decodes or raises its own CodecError; the driver never raises, every frame it
reads is counted exactly once (a reply, a bad frame, a foreign frame or an error frame), and
its state stays well formed -- after the storm it still drives the real emulator."""
from __future__ import annotations

import itertools
import math

import can
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.htmotor.codec import HT_CODEC, CodecError
from drivers.htmotor.config import MotorConfig
from drivers.htmotor.driver import HtMotor
from sim_hal.clock import VirtualClock
from sim_hal.ht_motor_emulator import HtMotorEmulator

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.function_scoped_fixture])
_chan = itertools.count()
REPLY_CODES = [c.code for c in HT_CODEC.protocol.commands]

ids = st.one_of(st.integers(0, 0x7FF),  # anything on the bus
                st.builds(lambda c, m: (c << 4) | m, st.sampled_from(REPLY_CODES), st.integers(0, 15)))
frames = st.builds(
    lambda arb, data, kind: can.Message(
        arbitration_id=arb if kind != "extended" else arb | 0x1000_0000, data=data,
        is_extended_id=kind == "extended", is_error_frame=kind == "error", is_remote_frame=kind == "remote",
        dlc=len(data)),
    ids, st.binary(max_size=8), st.sampled_from(["data"] * 6 + ["extended", "error", "remote"]))


@FUZZ
@given(ids, st.binary(max_size=8))
def test_the_reply_decoder_decodes_or_raises_its_own_error(arb, data):
    try:
        d = HT_CODEC.decode_reply(arb, data)
    except CodecError as exc:
        assert str(exc)
        return
    assert d.motor_id == arb & 0xF
    assert all(isinstance(v, (int, float)) and math.isfinite(v) for v in d.values.values())


def _finite_or_none(state) -> bool:
    for name in state.__slots__:
        v = getattr(state, name)
        if v is not None and isinstance(v, float) and not math.isfinite(v):
            return False
    return True


@FUZZ
@given(st.lists(frames, max_size=60))
def test_random_frames_never_raise_and_are_each_counted_once(msgs):
    ch = f"fuzz-can-{next(_chan)}"
    clock = VirtualClock()
    bus = can.Bus(interface="virtual", channel=ch)
    src = can.Bus(interface="virtual", channel=ch)
    try:
        drv = HtMotor(bus, MotorConfig(), clock=clock)
        before = drv.counters()
        for m in msgs:
            src.send(m)
        clock.advance_ns(1_000_000)
        drv.poll()
        after = drv.counters()
        counted = sum(after[k] - before[k] for k in ("replies", "bad_frames", "foreign_frames", "error_frames"))
        assert counted == len(msgs)
        assert _finite_or_none(drv.state)
        assert drv.mode == "off"  # frames from the bus never command the motor
    finally:
        bus.shutdown()
        src.shutdown()


@settings(max_examples=30, deadline=None)
@given(st.lists(frames, min_size=1, max_size=100))
def test_after_a_storm_of_random_frames_the_driver_still_drives_the_motor(msgs):
    ch = f"fuzz-can-{next(_chan)}"
    clock = VirtualClock()
    bus = can.Bus(interface="virtual", channel=ch)
    src = can.Bus(interface="virtual", channel=ch)
    emu = None
    try:
        drv = HtMotor(bus, MotorConfig(), clock=clock)
        for m in msgs:
            src.send(m)
        drv.poll()
        emu = HtMotorEmulator(can.Bus(interface="virtual", channel=ch))  # joins after: the storm was the driver's
        for k in range(1, 400):  # 0.4 s at 1 ms: go to 30 deg
            clock.sleep_until_ns(k * 1_000_000)
            emu.step(clock.now_ns())
            drv.poll()
            drv.set_position(angle_deg=30.0)
        assert drv.state.angle_deg is not None and abs(drv.state.angle_deg - 30.0) < 0.1
    finally:
        if emu is not None:
            emu.close()
        bus.shutdown()
        src.shutdown()
