"""A live status line on a terminal (stderr), silent otherwise."""
from __future__ import annotations

import sys
import time
from collections.abc import Callable


class Progress:
    def __init__(self, total_s: float | None, status: Callable[[], str] | None = None,
                 enabled: bool | None = None, every_s: float = 0.2) -> None:
        self.total_s = total_s
        self.status = status
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.every_s = every_s
        self._last = 0.0
        self._w0 = time.perf_counter()
        self._shown = False

    def __call__(self, sim_s: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last < self.every_s:
            return
        self._last = now
        wall = now - self._w0
        speed = f"  x{sim_s / wall:.1f} real time" if wall > 0 else ""
        total = f"/{self.total_s:.1f}" if self.total_s else ""
        pct = ""
        if self.total_s:
            frac = min(1.0, sim_s / self.total_s)
            bar = "#" * int(frac * 20)
            pct = f"[{bar:<20}] {frac * 100:3.0f}%  "
        extra = f"  {self.status()}" if self.status else ""
        sys.stderr.write(f"\r{pct}{sim_s:.1f}{total} s{speed}{extra}\x1b[K")
        sys.stderr.flush()
        self._shown = True

    def done(self) -> None:
        if self._shown:
            sys.stderr.write("\r\x1b[K")
            sys.stderr.flush()
