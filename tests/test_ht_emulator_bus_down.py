"""The emulated HT-S-6025 when its CAN interface goes down: it says so once, keeps serving, and answers again."""
from __future__ import annotations

import logging
from typing import Any

import can
import pytest
from can.interfaces.virtual import VirtualBus

from drivers.htmotor.codec import HT_CODEC
from sim_hal.ht_motor_emulator import HtMotorEmulator


class DownableBus(VirtualBus):
    """A python-can virtual bus whose interface can be taken down: recv and send then fail as
    socketcan's do on a downed interface (CanOperationError, ENETDOWN)."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.down = False

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.down:
            while not self.queue.empty():  # what arrives at a downed interface is lost
                self.queue.get_nowait()
            raise can.CanOperationError("Failed to receive: Network is down", 100)
        return super()._recv_internal(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.down:
            raise can.CanOperationError("Failed to transmit: Network is down", 100)
        super().send(msg, timeout)


def _status_request() -> can.Message:
    f = HT_CODEC.encode_request("read_status", 1)
    return can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)


def test_serve_survives_the_interface_going_down_and_answers_when_it_is_back(caplog: pytest.LogCaptureFixture) -> None:
    channel = "emu-bus-down"
    emu_bus = DownableBus(channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    emu = HtMotorEmulator(emu_bus)
    replies: list[int] = []
    script = {2: lambda: host.send(_status_request()),
              40: lambda: setattr(emu_bus, "down", True),
              41: lambda: host.send(_status_request()),  # lost: the motor's interface is down
              45: lambda: setattr(emu_bus, "down", False),
              46: lambda: host.send(_status_request())}
    calls = [0]

    def should_stop() -> bool:
        i = calls[0]
        calls[0] += 1
        if i in script:
            script[i]()
        while host.recv(timeout=0) is not None:
            replies.append(i)
        return i >= 200 or (i > 46 and len(replies) >= 2)

    caplog.set_level(logging.INFO, logger="sim_hal.ht_motor_emulator")
    try:
        emu.serve(should_stop, poll_s=0.001, retry_s=0.001)
    finally:
        host.shutdown()
        emu.close()
    assert len(replies) == 2 and replies[0] < 40 and replies[1] > 46  # before and after, none while down
    assert emu.counts["bus_errors"] >= 1 and emu.bus_down_since_ns is None
    errors = [r.getMessage() for r in caplog.records if r.levelno == logging.ERROR]
    assert len(errors) == 1 and "ip link set emu-bus-down up" in errors[0] and "Still serving" in errors[0]
    assert any("works again" in r.getMessage() for r in caplog.records)


def test_a_reply_due_while_the_interface_is_down_is_lost_without_a_crash() -> None:
    channel = "emu-bus-down-2"
    emu_bus = DownableBus(channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    emu = HtMotorEmulator(emu_bus)
    try:
        emu.set_reply_delay_ms(5.0)
        emu.step(0)
        host.send(_status_request())
        emu.step(1_000_000)  # request taken at 0; its reply is due at 5.3 ms
        assert emu.counts["requests"] == 1
        emu_bus.down = True
        emu.step(2_000_000)  # reading fails
        emu.step(6_000_000)  # the reply cannot go out: lost
        assert emu.counts["replies"] == 0 and emu.counts["bus_errors"] == 3  # two reads, one send
        assert emu.bus_down_since_ns == 1_000_000
        emu_bus.down = False
        emu.set_reply_delay_ms(0.0)
        host.send(_status_request())
        emu.step(7_000_000)
        emu.step(8_000_000)
        assert emu.counts["replies"] == 1 and emu.bus_down_since_ns is None
        assert host.recv(timeout=0) is not None
    finally:
        host.shutdown()
        emu.close()
