"""C ``cyclictest`` (Debian/Ubuntu package rt-tests) at a given interval: the reference loop.

One measurement thread wakes every ``interval_us`` on an absolute
``clock_nanosleep`` deadline and records how late it woke, in a histogram of
1 µs bins (``--histfile``). Run with the same scheduling policy as our loop
(SCHED_OTHER by default; SCHED_FIFO when asked) and without touching the
machine's power management (``--default-system``). Absent or failing, it gives
``None`` with the reason: install it with ``apt-get install rt-tests``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

INSTALL_HINT = "install it with 'apt-get install rt-tests' (Debian/Ubuntu) or 'dnf install rt-tests'"
HIST_MAX_US = 10_000


@dataclass(frozen=True, slots=True)
class CyclicRun:
    """One cyclictest run: the histogram (µs -> samples) and its own summary."""

    interval_us: int
    loops: int
    counts: dict[int, int]
    overflows: int
    min_us: float | None
    avg_us: float | None
    max_us: float | None

    @property
    def samples(self) -> int:
        return sum(self.counts.values()) + self.overflows


class CyclictestUnavailable(RuntimeError):
    """cyclictest is not installed or cannot run here; the message says why and what to do."""


def find() -> str | None:
    return shutil.which("cyclictest")


def parse_histfile(text: str) -> tuple[dict[int, int], int, dict[str, float]]:
    """(counts, overflows, {'min','avg','max'}) of a one-thread ``--histfile``."""
    counts: dict[int, int] = {}
    overflows = 0
    summary: dict[str, float] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            key, value = key.strip(), value.strip().split()
            if sep and value:
                names = {"Min Latencies": "min", "Avg Latencies": "avg", "Max Latencies": "max",
                         "Histogram Overflows": "overflows"}
                if key in names:
                    try:
                        summary[names[key]] = float(value[0])
                    except ValueError:
                        pass
            continue
        parts = line.split()
        if len(parts) >= 2 and parts[0].isdigit() and parts[1].isdigit():
            c = int(parts[1])
            if c:
                counts[int(parts[0])] = c
    overflows = int(summary.pop("overflows", 0))
    return counts, overflows, summary


def run(interval_us: int, loops: int, fifo_priority: int | None = None, timeout_s: float | None = None) -> CyclicRun:
    """Run cyclictest for ``loops`` wake-ups; raises :class:`CyclictestUnavailable`."""
    exe = find()
    if exe is None:
        raise CyclictestUnavailable(f"cyclictest is not installed; {INSTALL_HINT}")
    with tempfile.TemporaryDirectory(prefix="caudal-bench-") as tmp:
        hist = os.path.join(tmp, "hist.txt")
        cmd = [exe, "-t1", f"-i{interval_us}", "-l", str(loops), "-q", "-h", str(HIST_MAX_US),
               f"--histfile={hist}", "--default-system"]
        cmd += ["-m", f"-p{fifo_priority}", "--policy=fifo"] if fifo_priority is not None else ["--policy=other"]
        limit = timeout_s if timeout_s is not None else 30.0 + 3.0 * loops * interval_us / 1e6
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=limit, check=False)
        except subprocess.TimeoutExpired:
            raise CyclictestUnavailable(f"cyclictest did not finish {loops} loops within {limit:.0f} s") from None
        except OSError as exc:
            raise CyclictestUnavailable(f"cyclictest could not start ({exc}); {INSTALL_HINT}") from None
        try:
            text = open(hist, encoding="utf-8").read()
        except OSError:
            text = ""
        if r.returncode != 0 or not text:
            why = (r.stderr.strip() or r.stdout.strip()).splitlines()[-1:] or ["no output"]
            raise CyclictestUnavailable(f"cyclictest failed (exit {r.returncode}): {why[0]}"
                                        + ("; SCHED_FIFO needs root or CAP_SYS_NICE" if fifo_priority else ""))
    counts, overflows, summary = parse_histfile(text)
    if not counts and not overflows:
        raise CyclictestUnavailable("cyclictest wrote an empty histogram")
    return CyclicRun(interval_us, loops, counts, overflows, summary.get("min"), summary.get("avg"), summary.get("max"))


def merge(runs: list[CyclicRun]) -> CyclicRun:
    """Several runs at the same interval as one (histograms added, extremes kept)."""
    counts: dict[int, int] = {}
    for r in runs:
        for k, c in r.counts.items():
            counts[k] = counts.get(k, 0) + c
    n = sum(r.samples for r in runs)
    avgs = [(r.avg_us, r.samples) for r in runs if r.avg_us is not None]
    mins = [r.min_us for r in runs if r.min_us is not None]
    maxs = [r.max_us for r in runs if r.max_us is not None]
    return CyclicRun(runs[0].interval_us, sum(r.loops for r in runs), counts, sum(r.overflows for r in runs),
                     min(mins) if mins else None,
                     round(sum(a * s for a, s in avgs) / n, 2) if avgs and n else None,
                     max(maxs) if maxs else None)


def missed(r: CyclicRun) -> int:
    """Wake-ups at least one interval late: the next deadline had passed too (a skipped deadline)."""
    return sum(c for k, c in r.counts.items() if k >= r.interval_us) + r.overflows
