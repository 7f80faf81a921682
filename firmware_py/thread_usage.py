"""What the host did to the firmware's thread while it ticked: preemptions and page faults.

A real-time run's overruns have three possible causes outside the task's own code: another
thread (or the kernel) taking the CPU, the thread waiting for memory to be paged in, and time
the thread's own kernel does not see (interrupts; on a virtual machine, its host running
another guest on the same CPU). Linux counts the first two per thread (``getrusage`` with
``RUSAGE_THREAD``): read at the start and the end of the run, they tell a Pi's user which of
the three to look at, at no cost to the ticks. Where the count is not available (not Linux),
there is no figure rather than a wrong one.
"""
from __future__ import annotations

from dataclasses import dataclass

try:
    import resource
except ImportError:  # not a Unix: no per-thread counts
    resource = None  # type: ignore[assignment]  # the module is absent on this platform


@dataclass(frozen=True, slots=True)
class ThreadUsage:
    """Counts of the calling thread since it started (or, from :meth:`since`, over an interval)."""

    involuntary_switches: int  # the kernel took the CPU from the thread (another thread or process ran)
    page_faults_minor: int  # a page mapped on first touch (no disk): normal while the heap grows
    page_faults_major: int  # a page read from disk: memory was not locked (mlockall)

    def since(self, start: ThreadUsage) -> ThreadUsage:
        return ThreadUsage(self.involuntary_switches - start.involuntary_switches,
                           self.page_faults_minor - start.page_faults_minor,
                           self.page_faults_major - start.page_faults_major)

    def plus(self, other: ThreadUsage) -> ThreadUsage:
        return ThreadUsage(self.involuntary_switches + other.involuntary_switches,
                           self.page_faults_minor + other.page_faults_minor,
                           self.page_faults_major + other.page_faults_major)

    def as_dict(self) -> dict[str, int]:
        return {"involuntary_switches": self.involuntary_switches, "page_faults_minor": self.page_faults_minor,
                "page_faults_major": self.page_faults_major}


ZERO = ThreadUsage(0, 0, 0)


def thread_usage() -> ThreadUsage | None:
    """The calling thread's counts so far, or None where the platform has no per-thread counts."""
    who = getattr(resource, "RUSAGE_THREAD", None)
    if who is None:
        return None
    try:
        r = resource.getrusage(who)
    except OSError:
        return None
    return ThreadUsage(r.ru_nivcsw, r.ru_minflt, r.ru_majflt)
