"""A PWM channel that records what the firmware put on it."""
from __future__ import annotations

from array import array
from collections.abc import Iterator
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


class PwmTrace:
    """The last ``maxlen`` changes of a channel, oldest first, read as :class:`PwmEdge` values.

    Kept as a ring of integers (time, pulse, period, enabled: four to a change) and turned
    into :class:`PwmEdge` only when read: recording a change allocates nothing that outlives
    the tick, so a long run does not fill the garbage collector's young generation with edges
    (the MFC fish changes four channels every 5 ms) and set it collecting inside the firmware's
    ticks. Iterate it, index it, take its ``len`` or ``clear`` it, as the deque it replaces.
    """

    __slots__ = ("maxlen", "_ring", "_oldest")

    def __init__(self, maxlen: int) -> None:
        if maxlen < 0:
            raise ValueError(f"maxlen must be >= 0, got {maxlen}")
        self.maxlen = maxlen
        self._ring = array("q")
        self._oldest = 0  # once full: the index of the oldest change (the next to be overwritten)

    def append(self, t_ns: int, pulse_ns: int, period_ns: int, enabled: bool) -> None:
        ring = self._ring
        if len(ring) < 4 * self.maxlen:
            ring.extend((t_ns, pulse_ns, period_ns, enabled))
        elif self.maxlen:
            i = 4 * self._oldest
            ring[i] = t_ns
            ring[i + 1] = pulse_ns
            ring[i + 2] = period_ns
            ring[i + 3] = enabled
            self._oldest = self._oldest + 1 if self._oldest + 1 < self.maxlen else 0

    def clear(self) -> None:
        self._ring = array("q")
        self._oldest = 0

    def __len__(self) -> int:
        return len(self._ring) // 4

    def _edge(self, k: int) -> PwmEdge:
        """The k-th oldest change (0 <= k < len)."""
        i = 4 * ((self._oldest + k) % len(self))
        r = self._ring
        return PwmEdge(r[i], r[i + 1], r[i + 2], bool(r[i + 3]))

    def __iter__(self) -> Iterator[PwmEdge]:
        return (self._edge(k) for k in range(len(self)))

    def __getitem__(self, index: int) -> PwmEdge:
        n = len(self)
        k = index + n if index < 0 else index
        if not 0 <= k < n:
            raise IndexError(f"PWM trace index {index} out of range ({n} changes kept)")
        return self._edge(k)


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
        self.trace = PwmTrace(history)
        self.writes = 0
        self.changes = 0  # how many times the output changed (a recorder compares this one number per tick)
        self.fail_writes = False

    def _record(self) -> None:
        self.changes += 1
        self.trace.append(int(self._clock.now_ns()), self._pulse_ns, self._period_ns, self._enabled)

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
        if self.fail_writes:
            self._check_fault("write_pulse")
        check_pulse(pulse_ns, self._period_ns)
        self.writes += 1
        if pulse_ns != self._pulse_ns:
            self._pulse_ns = pulse_ns
            self.changes += 1  # _record(), inline: the amplifiers change every frame
            self.trace.append(int(self._clock.now_ns()), pulse_ns, self._period_ns, self._enabled)

    def enable(self, on: bool = True) -> None:
        self._check_fault("enable")
        if on != self._enabled:
            self._enabled = on
            self._record()
