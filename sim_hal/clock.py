"""The virtual clock of lockstep simulation: time moves only when told to."""
from __future__ import annotations


class VirtualClock:
    """``sleep_until_ns`` *sets* the time; nothing else moves it.

    ``stalled`` is a fault hook (``sim_hal.faults``): while set, time does not move.
    """

    realtime = False

    def __init__(self, start_ns: int = 0) -> None:
        self._now = int(start_ns)
        self.stalled = False

    def now_ns(self) -> int:
        return self._now

    def sleep_until_ns(self, deadline_ns: int) -> None:
        if deadline_ns > self._now and not self.stalled:
            self._now = int(deadline_ns)

    def advance_ns(self, dt_ns: int) -> None:
        if dt_ns < 0:
            raise ValueError(f"time cannot go back ({dt_ns} ns)")
        if not self.stalled:
            self._now += int(dt_ns)
