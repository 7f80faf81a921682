"""A PWM channel that records what the firmware put on it."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from hal.clock import Clock
from hal.errors import PortWriteError
from hal.pwm import PwmOutput, check_pulse


@dataclass(frozen=True, slots=True)
class PwmEdge:
    t_ns: int
    pulse_ns: int
    period_ns: int
    enabled: bool


class RecordingPwm(PwmOutput):
    """Keeps the current output and a bounded trace of every change.

    ``clock`` (anything with ``now_ns()``) stamps the changes. ``fail_writes``
    is a fault hook: while set, writes raise :class:`PortWriteError`.
    """

    def __init__(self, name: str, clock: Clock, period_ns: int = 20_000_000, history: int = 100_000) -> None:
        self.name = name
        self._clock = clock
        self._period_ns = period_ns
        self._pulse_ns = 0
        self._enabled = False
        self.trace: deque[PwmEdge] = deque(maxlen=history)
        self.writes = 0
        self.changes = 0  # how many times the output changed (a recorder compares this one number per tick)
        self.fail_writes = False

    def _now(self) -> int:
        return int(self._clock.now_ns())

    def _record(self) -> None:
        self.changes += 1
        self.trace.append(PwmEdge(self._now(), self._pulse_ns, self._period_ns, self._enabled))

    def _check_fault(self, what: str) -> None:
        if self.fail_writes:
            raise PortWriteError(f"PWM '{self.name}': {what} failed (injected fault)")

    @property
    def period_ns(self) -> int:
        return self._period_ns

    @property
    def pulse_ns(self) -> int:
        return self._pulse_ns

    @property
    def enabled(self) -> bool:
        return self._enabled

    def set_period_ns(self, period_ns: int) -> None:
        self._check_fault("set_period")
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        self._period_ns = int(period_ns)
        self._pulse_ns = min(self._pulse_ns, self._period_ns)
        self._record()

    def write_pulse_ns(self, pulse_ns: int) -> None:
        self._check_fault("write_pulse")
        check_pulse(pulse_ns, self._period_ns)
        self.writes += 1
        if pulse_ns != self._pulse_ns:
            self._pulse_ns = pulse_ns
            self._record()

    def enable(self, on: bool = True) -> None:
        self._check_fault("enable")
        if on != self._enabled:
            self._enabled = on
            self._record()
