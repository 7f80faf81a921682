"""Results on disk: one JSON line per finished item, appended and synced as it comes back.

A line cut short by a crash is skipped when the store is read again (and counted);
an item stored twice keeps its last result.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


class ResultStore:
    def __init__(self, directory: Path, name: str = "points.jsonl") -> None:
        self.dir = directory
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = directory / name
        self._results: dict[str, dict[str, Any]] = {}
        self.torn_lines = 0
        if self.path.exists():
            text = self.path.read_text(encoding="utf-8")
            if text and not text.endswith("\n"):  # a line cut short: the next one starts on its own line
                with open(self.path, "a", encoding="utf-8") as f:
                    f.write("\n")
            for line in text.splitlines():
                try:
                    rec = json.loads(line)
                    self._results[rec["key"]] = rec["result"]
                except (ValueError, KeyError, TypeError):
                    self.torn_lines += 1

    def get(self, key: str) -> dict[str, Any] | None:
        return self._results.get(key)

    def items(self) -> list[tuple[str, dict[str, Any]]]:
        """Every stored (key, result), in the order first stored."""
        return list(self._results.items())

    def __len__(self) -> int:
        return len(self._results)

    def add(self, key: str, result: dict[str, Any]) -> None:
        line = json.dumps({"key": key, "result": result}, allow_nan=True) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        self._results[key] = result
