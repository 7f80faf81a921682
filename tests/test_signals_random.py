"""Every catchable terminating signal, at random moments of a real-time ``caudal run --log DIR``.

Generated trials (a seeded random draw, printed with each failure so that one can
be re-run): a signal from :data:`firmware_py.stop_signals.STOP_SIGNALS` sent

* during start-up, at a random moment between caudal's entry point (it catches the
  stop signals from its first line; the test sees that in ``/proc/PID/status``) and
  the run's first tick: imports, the configuration, opening the ports; or
* while it runs, a random moment after the line that says it runs, or
* twice: a second signal (any of them) a random moment after the first, so that it
  lands in the safe stop the first one started.

Whatever the moment, the run ends with ``128 + n`` (n the first signal) and no
traceback. If its ports were open (it printed its JSON summary), every actuator was
confirmed safe, the summary names the signal, and the CAN log ends with the
firmware's motor off (request and the motor's reply) after its last motion command.
If not, it says it was stopped with nothing left running, and left no log. Trials
run two at a time, to be quick; they must hold on a busy machine all the same (the
moments are drawn from the start-up this machine shows today, not from a fixed
number).
"""
from __future__ import annotations

import json
import random
import re
import shutil
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import caudal_cmd
from firmware_py.stop_signals import STOP_SIGNALS, signal_name
from procs import RUN_READY, Proc, without_fifo

pytestmark = [pytest.mark.live, pytest.mark.timeout(1200)]

TRIALS = 51  # 17 of each kind
SEED = 20240611
MOTION = {0x51, 0x52, 0x53, 0x54, 0x55, 0x56}
OFF_ID = (0x50 << 4) | 1
FRAME = re.compile(r"^\((?P<t>[\d.]+)\) \S+ (?P<id>[0-9A-F]{3})#(?P<data>[0-9A-F]*)(?: (?P<dir>[TR]))?$")


@dataclass(frozen=True)
class Trial:
    k: int
    mode: str  # "startup", "running" or "twice"
    sig: int
    delay_s: float  # after the line that says it runs; for "startup", a fraction of the start-up
    sig2: int | None = None
    delay2_s: float = 0.0

    def __str__(self) -> str:
        two = f", then {signal_name(self.sig2)} {self.delay2_s * 1e3:.0f} ms later" if self.sig2 else ""
        at = f"{self.delay_s:.0%} into" if self.mode == "startup" else f"{self.delay_s * 1e3:.0f} ms after"
        return f"trial {self.k} (seed {SEED}): {signal_name(self.sig)} {at} start-up{two}"


def _startup_s() -> float:
    """caudal's entry point to the first tick on this machine, now: the quickest of three real-time runs, each
    stopped at once. One run alone can take several times the usual (a cold cache, a burst of load), and then
    every "start-up" moment drawn from it fell after the ports were open (seen in a run under load: 0 of 17)."""
    return min(_one_startup_s() for _ in range(3))


def _one_startup_s() -> float:
    with Proc([*without_fifo(), *caudal_cmd(), "run", "--realtime", "--duration", "0", "--json", "--no-progress"]) as p:
        entry = p.wait_handler()
        p.wait_for(RUN_READY)
        took = time.monotonic() - p.t_start - entry
        p.stop(signal.SIGTERM)
    return took


def _plan() -> list[Trial]:
    rng = random.Random(SEED)
    trials = []
    for k in range(TRIALS):
        sig = rng.choice(STOP_SIGNALS)
        mode = ("startup", "running", "twice")[k % 3]
        if mode == "startup":
            trials.append(Trial(k, mode, sig, rng.uniform(0.0, 1.0)))
        elif mode == "running":
            trials.append(Trial(k, mode, sig, rng.uniform(0.0, 0.5)))
        else:
            trials.append(Trial(k, mode, sig, rng.uniform(0.0, 0.3), rng.choice(STOP_SIGNALS), rng.uniform(0.0, 0.05)))
    return trials


def _can_log(path: Path) -> list[tuple[int, int, str]]:
    """(arbitration id, data length, direction) of every frame of the run's candump log."""
    out = []
    for line in path.read_text().splitlines():
        m = FRAME.match(line.strip())
        assert m, f"{path}: not a candump line: {line!r}"
        out.append((int(m["id"], 16), len(m["data"]) // 2, m["dir"] or ""))
    return out


def _run_trial(t: Trial, d: Path, startup_s: float) -> str:
    """Run one trial; '' when it held, else what went wrong."""
    log_dir = d / "log"
    p = Proc([*without_fifo(), *caudal_cmd(), "run", "--realtime", "--duration", "0", "--json", "--no-progress",
              "--log", str(log_dir)])
    with p:
        if t.mode == "startup":
            p.wait_handler()
            time.sleep(t.delay_s * startup_s)  # the moment is the trial's input, not a wait for readiness
        else:
            p.wait_for(RUN_READY)
            time.sleep(t.delay_s)
        p.send_signal(t.sig)
        if t.sig2 is not None:
            time.sleep(t.delay2_s)
            if p.poll() is None:
                p.send_signal(t.sig2)
        rc, out, err = p.finish()
    problems = []
    first, second = t.sig, t.sig2
    swapped = second is not None and second != first and rc == 128 + second
    if swapped:  # both were pending at once and the second sent was handled first: the other must be counted
        first, second = second, first
    if "Traceback" in err:
        problems.append("a traceback")
    if rc != 128 + first:
        problems.append(f"exit {rc}, not {128 + first}")
    summary = json.loads(out) if out.strip().startswith("{") and '"ticks"' in out else None
    if summary is None:
        if t.mode != "startup":
            problems.append("no run summary, though the run had said it was running")
        if f"stopped by {signal_name(first)}" not in err:
            problems.append("no word of the signal on stderr")
        if log_dir.exists() and any(log_dir.iterdir()):
            problems.append(f"a log in {log_dir} but no summary")
    else:
        stop = summary["stop"]
        if summary["stop_signal"] != signal_name(first) or stop["reason"] != signal_name(first):
            problems.append(f"stop_signal {summary['stop_signal']}, reason {stop['reason']}")
        if stop["all_safe"] is not True:
            problems.append(f"not all safe: {stop}")
        unsafe = {n: s for n, s in summary["actuators"].items() if s.get("safe", s.get("off")) is not True}
        if unsafe:
            problems.append(f"actuators not safe: {unsafe}")
        if summary["actuators"]["motor"]["off_confirmed"] is not True:
            problems.append("motor off not confirmed")
        if second is not None and summary["later_signals"] not in ([signal_name(second)],) + (() if swapped else ([],)):
            problems.append(f"later_signals {summary['later_signals']}")
        frames = _can_log(log_dir / "can.log")
        # the firmware's own frames are marked T (sent), the motor's R (received)
        last_motion = max((i for i, (fid, _, way) in enumerate(frames) if fid >> 4 in MOTION and way == "T"), default=-1)
        after = frames[last_motion + 1:]
        if (OFF_ID, 0, "T") not in after or (OFF_ID, 8, "R") not in after:
            problems.append(f"no motor off (request and reply) after the last motion command in the CAN log: {after[-6:]}")
    return "; ".join(problems) + (f"\n  stderr: {err[-1500:]}" if problems else "")


def test_every_stop_signal_at_random_moments_ends_safe(tmp_path: Path) -> None:
    startup = _startup_s()
    trials = _plan()
    failures: list[str] = []
    phases = {"startup": 0, "open": 0}
    lock = threading.Lock()
    queue = list(trials)

    def worker() -> None:
        while True:
            with lock:
                if not queue:
                    return
                t = queue.pop(0)
            d = tmp_path / f"t{t.k}"
            d.mkdir()
            try:
                why = _run_trial(t, d, startup)
            except Exception as exc:  # noqa: BLE001 - one trial's error is reported with the others
                why = f"{type(exc).__name__}: {exc}"
            with lock:
                if why:
                    failures.append(f"{t}: {why}")
                phases["open" if (d / "log").exists() else "startup"] += 1
            shutil.rmtree(d, ignore_errors=True)

    t0 = time.monotonic()
    pair = [threading.Thread(target=worker) for _ in range(2)]
    for th in pair:
        th.start()
    for th in pair:
        th.join()
    took = time.monotonic() - t0
    print(f"{len(trials)} trials in {took:.0f} s (start-up here {startup:.2f} s): "
          f"{phases['startup']} stopped during start-up, {phases['open']} with their ports open")
    assert not failures, f"{len(failures)} of {len(trials)} trials failed:\n" + "\n".join(failures)
    assert phases["startup"] >= 1 and phases["open"] >= TRIALS // 2, phases  # both kinds of moment were hit
