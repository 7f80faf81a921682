"""The clock port, and the real-time monotonic clock.

The scheduler takes its time from a :class:`Clock`. On a companion computer that
is :class:`MonotonicClock`; in lockstep simulation ``sim_hal.clock.VirtualClock``
moves only when the scheduler advances it.
"""
from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

log = logging.getLogger(__name__)


@runtime_checkable
class Clock(Protocol):
    """A source of monotonic time in integer nanoseconds."""

    @property
    def realtime(self) -> bool:
        """True when time passes by itself (sleeping waits for the wall clock)."""
        ...

    def now_ns(self) -> int:
        """Current time, ns, monotonic, from an arbitrary origin."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return at ``deadline_ns`` or as soon after it as possible."""
        ...


class MonotonicClock:
    """``time.monotonic_ns`` with a sleep that spins the last stretch.

    ``spin_ns`` is how long before a deadline it stops sleeping and spins; the
    kernel's sleep granularity and wake-up latency are larger than a 1 kHz loop
    can afford, so the last ~200 µs are spent polling the clock.
    """

    realtime = True

    def __init__(self, spin_ns: int = 200_000) -> None:
        if spin_ns < 0:
            raise ValueError(f"spin_ns must be >= 0, got {spin_ns}")
        self.spin_ns = spin_ns

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        remaining = deadline_ns - time.monotonic_ns()
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) / 1e9)
        while time.monotonic_ns() < deadline_ns:
            pass


@dataclass(frozen=True, slots=True)
class RealtimeSetup:
    """What :func:`enable_realtime` managed to get from the kernel."""

    sched_fifo: bool
    memory_locked: bool
    priority: int
    message: str
    # the calling thread's scheduling before (what :func:`restore_scheduling` gives back); None: unknown
    previous_policy: int | None = None
    previous_priority: int = 0


_MCL_CURRENT = 1
_MCL_FUTURE = 2


def enable_realtime(priority: int = 50) -> RealtimeSetup:
    """Ask for SCHED_FIFO at ``priority`` and locked memory, where allowed.

    Never raises: what was refused is logged once, with what to do, and
    returned so the run summary can show it.
    """
    notes: list[str] = []
    fifo = False
    try:
        prev_policy: int | None = os.sched_getscheduler(0)
        prev_priority = os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):
        prev_policy, prev_priority = None, 0
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = True
    except (PermissionError, OSError, AttributeError) as exc:
        notes.append(
            f"SCHED_FIFO refused ({exc}); run as root, give the binary CAP_SYS_NICE, "
            "or set LimitRTPRIO in the systemd unit"
        )
    locked = False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            locked = True
        else:
            err = ctypes.get_errno()
            notes.append(
                f"mlockall refused ({os.strerror(err)}); raise RLIMIT_MEMLOCK "
                "(LimitMEMLOCK=infinity in the systemd unit) or run as root"
            )
    except (OSError, AttributeError) as exc:
        notes.append(f"mlockall unavailable ({exc})")
    message = "real-time: SCHED_FIFO and locked memory" if not notes else "; ".join(notes)
    if notes:
        log.warning("real-time scheduling not fully available: %s", message)
    else:
        log.info("%s (priority %d)", message, priority)
    return RealtimeSetup(sched_fifo=fifo, memory_locked=locked, priority=priority, message=message,
                         previous_policy=prev_policy, previous_priority=prev_priority)


def restore_scheduling(setup: RealtimeSetup) -> None:
    """Give back what :func:`enable_realtime` took, from the thread that called it: its scheduling policy
    (threads and processes started from it later do not inherit SCHED_FIFO: a test's helper process
    pinned beside it, a second session's threads) and the memory lock. Never raises."""
    if setup.sched_fifo and setup.previous_policy is not None:
        try:
            os.sched_setscheduler(0, setup.previous_policy, os.sched_param(setup.previous_priority))
        except (OSError, AttributeError) as exc:
            log.warning("could not restore the scheduling policy after real time (%s)", exc)
    if setup.memory_locked:
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).munlockall()
        except (OSError, AttributeError) as exc:
            log.warning("could not unlock memory after real time (%s)", exc)
