"""A one-line live status of the benchmark on a terminal (stderr); silent when stderr is not a tty."""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO


class Live:
    def __init__(self, total_stages: int, enabled: bool | None = None, stream: TextIO | None = None,
                 every_s: float = 0.2) -> None:
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total = max(1, total_stages)
        self.done_stages = 0
        self.every_s = every_s
        self._label = ""
        self._t0 = time.perf_counter()
        self._stage_t0 = self._t0
        self._last = 0.0
        self._lock = threading.Lock()
        self._ticker: threading.Thread | None = None
        self._stop_ticker = threading.Event()

    def stage(self, label: str, seconds: float | None = None, ticker: bool = False) -> Callable[[float], None]:
        """Start a stage; the returned callback takes the seconds done (of ``seconds``) and redraws.

        ``ticker``: for a stage that reports no progress of its own (a child process), redraw its
        elapsed time twice a second from a thread (never used while a loop is being timed).
        """
        self._end_ticker()
        self.done_stages += 1
        self._label = label
        self._stage_t0 = time.perf_counter()
        self._draw("")
        if ticker and self.enabled:
            self._stop_ticker.clear()
            self._ticker = threading.Thread(target=self._tick, daemon=True)
            self._ticker.start()

        def progress(done_s: float) -> None:
            now = time.perf_counter()
            if now - self._last < self.every_s:
                return
            self._last = now
            if seconds:
                frac = min(1.0, done_s / seconds)
                self._draw(f"[{'#' * int(frac * 20):<20}] {frac * 100:3.0f}%")
            else:
                self._draw(f"{done_s:.1f} s")

        return progress

    def _tick(self) -> None:
        while not self._stop_ticker.wait(0.5):
            self._draw(f"{time.perf_counter() - self._stage_t0:.0f} s")

    def _end_ticker(self) -> None:
        if self._ticker is not None:
            self._stop_ticker.set()
            self._ticker.join(1.0)
            self._ticker = None

    def _draw(self, detail: str) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._t0
        with self._lock:
            self.stream.write(f"\rbench {self.done_stages}/{self.total} {self._label} {detail}  ({elapsed:.0f} s)\x1b[K")
            self.stream.flush()

    def close(self) -> None:
        self._end_ticker()
        if self.enabled:
            with self._lock:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
