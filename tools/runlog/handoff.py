"""The tick's hand-off to the writer thread: a bounded queue that never blocks the tick.

The tick calls :meth:`Handoff.write` with a :class:`~tools.runlog.recorder.RawTick`
(references to what it published, nothing encoded) and goes on: the call is an
append to a bounded deque. A writer thread takes the records in order and gives each
to its consumers (the MCAP file, the live Foxglove view), which encode, compress and
write outside the tick. When the queue is full (the writer cannot keep up: a slow
disk, a CPU too busy) the record is dropped whole and counted, never waited for (in
lockstep the run log's tick waits, up to a second, for a writer that is still making room,
so a busy machine leaves no gap in a lockstep log); the
firmware's own thread reports it as the fault ``log-overflow`` (the tick's own
:meth:`Handoff.write` reports, through ``report``, what happened since the last tick, so the
supervisor is only ever touched from the tick). A
consumer that fails (a full disk, a permission) is taken out, and its failure
reported the same way; the firmware keeps running.

In real time the writer must not hold the interpreter's lock when a tick is due (Python
threads share one; a thread that wants it back waits up to the switch interval, 5 ms, which
skipped 15 % of the ticks when the writer worked in bursts). So it is paced (:class:`Pace`):
it works one step at a time (a consumer's ``take`` yields between its steps: the run log's sink
takes three a tick), and starts one only when it expects to finish it (its recent times)
before the next tick's deadline less a guard; otherwise it sleeps: it works in the idle part
of each period and leaves the lock free when the next tick comes (the clock wakes the tick for
its final spin before the guard, and gets the lock when the writer goes to sleep).
It does not hand the lock over between steps (``time.sleep(0)``): a tick that took it then
left the writer waiting for it, and the interpreter's forced switch took it back from the tick
half a millisecond later, in the middle of its tasks (quick `caudal bench --only recorder`,
three alternated pairs under load: the writer's CPU 197-210 us a tick against 249-255, the
real-time figure 22/42/31 us added against 31/41/47). The tick does not wake it for every record: a wake-up is a thread switch (on the
design before this one, with the writer's MCAP work switched off, real time here: a ring per
record added 33 and 53 us to the tick where no ring added 20 and 16, and the writer spent
55 us of CPU a tick where it spent 18-20). The tick rings only once :data:`BATCH` records wait; a writer whose
work was cut short by a deadline sleeps until just after the next tick has ended (the
ticks' recent lengths) and goes on. In lockstep (no deadlines) it works as fast as it can.

The garbage collector: a firmware alone allocates nothing that outlives its tick (a run
without a log does no collection at all), but the records waiting in the queue do, so
with a log the interpreter's automatic collections came, and they came inside the tick that
crossed the allocation threshold (lockstep here: 59 youngest-generation collections of ~90 us
and 5 of the next of ~830 us in 3,000 ticks: a 1 kHz tick skipped each time). While a writer
runs, automatic collection is off (process-wide, see :class:`_GcOff`) and the writer collects
the youngest generations itself every :data:`GC_EVERY` records, as a step of its own (paced
in real time like a message): the tick never pays for a collection.
"""
from __future__ import annotations

import gc
import logging
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from tools.runlog.recorder import RawTick

log = logging.getLogger(__name__)

#: how long the writer sleeps when the queue is empty: it wakes once per period, takes
#: everything queued, and goes back to sleep (no per-tick wake-up for the tick to pay)
WRITER_PERIOD_S = 0.02
FULL_WAIT_S = 1.0  # lockstep: the longest a tick waits for a writer that makes no room before it is taken as stalled
SWITCH_INTERVAL_S = 0.0005  # in real time: the longest a tick waits for the lock the writer holds
SETTLE_S = 30.0  # after the run: the longest settle() waits for the writer to take what is queued


class Consumer(Protocol):
    """What the writer thread feeds: ``take(raw)`` per tick (None, or an iterator of steps the writer
    paces), ``idle()`` when the queue is empty."""

    name: str

    def take(self, raw: RawTick) -> Iterator[None] | None: ...

    def idle(self) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True, slots=True)
class Pace:
    """Real-time pacing: the tick period and the guard before each deadline (both in ns of ``time.monotonic_ns``,
    the real-time clock's time base)."""

    tick_ns: int
    guard_ns: int


GUARD_NS = 100_000  # a record is started only if it should end this long before the next deadline
BATCH = 8  # real time: the tick rings a waiting writer once this many records are queued
GC_EVERY = 50  # records: the writer collects the youngest generation this often (a record is ~15 tracked objects)
GC_OLDER_EVERY = 10  # ... and the middle generation at every this many of those


class _GcOff:
    """Automatic garbage collection off while any writer runs (process-wide, so counted across writers: a run log and a
    live view each have one); restored as it was when the last one closes."""

    _lock = threading.Lock()
    _owners = 0
    _was_enabled = False

    @classmethod
    def take(cls) -> None:
        with cls._lock:
            if cls._owners == 0:
                cls._was_enabled = gc.isenabled()
                gc.disable()
            cls._owners += 1

    @classmethod
    def give_back(cls) -> None:
        with cls._lock:
            cls._owners -= 1
            if cls._owners == 0 and cls._was_enabled:
                gc.enable()
AFTER_TICK_NS = 30_000  # real time: a cut-short writer wakes this long after the next tick should have ended


def pace_for(fw: Any) -> Pace | None:
    """The pacing of a firmware's writer: None in lockstep; in real time its tick period and :data:`GUARD_NS`.
    (The clock's final spin before a deadline needs the lock too, but a spin that starts late costs nothing.)"""
    if not fw.ports.clock.realtime:
        return None
    return Pace(int(fw.scheduler.tick_ns), GUARD_NS)


class Handoff:
    """A bounded queue of raw ticks and the thread that empties it into ``consumers``."""

    def __init__(self, consumers: list[Consumer], capacity: int = 2000,
                 on_failure: Callable[[str, str], None] | None = None, pace: Pace | None = None,
                 wait_when_full: bool = False, report: Callable[[str, str, str], None] | None = None) -> None:
        self.consumers = list(consumers)
        self.report = report  # write() reports drops and failures through it: report(name, detail, action)
        self.capacity = capacity
        self.pace = pace
        # lockstep's run log: the scheduler owns the clock, so a full queue holds the tick (up to FULL_WAIT_S) until the
        # writer has made room instead of leaving a gap: a busy machine must not change what a lockstep run records. A
        # writer that makes no room in that time is stalled (a hung disk): from then on a full queue drops, counted, and
        # the tick never waits again. In real time a full queue always drops.
        self.wait_when_full = wait_when_full and pace is None
        self._room = threading.Event()
        self._est_ns = 0  # how long a step (a part of a record) has taken lately (the pacing's estimate)
        self._pending: Iterator[None] | None = None  # the record being written, step by step
        self._q: deque[RawTick] = deque()
        # the writer's doorbell: a bare lock the writer blocks on and the tick releases (one C call; an Event's
        # set() is Python code around a Condition: the real-time hand-off took 12 us of the tick here, 7 with this)
        self._bell = threading.Lock()
        self._bell.acquire()
        self._waiting = False
        self._last_t = 0  # the nominal time of the last tick handed over
        self._last_end_ns = 0  # when it was handed over (monotonic ns)
        self._tick_len_ns = 0  # how long ticks have lately taken from their deadline to their hand-off
        self._stop = False
        self._ticks_over = False  # settle(): the firmware ticks no more, so no deadline is left to pace for
        self.dropped = 0
        self.written = 0
        self.failures: list[tuple[str, str]] = []  # (consumer, what went wrong), in the order they failed
        self._reported_failures = 0
        self._reported_dropped = 0
        self._on_failure = on_failure
        self._old_switch: float | None = None
        if pace is not None and sys.getswitchinterval() > SWITCH_INTERVAL_S:
            # a tick that finds the writer holding the lock gets it within 0.5 ms, not 5 (process-wide; restored at close)
            self._old_switch = sys.getswitchinterval()
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        _GcOff.take()
        self._gc_taken = True
        self._thread = threading.Thread(target=self._loop, name="runlog-writer", daemon=True)
        self._thread.start()

    # ---- the tick's side ---------------------------------------------------------------
    def write(self, raw: RawTick) -> None:
        """Queue one tick; a full queue drops it (counted) instead of waiting (or, ``wait_when_full``, waits)."""
        if self.wait_when_full and len(self._q) >= self.capacity:
            end = time.monotonic() + FULL_WAIT_S
            while len(self._q) >= self.capacity and self._thread.is_alive():
                if time.monotonic() > end:
                    self.wait_when_full = False  # stalled: drop from now on
                    break
                self._room.clear()
                self._ring()
                self._room.wait(WRITER_PERIOD_S)
        q = self._q
        if len(q) >= self.capacity:
            self.dropped += 1
        else:
            q.append(raw)
            if self.pace is not None:
                self._last_t = raw.t_ns
                self._last_end_ns = time.monotonic_ns()
                if self._waiting and len(q) >= BATCH:
                    self._ring()
        if self.report is not None and (self.dropped != self._reported_dropped
                                        or self._reported_failures != len(self.failures)):
            self.poll(self.report)

    def poll(self, report: Callable[[str, str, str], None]) -> None:
        """From the tick: report what happened since the last poll (``report(name, detail, action)``)."""
        if self.dropped != self._reported_dropped:
            n = self.dropped - self._reported_dropped
            self._reported_dropped = self.dropped
            report("log-overflow", f"{n} tick record(s) dropped ({self.dropped} in all): the writer could not keep up "
                   f"with the queue of {self.capacity} ticks; the log has gaps there (give --log a faster disk, "
                   "or lower the tick rate)", "log")
        while self._reported_failures < len(self.failures):
            name, why = self.failures[self._reported_failures]
            self._reported_failures += 1
            report("run-log-failed", f"{name}: {why}", "log")

    @property
    def queued(self) -> int:
        return len(self._q)

    def _ring(self) -> None:
        """Wake the writer if it waits (releasing a lock nobody holds is refused: it was rung already)."""
        try:
            self._bell.release()
        except RuntimeError:
            pass

    # ---- the writer's side ---------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            stop = self._stop
            pace = None if stop or self._ticks_over else self.pace
            if not self._drain(pace):
                if pace is not None:
                    self._sleep_past_next_tick(pace)
                continue
            if stop:
                return
            self._idle()
            self._waiting = True
            self._bell.acquire(timeout=WRITER_PERIOD_S)  # rung (the lock is the writer's again) or timed out
            self._waiting = False

    def _steps(self, raw: RawTick) -> Iterator[None]:
        """One record through every consumer, step by step; a consumer that fails is taken out."""
        for c in list(self.consumers):
            try:
                steps = c.take(raw)
                if steps is not None:
                    for _ in steps:
                        yield
            except Exception as exc:  # noqa: BLE001 - a full disk, a value it cannot take: that consumer stops, the run goes on
                self._fail(c.name, f"{type(exc).__name__}: {exc}", c)
        self.written += 1
        if self.written % GC_EVERY == 0:
            yield  # the collection is a step of its own: paced in real time like a message
            gc.collect(1 if self.written % (GC_EVERY * GC_OLDER_EVERY) == 0 else 0)

    def _sleep_past_next_tick(self, pace: Pace) -> None:
        """Cut short by a deadline: sleep (the lock free) until the next tick should have handed its record over."""
        last_t, end = self._last_t, self._last_end_ns
        if end > last_t:  # the ticks' recent lengths, deadline to hand-off (a moving average, one in eight)
            self._tick_len_ns = min((7 * self._tick_len_ns + end - last_t) // 8, pace.tick_ns)
        wake = last_t + pace.tick_ns + self._tick_len_ns + AFTER_TICK_NS
        now = time.monotonic_ns()
        if wake <= now:  # that tick is late or already over: wake after the one after it
            wake = now + pace.tick_ns // 2
        time.sleep((wake - now) / 1e9)

    def _drain(self, pace: Pace | None) -> bool:
        """Write what is queued; whether all of it was (False: paced, and the next tick's deadline was near)."""
        q = self._q
        while True:
            if self._pending is None:
                if not q:
                    return True
                self._pending = self._steps(q.popleft())
                self._room.set()
            t0 = 0
            if pace is not None:
                t0 = time.monotonic_ns()
                if t0 + self._est_ns > self._last_t + pace.tick_ns - pace.guard_ns:
                    self._est_ns = self._est_ns * 7 // 8  # one slow step (the first, making channels) must not stop it
                    return False  # the next tick is near: leave the lock to it, go on after its hand-off
            try:
                next(self._pending)
            except StopIteration:
                self._pending = None
            if pace is not None:  # a moving average of the steps' times (one in five), at most half a period
                self._est_ns = min((4 * self._est_ns + time.monotonic_ns() - t0) // 5, pace.tick_ns // 2)

    def _idle(self) -> None:
        for c in list(self.consumers):
            try:
                c.idle()
            except Exception as exc:  # noqa: BLE001 - as in _drain
                self._fail(c.name, f"{type(exc).__name__}: {exc}", c)

    def _fail(self, name: str, why: str, consumer: Consumer | None) -> None:
        log.error("run log: %s failed: %s", name, why)
        if consumer is not None and consumer in self.consumers:
            self.consumers.remove(consumer)
            _close_quietly(consumer)
        self.failures.append((name, why))
        if self._on_failure is not None:
            self._on_failure(name, why)

    def settle(self, timeout_s: float = SETTLE_S) -> bool:
        """Wait (bounded) until the writer has taken everything queued so far; whether it has. Called once the
        firmware has stopped, so that what the writer finds on the way (a full disk) is in the run's summary.
        From here the writer is not paced: no tick is coming (paced, it would wait for one forever)."""
        self._ticks_over = True
        end = time.monotonic() + timeout_s
        while (self._q or self._pending is not None) and self._thread.is_alive():
            if time.monotonic() > end:
                return False
            self._ring()
            self._room.clear()
            self._room.wait(WRITER_PERIOD_S)
        return True

    def close(self, timeout_s: float = 30.0) -> None:
        """Write what is queued, stop the thread, close the consumers."""
        if not self._thread.is_alive():
            self._give_back_gc()
            return
        self._stop = True
        self._ring()
        t0 = time.monotonic()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.error("run log: the writer did not finish within %.0f s (%d ticks still queued)",
                      time.monotonic() - t0, len(self._q))
        for c in self.consumers:
            _close_quietly(c)
        self.consumers = []
        self._give_back_gc()
        if self._old_switch is not None:
            sys.setswitchinterval(self._old_switch)
            self._old_switch = None


    def _give_back_gc(self) -> None:
        if self._gc_taken:
            self._gc_taken = False
            _GcOff.give_back()


def _close_quietly(c: Any) -> None:
    try:
        c.close()
    except Exception as exc:  # noqa: BLE001 - release the rest
        log.warning("run log: closing %s failed: %s", getattr(c, "name", c), exc)
