"""The run log's hand-off: the tick's bounded queue and the writer thread that empties it.

What the tick may rely on: a full queue in real time drops whole records (counted, reported once
as ``log-overflow``); a consumer that fails is taken out and reported as ``run-log-failed``, the
others go on; and once the firmware has stopped, :meth:`Handoff.settle` lets the writer take
everything queued, paced or not (a paced writer waits for the next tick's deadline, and after the
last tick there is none).
"""
from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

from tools.runlog.handoff import GUARD_NS, Handoff, Pace


@dataclass(frozen=True)
class Raw:
    t_ns: int


class Keep:
    name = "keep"

    def __init__(self, gate: threading.Event | None = None) -> None:
        self.got: list[int] = []
        self.gate = gate
        self.closed = False

    def take(self, raw: Raw) -> Iterator[None]:
        if self.gate is not None:
            self.gate.wait()
        for _ in range(3):  # a few messages, each a step the pacing may stop between
            yield
        self.got.append(raw.t_ns)

    def idle(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


class Broken(Keep):
    name = "broken"

    def take(self, raw: Raw) -> Iterator[None]:
        yield
        raise OSError(28, "No space left on device")


def _reports(h: Handoff) -> list[tuple[str, str, str]]:
    out: list[tuple[str, str, str]] = []
    h.poll(lambda *r: out.append(r))
    return out


def test_a_paced_writer_takes_everything_queued_once_the_ticks_are_over():
    keep = Keep()
    h = Handoff([keep], capacity=5000, pace=Pace(tick_ns=1_000_000, guard_ns=GUARD_NS))
    try:
        t0 = time.monotonic_ns()
        for k in range(2000):  # the last deadline is long past when the run ends: only settle() lets it go on
            h.write(Raw(t0 + k * 1_000_000 // 1000))
        assert h.settle(timeout_s=120), f"{len(keep.got)} of 2000 written, {h.queued} still queued"
        assert keep.got == [t0 + k * 1000 for k in range(2000)]  # all of them, in order
        assert h.queued == 0 and h.dropped == 0 and h.written == 2000
    finally:
        h.close()
    assert keep.closed


def test_a_full_queue_in_real_time_drops_whole_records_and_says_so_once():
    gate = threading.Event()
    keep = Keep(gate)
    h = Handoff([keep], capacity=10, pace=Pace(tick_ns=1_000_000, guard_ns=GUARD_NS))
    try:
        t0 = time.monotonic_ns()
        for k in range(50):
            h.write(Raw(t0 + k))  # the writer is held at the gate: the tick never waits for it
        assert 39 <= h.dropped <= 40  # 10 queued (and one taken before the gate, at most)
        reports = _reports(h)
        assert [r[0] for r in reports] == ["log-overflow"] and reports[0][2] == "log"
        assert _reports(h) == []  # said once for what was dropped since the last poll
        gate.set()
        assert h.settle(timeout_s=120)
        assert len(keep.got) + h.dropped == 50 and keep.got == sorted(keep.got)
    finally:
        gate.set()
        h.close()


def test_a_consumer_that_fails_is_taken_out_and_the_others_go_on():
    keep, broken = Keep(), Broken()
    h = Handoff([broken, keep], capacity=100)
    try:
        for k in range(20):
            h.write(Raw(k))
        assert h.settle(timeout_s=120)
        assert keep.got == list(range(20)) and broken.closed and broken not in h.consumers
        reports = _reports(h)
        assert [(r[0], r[2]) for r in reports] == [("run-log-failed", "log")]
        assert "broken" in reports[0][1] and "No space left on device" in reports[0][1]
    finally:
        h.close()


def test_the_ticks_own_write_reports_a_drop_when_given_a_report():
    gate = threading.Event()
    got: list[tuple[str, str, str]] = []
    h = Handoff([Keep(gate)], capacity=3, pace=Pace(tick_ns=1_000_000, guard_ns=GUARD_NS), report=lambda *r: got.append(r))
    try:
        t0 = time.monotonic_ns()
        for k in range(10):
            h.write(Raw(t0 + k))
        assert got and {r[0] for r in got} == {"log-overflow"}  # from write itself: no poll needed
        assert sum(int(r[1].split()[0]) for r in got) == h.dropped  # every drop said, each once
    finally:
        gate.set()
        h.close()


def test_the_writer_collects_garbage_and_the_tick_never_does():
    import gc
    import weakref

    before = gc.isenabled()  # on, unless something earlier in this process left a writer running
    seen_threads: list[int] = []

    def cb(phase: str, info: dict) -> None:
        if phase == "start":
            seen_threads.append(threading.get_ident())

    class Cycle:
        pass

    a, b = Handoff([Keep()], capacity=5000), Handoff([Keep()], capacity=5000)
    gc.callbacks.append(cb)
    try:
        assert not gc.isenabled()  # automatic collection is off while a writer runs
        c = Cycle()
        c.me = c  # cyclic garbage: only a collection frees it
        gone = threading.Event()
        weakref.finalize(c, gone.set)
        del c
        for k in range(3 * 50):  # GC_EVERY records: the writer collects
            a.write(Raw(k))
        assert a.settle(timeout_s=120)
        assert gone.wait(60), "the writer did not collect the cycle"
        assert seen_threads and threading.get_ident() not in seen_threads  # collections ran on the writer's thread
        a.close()
        assert not gc.isenabled()  # the other writer still runs
    finally:
        gc.callbacks.remove(cb)
        a.close()
        b.close()
    assert gc.isenabled() == before  # restored as it was when the last writer closed
