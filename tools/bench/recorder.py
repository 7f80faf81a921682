"""What recording and the live view add to a tick: the run log's writer thread and Foxglove clients.

Lockstep dolphin runs, interleaved round by round so that they share the machine's load:
``off`` (nothing attached), ``log`` (``--log``: the recorder's hooks hand each tick to the
writer thread), ``live`` (``--foxglove``, no client), ``live_slow`` (a client subscribed to
every channel that reads nothing: tools/bench/ws_peer.py), ``live_dead`` (that client
SIGKILLed after subscribing); and in real time at 1 kHz (the writer paced as in a real run):
``rt_off`` and ``rt_log``, where the tick is measured from the clock's return from its sleep
(the spin before each deadline excluded) to the end of the tick's last hook, with the run's
skipped ticks and lateness. In lockstep an after-tick hook added last reads the main thread's CPU
clock (``time.thread_time_ns``): the difference from one tick to the next is everything
the tick thread did (the simulated devices, the tasks, the recorder's hooks); the writer
thread's encoding and writing are on another thread's clock and are reported apart
(process CPU minus the tick thread's, per tick). The figure is the median over task-table
cycles (10 ms) of the mean per tick, as in ``tickcpu``; "added" is the median over rounds of a
variant's figure minus ``off``'s in the same round (the variants of a round run one after the
other, so a change of the host's load between rounds cancels; the pooled difference, which it
does not cancel, is ``added_pooled_us``, and the rounds' spread ``added_rounds_us``). Normalised
with the host speed (SPEC §8). Last, the writer's own work alone (``writer``: the run log's sink over
captured ticks, :mod:`tools.bench.writer_cpu`).
"""
from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from firmware_py.config import load_config
from tools.bench.dist import summarize
from tools.bench import writer_cpu
from tools.bench.lockstep import WARMUP_S, hyperperiod_ticks
from tools.runner import open_session

VARIANTS = ("off", "log", "live", "live_slow", "live_dead", "rt_off", "rt_log")
Progress = Callable[[float], None]


class _Peer:
    """A ws_peer process subscribed to the live view (slow), or killed after subscribing (dead)."""

    def __init__(self, url: str, dead: bool) -> None:
        self.p = subprocess.Popen([sys.executable, "-m", "tools.bench.ws_peer", url, "5"], stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
        line = self.p.stdout.readline() if self.p.stdout else ""
        if not line.startswith("subscribed"):
            self.close()
            raise RuntimeError(f"the bench's WebSocket client did not subscribe ({line.strip() or 'no output'})")
        if dead:
            self.p.kill()  # the socket is reset: a client that died
            self.p.wait(30)

    def close(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(30)


def _one(variant: str, seconds: float, tmp: Path, k: int, progress: Progress | None) -> dict[str, Any]:
    from tools.runlog.live import Address

    cfg = load_config(None, profile="dolphin")
    live = Address("127.0.0.1", 0) if variant.startswith("live") else None
    realtime = variant.startswith("rt_")
    log_dir = tmp / f"{variant}-{k}" if variant in ("log", "rt_log") else None
    session = open_session(cfg, hal="sim", realtime=realtime, log_dir=log_dir, live=live)
    fw = session.firmware
    peer = None
    woke = [0]
    if realtime:  # the tick starts when the clock returns from its sleep and spin
        clock = fw.ports.clock
        sleep = clock.sleep_until_ns

        def sleep_until_ns(deadline_ns: int) -> None:
            sleep(deadline_ns)
            woke[0] = time.thread_time_ns()

        clock.sleep_until_ns = sleep_until_ns  # type: ignore[method-assign]  # the bench's probe, on this session only
    try:
        fw.run(WARMUP_S)  # the live view's channels exist once the first ticks were published
        if variant in ("live_slow", "live_dead") and session.live is not None:
            peer = _Peer(session.live.address.url, dead=variant == "live_dead")
        tt = time.thread_time_ns
        prev: list[int | None] = [None]
        per_tick: dict[int, float] = {}

        def after(tick: int, now_ns: int) -> None:
            t = tt()
            if realtime:
                per_tick[tick] = (t - woke[0]) / 1e3
            elif prev[0] is not None:
                per_tick[tick] = (t - prev[0]) / 1e3
            prev[0] = t

        fw.scheduler.add_after_tick(after)
        c0, t0, w0 = time.process_time(), time.thread_time(), time.perf_counter()
        skipped0 = fw.scheduler.skipped_ticks
        fw.run(seconds, on_progress=progress)
        cpu, thread, wall = time.process_time() - c0, time.thread_time() - t0, time.perf_counter() - w0
        summary = fw.summary()
        skipped = fw.scheduler.skipped_ticks - skipped0
        dropped = 0
        for part in (session.recording, session.live):
            if part is not None:
                dropped += part.handoff.dropped
        periods = [round(t.period_s * fw.scheduler.base_tick_hz) for t in fw.scheduler.tasks]
    finally:
        if peer is not None:
            peer.close()
        session.close()
    hyper = hyperperiod_ticks(periods)
    frames: dict[int, list[float]] = {}
    for tick, us in per_tick.items():
        frames.setdefault(tick // hyper, []).append(us)
    means = [sum(v) / hyper for v in frames.values() if len(v) == hyper]
    n = max(1, len(per_tick))
    return {"per_tick": list(per_tick.values()), "means": means, "other_threads_us_per_tick": (cpu - thread) / n * 1e6,
            "wall_us_per_tick": wall / n * 1e6, "dropped": dropped, "skipped": skipped, "ticks": n,
            "late_p99_us": summary.get("tick_late_us_p99"), "overruns": sum(t["overruns"] for t in summary["tasks"].values())}


def run(seconds: float, rounds: int, progress: Callable[[str, float], Progress | None] | None = None) -> dict[str, Any]:
    """Each variant for ``rounds`` x ``seconds`` of simulated time; the tick thread's CPU per tick and what it adds."""
    acc: dict[str, dict[str, list[float]]] = {v: {"per_tick": [], "means": [], "other": [], "wall": [], "late": [],
                                                  "rounds": []} for v in VARIANTS}
    dropped = dict.fromkeys(VARIANTS, 0)
    skipped = dict.fromkeys(VARIANTS, 0)
    ticks = dict.fromkeys(VARIANTS, 0)
    overruns = dict.fromkeys(VARIANTS, 0)
    with tempfile.TemporaryDirectory(prefix="caudal-bench-rec-") as tmp:
        for k in range(rounds):
            for v in VARIANTS:
                p = progress(f"recorder {v} round {k + 1}/{rounds}", seconds) if progress else None
                r = _one(v, seconds, Path(tmp), k, p)
                acc[v]["per_tick"] += r["per_tick"]
                acc[v]["means"] += r["means"]
                acc[v]["rounds"].append(statistics.median(r["means"]) if r["means"] else float("nan"))
                acc[v]["other"].append(r["other_threads_us_per_tick"])
                acc[v]["wall"].append(r["wall_us_per_tick"])
                dropped[v] += r["dropped"]
                skipped[v] += r["skipped"]
                ticks[v] += r["ticks"]
                overruns[v] += r["overruns"]
                if r["late_p99_us"] is not None:
                    acc[v]["late"].append(r["late_p99_us"])
    out: dict[str, Any] = {"seconds_per_round": seconds, "rounds": rounds, "variants": {}}
    for v in VARIANTS:
        a = acc[v]
        ref = acc["rt_off" if v.startswith("rt_") else "off"]
        base = statistics.median(ref["means"]) if ref["means"] else None
        base_tick = statistics.median(ref["per_tick"]) if ref["per_tick"] else None
        cycle = statistics.median(a["means"]) if a["means"] else None
        tick_p50 = statistics.median(a["per_tick"]) if a["per_tick"] else None
        paired = [x - y for x, y in zip(a["rounds"], ref["rounds"])]
        out["variants"][v] = {
            "tick_thread_us": round(cycle, 2) if cycle is not None else None,
            "added_us": round(statistics.median(paired), 2) if paired else None,
            "added_rounds_us": [round(x, 2) for x in paired],
            "added_pooled_us": round(cycle - base, 2) if cycle is not None and base is not None else None,
            "per_tick": summarize(a["per_tick"]),
            "added_per_tick_p50_us": round(tick_p50 - base_tick, 2) if tick_p50 is not None and base_tick is not None else None,
            "other_threads_us_per_tick": round(statistics.median(a["other"]), 2),
            "wall_us_per_tick": round(statistics.median(a["wall"]), 2),
            "dropped_records": dropped[v],
            "ticks": ticks[v], "skipped_ticks": skipped[v], "task_overruns": overruns[v],
            "tick_late_us_p99_max": max(a["late"]) if a["late"] else None,
        }
    if progress:
        progress("recorder: the writer's own CPU per tick", 3.0)
    out["writer"] = writer_cpu.run()  # the sink's work alone, over captured ticks: no pacing, no tick beside it
    out["definition"] = ("tick thread CPU per 1 ms tick (devices + tasks + hooks), mean over each 10 ms task-table "
                         "cycle, median over cycles; added = the median over rounds of the variant minus 'off' in the "
                         "same round (rt_*: minus 'rt_off', the tick from the clock's return to its last hook); the "
                         "writer thread and the Foxglove server's threads are in other_threads_us_per_tick")
    return out
