"""Ports that play a run log's inputs back to a firmware.

:class:`ReplayBus` *is* a python-can bus (the firmware's CAN port is a
``BusABC``): recorded frames the firmware received are offered at the tick they
arrived, what the firmware sends is kept for comparison. :class:`ReplayAdc`
returns the recorded reading of the tick. Serial lines are the simulator's own
in-memory cables, fed from the recorded bytes.
"""
from __future__ import annotations

import copy
from collections import deque
from collections.abc import Callable
from typing import Any

import can

from hal.adc import AnalogInput
from hal.errors import HalError
from sim_hal.clock import VirtualClock


class ReplayBus(can.BusABC):
    """A CAN bus whose far end is a recording."""

    def __init__(self, channel: str, channel_info: str | None = None, **kwargs: Any) -> None:
        self.port = channel
        self.how = "replayed from can.log"
        self._pending: deque[can.Message] = deque()
        self._journal: list[can.Message] = []
        self.sent = 0
        super().__init__(channel=channel, **kwargs)
        # the recorded port's description: the firmware puts it in its messages
        self.channel_info = channel_info or f"replay of CAN port {channel}"

    def offer(self, msg: can.Message) -> None:
        """Make a recorded frame available to ``recv`` (and to the journal, as received)."""
        m = copy.copy(msg)
        m.data = bytearray(msg.data)
        m.is_rx = True
        m.channel = self.port
        self._pending.append(m)
        self._journal.append(m)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        m = copy.copy(msg)
        m.data = bytearray(msg.data)
        m.is_rx = False
        self._journal.append(m)
        self.sent += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._pending:
            return self._pending.popleft(), False
        return None, False

    # the recorder's CanSource side: the direction is known when a frame is offered or sent
    phased = False

    def drain(self, phase: str) -> list[tuple[can.Message, bool]]:
        out, self._journal = self._journal, []
        return [(m, m.is_rx) for m in out]

    def close(self) -> None:
        """The recorder is done with it; the firmware's ports close it (shutdown)."""


class ReplayAdc(AnalogInput):
    def __init__(self, name: str) -> None:
        self.name = name
        self.value: Any = None

    def set(self, value: Any) -> None:
        self.value = value

    def read_volts(self) -> float:
        v = self.value
        if isinstance(v, dict):
            raise HalError(str(v.get("error", "ADC read failed (recorded)")))
        if v is None:
            raise HalError(f"ADC '{self.name}': the recording has no reading for this tick")
        return float(v)


class ReplayClock(VirtualClock):
    """The virtual clock, plus the offset the recorded clock had (a stalled clock, fault ``clock-stall``).

    ``peek()`` gives the recording's next tick; when the scheduler waits for that tick's
    deadline the clock takes the tick's recorded offset, so the firmware's own clock check,
    the first thing in a tick, sees what it saw in the run.
    """

    def __init__(self, start_ns: int = 0) -> None:
        super().__init__(start_ns)
        self.offset_ns = 0
        self.peek: Callable[[], Any] | None = None

    def sleep_until_ns(self, deadline_ns: int) -> None:
        super().sleep_until_ns(deadline_ns)
        nxt = self.peek() if self.peek is not None else None
        if nxt is not None and nxt.data.get("t") == deadline_ns:
            self.offset_ns = int(nxt.data.get("hw", {}).get("clock_offset_ns", self.offset_ns))

    def now_ns(self) -> int:
        return super().now_ns() + self.offset_ns
