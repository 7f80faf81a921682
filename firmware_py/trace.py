"""Per-tick traces of every topic, for determinism checks and replay.

:class:`TraceHasher` folds each tick's topic values into a SHA-256, so two
runs can be compared bit for bit in constant memory; ``keep_rows`` also keeps
them for a first-difference report.
"""
from __future__ import annotations

import hashlib
import struct

from firmware_py.topics import Topics


class TraceHasher:
    def __init__(self, topics: Topics, keep_rows: bool = False) -> None:
        self.topics = topics
        self._h = hashlib.sha256()
        self.rows: list[tuple[int, str]] | None = [] if keep_rows else None
        self.ticks = 0

    def __call__(self, tick: int, now_ns: int) -> None:
        parts = [f"{n}={s.seq}:{s.t_ns}:{s.value!r}" for n, s in self.topics.snapshot().items()]
        line = "|".join(parts)
        self._h.update(struct.pack("<qq", tick, now_ns))
        self._h.update(line.encode())
        self.ticks += 1
        if self.rows is not None:
            self.rows.append((tick, line))

    def hexdigest(self) -> str:
        return self._h.hexdigest()
