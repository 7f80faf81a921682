"""Where a recorder gets the traffic of the firmware's ports, without touching them.

- CAN: a second end on the firmware's bus, like ``candump``: every frame on the
  wire, both directions. On the simulator's own wire (:class:`WireTap`, an end of
  the world's :class:`~sim_hal.can_bus.CanWire`) each frame is kept as it is sent,
  with its direction: the simulated devices send only while the world steps their
  devices (``SimWorld.stepping``), the firmware only while its tasks run or between
  ticks (a safe stop). Nothing is polled: the recorder takes the list once a tick.
  :class:`CanSniffer` is a python-can bus end: on SocketCAN python-can marks the
  frames other sockets of this host sent (``MSG_DONTROUTE``) as ``is_rx = False``
  (the firmware's); on python-can's ``virtual`` bus (a channel named for sharing)
  every frame arrives ``is_rx = True``, so the direction comes from *when* it is
  drained: the recorder drains such a sniffer (``phased``) before the devices step,
  after they stepped and after the tasks, and passes the phase in.
- Serial: :class:`CableTap` sits in the simulator's in-memory cable
  (:class:`sim_hal.serial_pipe.MemorySerial` pair) like a Y-cable: it records
  what each end delivers to the other, at the moment it is delivered.
- PWM outputs and simulated ADC inputs are read through their port interface.

Real serial ports and ADCs cannot be tapped from outside the firmware; the
manifest says which ports were recorded and how.
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, Protocol

import can

from hal.pwm import PwmOutput
from sim_hal.can_bus import CanWire, LockstepCanBus
from sim_hal.serial_pipe import MemorySerial

log = logging.getLogger(__name__)

Seen = tuple[can.Message, bool]  # a frame and its direction from the firmware's side (True: the firmware received it)


class CanSource(Protocol):
    port: str
    how: str
    #: whether the direction comes from when the source is drained (then it is drained before the devices
    #: step, after they stepped and after the tasks); otherwise it is drained once, after the tasks
    phased: bool

    def drain(self, phase: str) -> list[Seen]:
        """Frames seen since the last drain, oldest first, each with its direction."""
        ...

    def close(self) -> None: ...


class WireTap(LockstepCanBus):
    """An end on the simulator's CAN wire that keeps every frame as it is sent, with its direction."""

    phased = False

    def __init__(self, port: str, wire: CanWire, stepping: Callable[[], bool], how: str) -> None:
        super().__init__(wire)
        self.port = port
        self.how = how
        self._stepping = stepping
        self._seen: list[Seen] = []

    def deliver(self, frame: can.Message) -> None:
        # the wire hands every end the one frame object: it is kept as it is (nothing changes a sent frame)
        self._seen.append((frame, self._stepping()))

    def drain(self, phase: str) -> list[Seen]:
        out = self._seen
        if not out:
            return []
        self._seen = []
        return out

    def close(self) -> None:
        self.shutdown()


class CanSniffer:
    """A listening python-can end on a bus; ``direction`` is 'phase' (python-can's virtual) or 'flags' (SocketCAN)."""

    def __init__(self, port: str, bus: can.BusABC, direction: str, how: str) -> None:
        self.port = port
        self.bus = bus
        self.direction = direction
        self.phased = direction == "phase"
        self.how = how

    def drain(self, phase: str) -> list[Seen]:
        out = []
        rx = phase == "pre"
        while True:
            msg = self.bus.recv(timeout=0)
            if msg is None:
                return out
            out.append((msg, rx if self.phased else msg.is_rx))

    def close(self) -> None:
        self.bus.shutdown()


class CableTap:
    """A Y-cable in an in-memory serial line: ``take_rx()`` is what the host end got, ``take_tx()`` what the device
    end got, each kept as it is delivered (the ends' ``monitor``): nothing stands between the ends."""

    how = "tap in the simulated cable"

    def __init__(self, port: str, host: MemorySerial) -> None:
        device = host.peer
        if not isinstance(device, MemorySerial):
            raise TypeError(f"serial port {port!r} has no simulated device at its other end")
        if host.monitor is not None or device.monitor is not None:
            raise ValueError(f"serial port {port!r} is tapped already")
        self.port = port
        self.host = host
        self.device = device
        self.rx_pending = bytearray()  # what the host end got since the last take_rx
        self.tx_pending = bytearray()
        host.monitor = self.rx_pending
        device.monitor = self.tx_pending

    def take_rx(self) -> bytes:
        out = bytes(self.rx_pending)
        self.rx_pending.clear()
        return out

    def take_tx(self) -> bytes:
        out = bytes(self.tx_pending)
        self.tx_pending.clear()
        return out

    def close(self) -> None:
        """Take the tap out; the cable works as before."""
        self.host.monitor = None
        self.device.monitor = None


def serial_tap(port: str, obj: Any) -> CableTap | None:
    if isinstance(obj, MemorySerial) and isinstance(obj.peer, MemorySerial):
        return CableTap(port, obj)
    return None


def pwm_state(p: PwmOutput) -> list[int | bool]:
    return [int(p.pulse_ns), int(p.period_ns), bool(p.enabled)]


def copy_message(msg: can.Message, is_rx: bool, timestamp: float, channel: str) -> can.Message:
    """The recorder's own copy of a frame (the bus hands one object to every receiver, the firmware's too),
    stamped and named for the log. Positional, in Message's parameter order (timestamp, arbitration_id,
    is_extended_id, is_remote_frame, is_error_frame, channel, dlc, data, is_fd, is_rx, bitrate_switch,
    error_state_indicator): a third of ``copy.copy``'s cost, paid in the tick for every frame."""
    return can.Message(timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_error_frame,
                       channel, msg.dlc, bytearray(msg.data), msg.is_fd, is_rx, msg.bitrate_switch,
                       msg.error_state_indicator)
