"""The run log writer's own CPU per tick: ``McapSink.take`` over a lockstep dolphin run's ticks.

The real-time bench (``tools/bench/recorder.py``) sees the writer thread only as the process's CPU
beside the tick thread's, with the pacing, the garbage collection and the host's noise in it. Here
the ticks are captured first (the recorder's :class:`~tools.runlog.recorder.RawTick` of each tick,
from a lockstep run with ``--log``), and then written again and again into fresh run logs by the
sink alone, on this thread: the thread CPU time per tick of the sink's work (encode the JSON, write
the MCAP records, compress the chunks, the candump log), best of ``repeats``. Normalised with the
host speed like the rest (SPEC §8).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from firmware_py.config import load_config
from tools.bench.lockstep import WARMUP_S
from tools.runlog.mcap_sink import McapSink
from tools.runlog.recorder import RawTick
from tools.runner import open_session


class _Capture:
    """A recorder's sink that keeps the raw ticks."""

    def __init__(self) -> None:
        self.raws: list[RawTick] = []

    def write(self, raw: RawTick) -> None:
        self.raws.append(raw)

    def close(self) -> None:
        pass


def capture(ticks: int, tmp: Path) -> tuple[list[RawTick], list[str]]:
    """``ticks`` raw ticks of a lockstep dolphin run recorded with a log (after the warm-up), and its task names."""
    s = open_session(load_config(None, profile="dolphin"), hal="sim", log_dir=tmp / "captured")
    fw = s.firmware
    try:
        fw.run(WARMUP_S)
        rec = s.recording.rec if s.recording is not None else None
        if rec is None:
            raise RuntimeError("the session has no recording to capture ticks from")
        cap = _Capture()
        handoff, rec.sink = rec.sink, cap  # the bench's probe, on this session only
        try:
            fw.run(ticks * fw.scheduler.tick_ns / 1e9)
        finally:
            rec.sink = handoff
        return cap.raws, [t.name for t in fw.scheduler.tasks]
    finally:
        s.close()


def run(ticks: int = 3000, repeats: int = 3) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="caudal-bench-writer-") as name:
        tmp = Path(name)
        raws, tasks = capture(ticks, tmp)
        best = float("inf")
        files = 0
        for k in range(repeats):
            root = tmp / f"w{k}"
            root.mkdir()
            sink = McapSink(root, tasks=tasks, header={"library": "caudal-bench"}, attachments={})
            take = sink.take
            t0 = time.thread_time_ns()
            for raw in raws:
                for _ in take(raw):
                    pass
            sink.close()
            best = min(best, time.thread_time_ns() - t0)
            files = (root / "run.mcap").stat().st_size
    n = max(1, len(raws))
    return {"ticks": len(raws), "repeats": repeats, "take_us_per_tick": round(best / n / 1e3, 2),
            "file_bytes_per_tick": round(files / n, 1),
            "definition": "thread CPU of McapSink.take (and close) per tick over captured lockstep dolphin ticks, "
                          "best of the repeats"}
