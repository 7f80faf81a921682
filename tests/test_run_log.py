"""caudal run --log DIR: what a run log holds, that other tools read it, and that a kill loses nothing."""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from firmware_py.config import load_config
from sim_hal.serial_pipe import memory_pair
from procs import Proc
from tools.cli import main as cli_main
from tools.runlog.encode import canonical, dumps, encode_value
from tools.runlog.layout import RunLogError
from tools.runlog.reader import RunLog
from tools.runlog.taps import CableTap
from tools.runner import open_session

from conftest import caudal_cmd


def _run_log(tmp_path: Path, name: str = "log", duration: str = "0.3", *extra: str) -> tuple[Path, dict]:
    d = tmp_path / name
    out = subprocess.run([*caudal_cmd(), "run", "--duration", duration, "--log", str(d), "--json",
                          "--no-progress", *extra], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return d, json.loads(out.stdout)


@pytest.fixture(scope="module")
def dolphin_log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    return _run_log(tmp_path_factory.mktemp("runlog"))


def test_log_has_the_manifest_config_and_every_tick(dolphin_log):
    d, summary = dolphin_log
    m = json.loads((d / "manifest.json").read_text())
    assert m["complete"] is True and m["profile"] == "dolphin" and m["hal"] == "sim"
    assert m["seed"] == 1 and m["lockstep"] is True and m["replayable"] is True
    assert {"python", "caudal", "python-can", "numpy"} <= set(m["versions"])
    assert m["ticks"] == summary["ticks"] == summary["log"]["ticks"]
    assert "motor" in {t["name"] for t in m["tasks"]}
    assert (d / "config.toml").read_text().strip(), "the effective configuration is written"
    assert load_config(d / "config.toml").robot.profile == "dolphin"
    ticks = [t for t in RunLog(d).ticks() if t["k"] is not None]
    assert [t["k"] for t in ticks] == list(range(summary["ticks"]))
    assert ticks[-1].get("life") == "stopping" or any(t.get("life") == "stopping" for t in ticks)


def test_can_log_is_python_can_readable_with_both_directions(dolphin_log):
    d, summary = dolphin_log
    frames = list(can.LogReader(str(d / "can.log")))
    assert len(frames) == summary["log"]["can_frames"] > 0
    tx = [f for f in frames if not f.is_rx]
    rx = [f for f in frames if f.is_rx]
    assert tx and rx, "the firmware's requests (T) and the motor's replies (R) are both there"
    _replies_follow_requests(frames)
    motor_id = 1
    assert all(f.arbitration_id & 0xF == motor_id for f in frames)  # id = command << 4 | motor id
    assert {f.channel for f in frames} == {"motor"}
    # the first frame of the run is a request the firmware sent, its reply comes one tick later
    assert not frames[0].is_rx
    m = json.loads((d / "manifest.json").read_text())
    assert frames[0].timestamp == pytest.approx(m["can_log_epoch_s"], abs=1e-6)


def test_can_log_converts_with_python_can_and_can_utils(dolphin_log, tmp_path):
    d, summary = dolphin_log
    blf = tmp_path / "run.blf"
    subprocess.run([sys.executable, "-m", "can.logconvert", str(d / "can.log"), str(blf)], check=True, timeout=60)
    assert sum(1 for _ in can.LogReader(str(blf))) == summary["log"]["can_frames"]
    log2asc = shutil.which("log2asc")
    if log2asc is None:
        pytest.skip("can-utils' log2asc is not installed (apt-get install can-utils)")
    asc = tmp_path / "run.asc"
    subprocess.run([log2asc, "-I", str(d / "can.log"), "-O", str(asc), "motor"], check=True, timeout=60)
    lines = [ln for ln in asc.read_text().splitlines() if " Rx " in ln or " Tx " in ln]
    assert len(lines) == summary["log"]["can_frames"]
    assert asc.read_text().count("base hex") == 1  # one header: the times are epoch seconds as can-utils want


def test_ticks_hold_every_topic_publication_with_its_value():
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        s = open_session(load_config(), log_dir=Path(tmp) / "log")
        try:
            s.firmware.run(0.2)
            snapshot = s.firmware.topics.snapshot()
        finally:
            s.close()
        last: dict[str, list] = {}
        for t in RunLog(Path(tmp) / "log").ticks():
            for name, seq, t_ns, value in t.get("pub", ()):
                last[name] = [seq, t_ns, value]
        assert set(last) == set(snapshot)
        for name, sample in snapshot.items():
            assert last[name] == json.loads(dumps([sample.seq, sample.t_ns, encode_value(sample.value)])), name


def test_two_runs_write_the_same_ticks(tmp_path):
    a, _ = _run_log(tmp_path, "a")
    b, _ = _run_log(tmp_path, "b")
    ra, rb = [canonical(t) for t in RunLog(a).ticks()], [canonical(t) for t in RunLog(b).ticks()]
    assert ra == rb and len(ra) > 100
    strip = lambda p: [ln.split(" ", 1)[1] for ln in p.read_text().splitlines()]  # noqa: E731 - drop the times
    assert strip(a / "can.log") == strip(b / "can.log")


def test_refuses_a_directory_that_is_not_empty(tmp_path):
    d = tmp_path / "used"
    d.mkdir()
    (d / "something").write_text("x")
    out = subprocess.run([*caudal_cmd(), "run", "--duration", "0.01", "--log", str(d), "--no-progress"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "already holds files" in out.stderr and "new directory" in out.stderr
    assert (d / "something").read_text() == "x"


def _start_forever(d: Path) -> Proc:
    return Proc([*caudal_cmd(), "run", "--duration", "0", "--log", str(d), "--no-progress", "--json"])


def _readable_ticks(d: Path) -> int:
    """Ticks a reader gets from the log as it is now (while it is being written: up to the last flushed chunk)."""
    if not (d / "run.mcap").exists():
        return 0
    try:
        return sum(1 for _ in RunLog(d).records())
    except RunLogError:
        return 0  # not started yet: no manifest


def _wait_for_ticks(d: Path, n: int, proc: Proc) -> None:
    """Until a reader gets ``n`` ticks from the log being written (its flushed chunks: the file is what it says)."""
    proc.wait_until(lambda: _readable_ticks(d) >= n, f"{n} readable ticks in {d}", every_s=0.2)


@pytest.mark.live
def test_sigkill_loses_nothing_already_flushed(tmp_path):
    d = tmp_path / "killed"
    with _start_forever(d) as proc:
        _wait_for_ticks(d, 300, proc)
        complete_before = _readable_ticks(d)  # read while it is written: what was flushed is there
        proc.send_signal(signal.SIGKILL)
        proc.finish()
    log = RunLog(d)
    assert log.manifest["complete"] is False
    recs = list(log.records())  # every complete tick with its frames and bytes: no damage
    assert len(recs) >= complete_before >= 300
    assert [r.tick for r in recs] == list(range(len(recs)))
    # the CAN frames in the MCAP are the candump log's, in order, as far as both reached before the kill (each
    # file loses only what it had not flushed, and the two are flushed independently)
    mcap_frames = [(f.arbitration_id, bytes(f.data)) for r in recs for f in r.frames]
    candump = [(f.arbitration_id, bytes(f.data)) for f in can.LogReader(str(d / "can.log"))]
    n = min(len(mcap_frames), len(candump))
    assert n > 0 and mcap_frames[:n] == candump[:n]


@pytest.mark.live
def test_sigterm_stops_safely_and_completes_the_log(tmp_path):
    d = tmp_path / "termed"
    with _start_forever(d) as proc:
        _wait_for_ticks(d, 300, proc)
        rc, out, err = proc.stop(signal.SIGTERM)
    assert rc == 128 + signal.SIGTERM, err
    summary = json.loads(out)
    m = json.loads((d / "manifest.json").read_text())
    assert m["complete"] is True and m["stop_signal"] == "SIGTERM" and m["stop"]["reason"] == "SIGTERM"
    assert m["ticks"] == summary["ticks"]
    assert not RunLog(d).truncated


def test_cable_tap_records_what_each_end_delivered():
    device, host = memory_pair("imu")
    tap = CableTap("imu", host)
    device.write(b"\x55\x53abc")
    host.write(b"\xff\xaa\x69")
    assert host.read(host.in_waiting) == b"\x55\x53abc"
    assert device.read(device.in_waiting) == b"\xff\xaa\x69"
    assert tap.take_rx() == b"\x55\x53abc" and tap.take_tx() == b"\xff\xaa\x69"
    host.unplug()
    device.write(b"lost")  # an unplugged cable delivers nothing, so nothing is recorded
    assert tap.take_rx() == b""
    tap.close()
    assert device.peer is host and host.peer is device


def test_reader_refuses_what_is_not_a_run_log(tmp_path):
    with pytest.raises(RunLogError, match="not a run log"):
        RunLog(tmp_path)


def test_log_option_in_process(tmp_path, capsys):
    d = tmp_path / "inproc"
    assert cli_main(["run", "--duration", "0.05", "--log", str(d), "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["log"]["dir"] == str(d) and out["log"]["replayable"] is True


def test_a_failing_disk_ends_the_recording_not_the_run(tmp_path, monkeypatch):
    s = open_session(load_config(), log_dir=tmp_path / "full")
    rec = s.recording
    calls = {"n": 0}
    real = rec.sink.take

    def take(r):  # the disk fills up at the 50th tick (in the writer thread)
        calls["n"] += 1
        if calls["n"] >= 50:
            raise OSError(28, "No space left on device")
        return real(r)

    monkeypatch.setattr(rec.sink, "take", take)
    try:
        s.firmware.run(0.2)
        deadline = time.monotonic() + 120
        while calls["n"] < 50:  # a busy machine's writer thread may lag the lockstep ticks: run on until it failed
            assert time.monotonic() < deadline, f"the writer took {calls['n']} records in 120 s"
            s.firmware.run(0.01)
        s.firmware.run(0.01)  # and a tick after it, which reports what the writer found
        stop = s.firmware.safe_stop("end of test")
    finally:
        s.close()
    assert s.firmware.scheduler.tick >= 200 and stop["all_safe"]
    m = json.loads((tmp_path / "full" / "manifest.json").read_text())
    assert "No space left on device" in m["recording_failed"] and m["replayable"] is False
    assert sum(1 for _ in RunLog(tmp_path / "full").ticks()) == 49
    fault = next(f for f in s.firmware.supervisor.faults if f.name == "run-log-failed")
    assert fault.action == "log" and "No space left on device" in fault.detail
    host = s.firmware.ports.serial("imu_peduncle")
    assert type(host.peer).__name__ == "MemorySerial"  # the Y-cable was taken out when recording stopped


def test_topic_values_encode_exactly_and_stably():
    import dataclasses
    import enum
    import math

    import numpy as np

    from tools.runlog.encode import first_difference, flatten

    class Mode(enum.Enum):
        OFF = "off"

    @dataclasses.dataclass(frozen=True, slots=True)
    class Inner:
        x_mm: float
        pts: tuple

    @dataclasses.dataclass(frozen=True, slots=True)
    class Value:
        a_deg: float
        nan: float
        neg0: float
        mode: Mode
        inner: Inner
        n: np.float64
        none: None

    v = Value(0.1 + 0.2, math.nan, -0.0, Mode.OFF, Inner(1e-300, ((1.0, 2.0),)), np.float64(1 / 3), None)
    enc = encode_value(v)
    assert enc == {"a_deg": 0.30000000000000004, "nan": enc["nan"], "neg0": -0.0, "mode": "off",
                   "inner": {"x_mm": 1e-300, "pts": [[1.0, 2.0]]}, "n": 1 / 3, "none": None}
    back = json.loads(dumps(enc))
    assert first_difference(enc, back) is None  # NaN and -0.0 survive, every float to the bit
    assert math.copysign(1.0, back["neg0"]) == -1.0 and back["a_deg"] == 0.1 + 0.2
    assert dumps(enc) == dumps(encode_value(v))
    assert first_difference(back, {**back, "neg0": 0.0}) == ("neg0", -0.0, 0.0)
    flat = flatten(back)
    assert flat["inner.pts.0.1"] == 2.0 and "mode" not in flat
    assert encode_value(object())["__repr__"].startswith("<object")


def test_a_writer_that_cannot_keep_up_drops_whole_records_never_the_tick(tmp_path, monkeypatch):
    import threading

    s = open_session(load_config(), log_dir=tmp_path / "slow")
    rec = s.recording
    stuck = threading.Event()
    real = rec.sink.take

    def take(r):  # the disk stalls: the writer thread waits here, the queue behind it fills
        stuck.wait(60)
        return real(r)

    monkeypatch.setattr(rec.sink, "take", take)
    try:
        s.firmware.run(3.0)  # 3000 ticks against a queue of 2000
        summary = rec.summary()
        ticks = s.firmware.scheduler.tick
    finally:
        stuck.set()
        s.close()
    assert ticks >= 3000  # every tick ran: none waited for the writer
    assert summary["dropped"] >= 900 and not summary["replayable"]
    over = [f for f in s.firmware.supervisor.faults if f.name == "log-overflow"]
    assert over and over[0].action == "log" and "dropped" in over[0].detail
    m = json.loads((tmp_path / "slow" / "manifest.json").read_text())
    assert m["dropped_records"] == summary["dropped"] and "dropped" in m["not_replayable_because"]
    kept = sum(1 for _ in RunLog(tmp_path / "slow").records())
    assert kept + summary["dropped"] >= ticks  # what was not dropped was written, whole


def test_a_logged_run_never_collects_garbage_inside_its_ticks(tmp_path):
    """The records waiting for the writer outlive their tick, so with a log the interpreter's automatic collections
    came inside the tick that crossed the threshold (dozens in two seconds of lockstep); the writer collects instead."""
    import gc
    import threading

    s = open_session(load_config(None, profile="dolphin"), hal="sim", realtime=False, log_dir=tmp_path / "log")
    tick_thread = threading.get_ident()
    inside: list[int] = []

    def cb(phase: str, info: dict) -> None:
        if phase == "start" and threading.get_ident() == tick_thread:
            inside.append(info["generation"])

    gc.callbacks.append(cb)
    try:
        s.firmware.run(2.0)
        s.recording.settle()
    finally:
        gc.callbacks.remove(cb)
        s.close()
    assert inside == []
    assert RunLog(tmp_path / "log").manifest["ticks"] >= 2000


@pytest.mark.live
def test_a_named_python_can_channel_in_real_time_is_recorded_with_both_directions(tmp_path):
    """A channel named for sharing is python-can's virtual bus, not the simulator's wire: its sniffer tells the
    directions by the tick's phase (drained before the devices step, after, and after the tasks). Every reply the
    log marks R follows a request marked T with the same identifier (id = command << 4 | motor id)."""
    import os

    s = open_session(load_config(None, profile="dolphin"), hal="sim", realtime=True,
                     can_channel=f"caudal-test-{os.getpid()}", log_dir=tmp_path / "log")
    try:
        assert [src.phased for src in s.recording.rec.can_sources] == [True]
        s.firmware.run(0.3)
    finally:
        s.close()
    frames = list(can.LogReader(str(tmp_path / "log" / "can.log")))
    assert frames and not frames[0].is_rx
    assert any(f.is_rx for f in frames) and any(not f.is_rx for f in frames)
    _replies_follow_requests(frames)


def _replies_follow_requests(frames: list[can.Message]) -> None:
    """Every frame marked R (the motor's reply) has a request marked T with its identifier before it."""
    from collections import Counter

    asked: Counter[int] = Counter()
    for f in frames:
        if f.is_rx:
            assert asked[f.arbitration_id] > 0, f"a reply {f} the log has before its request"
            asked[f.arbitration_id] -= 1
        else:
            asked[f.arbitration_id] += 1


def test_a_recording_that_fails_to_start_leaves_no_writer_and_the_collector_as_it_was(tmp_path, monkeypatch):
    import gc
    import threading

    from tools.runlog import attach

    def broken(*a, **k):
        raise RuntimeError("a bug in the sink")

    monkeypatch.setattr(attach, "McapSink", broken)
    before = gc.isenabled()
    with pytest.raises(RuntimeError, match="a bug in the sink"):
        open_session(load_config(None, profile="dolphin"), hal="sim", realtime=False, log_dir=tmp_path / "log")
    assert gc.isenabled() == before
    assert not [t for t in threading.enumerate() if t.name == "runlog-writer"]
