"""Recording a session (``tools.runner.Session``) into a run log directory.

:class:`RunRecording` finds the ports the firmware opened, puts a tap on each
that can be tapped (see :mod:`tools.runlog.taps`), writes the manifest and the
configuration, and hooks a :class:`~tools.runlog.recorder.Recorder` into the
scheduler: the inputs are read after the world stepped, the outputs and the
tick's CAN frames after the tasks (a python-can sniffer whose direction comes
from the phase is also drained first thing in the world's step, before any
device sends). The tick only hands references to a bounded queue
(:class:`~tools.runlog.handoff.Handoff`); the writer thread encodes and writes
the MCAP file (:class:`~tools.runlog.mcap_sink.McapSink`). A full queue or a failed
writer is a fault (``log-overflow``, ``run-log-failed``, action ``log``), reported
from the tick; the run goes on. ``tools.runner.open_session(..., log_dir=DIR)`` makes it
and closes it: :meth:`RunRecording.close` before the firmware closes (the outcome),
:meth:`RunRecording.finish` after (the frames the firmware sent while closing).
"""
from __future__ import annotations

import json
import logging
import shutil
import time
from collections.abc import Callable
from datetime import datetime, UTC
from pathlib import Path
from typing import Any

from firmware_py.config import dump_config
from firmware_py.config.schema import to_table
from sim_hal.plant_config import load_plant_config
from tools.runlog.files import prepare_dir
from tools.runlog.handoff import SETTLE_S, Handoff, pace_for
from tools.runlog.layout import (CONFIG, FORMAT, FORMAT_VERSION, MANIFEST, RunLogError, command_line, versions,
                                 write_manifest)
from tools.runlog.mcap_sink import McapSink
from tools.runlog.recorder import Recorder
from tools.runlog.sources import can_sources as find_can_sources, datagram_notes, pwm_adc, serial_taps

log = logging.getLogger(__name__)


class _GapDrain:
    """A pseudo-device stepped first in the world: collects what the firmware sent between ticks."""

    name = "runlog-gap"

    def __init__(self, gap: Callable[[int], None]) -> None:
        self.gap = gap

    def step(self, now_ns: int) -> None:
        self.gap(now_ns)

    def close(self) -> None:
        pass


class RunRecording:
    """A recording of one session: ``summary()`` and ``close()`` for ``caudal run``."""

    def __init__(self, session: Any, root: Path, timing: bool = True, fsync: bool = False,
                 queue_ticks: int = 2000) -> None:
        existed = root.is_dir()
        prepare_dir(root)
        self.root = root
        self.session = session
        fw = session.firmware
        self.fw = fw
        self.notes: dict[str, dict[str, Any]] = {}
        self.failed: str | None = None
        self.manifest_error: str | None = None
        can_sources = find_can_sources(session, self.notes)
        taps = serial_taps(session, self.notes)
        pwm, adc = pwm_adc(session, self.notes)
        datagram_notes(session, self.notes)
        tasks = [t.name for t in fw.scheduler.tasks]
        # in real time the writer works in the idle half of each tick period (tools/runlog/handoff.py)
        pace = pace_for(fw)
        self.handoff = Handoff([], capacity=queue_ticks, pace=pace, wait_when_full=True,  # lockstep: no gaps
                               report=self._report)
        self.sink: McapSink | None = None
        try:  # a full disk (or a directory that stops being writable) at start: a clear refusal
            self.can_epoch_s = int(time.time())
            self.rec = Recorder(fw, self.handoff, can_sources=can_sources, serial_taps=taps, pwm=pwm, adc=adc,
                                timing=timing, can_epoch_s=self.can_epoch_s, on_error=self._hook_failed)
            self._w0 = time.perf_counter()
            self.manifest = self._manifest()
            config_text = dump_config(fw.config)
            (root / CONFIG).write_text(config_text, encoding="utf-8")
            write_manifest(root, self.manifest)
            self.sink = McapSink(root, tasks=tasks, fsync=fsync, header=_as_strings(self.manifest),
                                 attachments={MANIFEST: ("application/json", (root / MANIFEST).read_bytes()),
                                              CONFIG: ("application/toml", config_text.encode())})
        except OSError as exc:
            self.handoff.close()
            for part in [*taps, *can_sources]:
                part.close()  # the cables and the bus as they were
            _remove_made(root, existed)
            raise RunLogError(f"--log {root}: the run log cannot be written ({exc.strerror or exc}); free some space "
                              "or give a directory on another disk") from exc
        except BaseException:  # anything else (a bug, a stop signal): nothing left running, the cables as they were
            self.handoff.close()  # its thread, and the garbage collector as it was
            for part in [*taps, *can_sources]:
                part.close()
            raise
        self.handoff.consumers.append(self.sink)
        self._hook()
        self._closed = False
        self._finished = False

    def _manifest(self) -> dict[str, Any]:
        fw, s = self.fw, self.session
        plant = load_plant_config(fw.config.plant)
        inputs_ok = all(v["recorded"] for k, v in self.notes.items() if k.split(".")[0] in ("can", "serial", "adc", "datagram"))
        lockstep = s.world is not None and not s.realtime
        why = None if lockstep and inputs_ok else (
            "recorded in real time: the inputs' timing is not the firmware's" if not lockstep
            else "not every input port could be recorded (see ports)")
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "created_unix_s": time.time(),
            "command": command_line(),
            "profile": fw.profile, "hal": s.hal, "realtime": bool(s.realtime), "lockstep": lockstep,
            "seed": plant.seed,
            "can_log_epoch_s": self.can_epoch_s,
            "base_tick_hz": fw.scheduler.base_tick_hz, "tick_ns": fw.scheduler.tick_ns,
            "first_tick": fw.scheduler.tick, "clock_ns_at_start": fw.ports.clock.now_ns(),
            "replayable": why is None, "not_replayable_because": why,
            "versions": versions(),
            "tasks": [{"name": t.name, "period_ms": t.period_s * 1e3, "priority": t.priority,
                       "budget_us": t.budget_us} for t in fw.scheduler.tasks],
            "ports": self.notes,
            "pwm_initial": self.rec.initial_pwm,
            "can_channel_info": {n: str(getattr(fw.ports.can(n), "channel_info", n))
                                 for k, n in fw.ports.opened() if k == "can"},
            "serial_baud": {t.port: int(t.host.baudrate) for t in self.rec.serial_taps},
            "config": to_table(fw.config),
            "plant_effective": to_table(plant),
            "complete": False,
        }

    def _stop(self, why: str) -> None:
        """The recording ends here (the run goes on): what the log keeps is said once, as a fault."""
        self.failed = why
        self.rec.closed = True  # the tick hands nothing more; the taps are released after the run
        where = f"at tick {self.fw.scheduler.tick}"
        if self.handoff.failures and self.sink is not None:  # the writer itself failed: it lags the tick
            where = f"at the log's tick {self.sink.records} (the firmware at tick {self.fw.scheduler.tick})"
        self.fw.supervisor.report(
            "run-log-failed", f"the recording stopped {where} ({why}); {self.root} keeps the first "
            f"{self.ticks_kept()} ticks whole (a tick cut short is dropped by readers); free some space or record to "
            "another disk; the run goes on", "log", source="runlog")

    def ticks_kept(self) -> int:
        """The ticks the log holds: every tick handed over, unless the writer failed (then those in its file whole)."""
        if self.handoff.failures and self.sink is not None:
            return self.sink.kept_records
        return self.rec.ticks

    def _report(self, name: str, detail: str, action: str) -> None:
        if name == "run-log-failed":
            if self.failed is None:
                self._stop(detail)
            return
        self.fw.supervisor.report(name, detail, action, source="runlog")  # type: ignore[arg-type]  # "log" is an Action

    def _hook_failed(self, exc: Exception) -> None:
        """The recorder's per-tick calls failed: the first failure ends the recording, not the run (a bug there must
        not stop a safe stop)."""
        if self.failed is None:
            self._stop(f"{type(exc).__name__}: {exc}")

    def settle(self) -> None:
        """Once the firmware has stopped: let the writer take what is queued, and report what it found (a full disk)
        as the run's own fault, so that the run's summary has it."""
        if not self.handoff.settle():
            log.warning("run log: the writer still has %d ticks queued %.0f s after the run's end (a slow or hung disk);"
                        " closing waits for it once more", self.handoff.queued, SETTLE_S)
        self.handoff.poll(self._report)

    def _hook(self) -> None:
        """The recorder's calls in the tick (each catches its own failure: on_error). The hand-off reports a dropped
        record or a failed writer from the tick's own write."""
        sch = self.fw.scheduler
        world = self.session.world
        rec = self.rec
        if rec.can_sources and any(src.phased for src in rec.can_sources):  # drained before the devices step too
            if world is not None:
                world.devices.insert(0, _GapDrain(rec.gap))
            else:
                def pre(k: int, now_ns: int) -> None:
                    rec.gap(now_ns)
                    rec.pre(k, now_ns)
                sch.add_before_tick(pre)
                sch.add_after_tick(rec.post)
                return
        sch.add_before_tick(rec.pre)
        sch.add_after_tick(rec.post)

    def _unreplayable_faults(self) -> list[str]:
        """Injected faults that act where no port can record them (inside the CAN controller, the scheduler)."""
        world = self.session.world
        scheduled = world.faults.scheduled if world is not None else []
        out = []
        for item in scheduled:
            name = item.spec.name
            # an injected task, or the firmware's own CAN controller (can-*): no port sees them
            if item.state != "pending" and (item.kind.where == "task-table" or name.startswith("can-")):
                out.append(item.spec.text)
        # with scheduler.overrun_policy = "fault" a budget overrun is a fault: it depends on the host's speed
        out += sorted({f.name for f in self.fw.supervisor.faults if f.name.startswith("task-overrun:")})
        return out

    def _late_ports(self) -> list[str]:
        """Ports the firmware opened after the recording started, which it could not tap."""
        return sorted(f"{k}.{n}" for k, n in self.fw.ports.opened() if f"{k}.{n}" not in self.notes)

    def _not_replayable(self, why: str) -> None:
        if self.manifest["replayable"]:
            self.manifest["replayable"] = False
            self.manifest["not_replayable_because"] = why

    def _check_replayable(self) -> None:
        """What the run did that a replay cannot play back (checked at the end, when it is known)."""
        if self.failed is not None:
            self._not_replayable(f"the recording stopped early: {self.failed}")
        if self.handoff.dropped:
            self._not_replayable(f"{self.handoff.dropped} tick records were dropped (log-overflow)")
        for key in self._late_ports():
            self.notes[key] = {"recorded": False, "why": "opened by the firmware after the recording started"}
            if key.split(".")[0] in ("can", "serial", "adc", "datagram"):
                self._not_replayable(f"{key} was opened after the recording started")
        if self.fw.parts.link is not None:
            self._not_replayable(f"the MAVLink link ({self.fw.parts.link.url}) was on: what the ground station "
                                 "sent is not in the log, and a replay has no ground station")
        inside = self._unreplayable_faults()
        if inside:
            self._not_replayable(f"faults {', '.join(inside)} act inside the firmware's CAN controller or scheduler "
                                 "(or come from the host's wall clock), which the log does not record")

    def _outcome(self) -> dict[str, Any]:
        fw = self.fw
        self._check_replayable()
        return {
            "complete": True,
            "ticks": self.ticks_kept(), "last_tick": self.rec.last_tick,
            "stop": fw.stop_result, "stop_signal": fw.stop_signal,
            "stop_tick": self.rec.stop_tick,
            "faults": len(fw.supervisor.faults),
            "can_frames": self.rec.frames_total,
            "wall_s": round(time.perf_counter() - self._w0, 3),
            "recording_failed": self.failed,
            "dropped_records": self.handoff.dropped,
        }

    def summary(self) -> dict[str, Any]:
        self._check_replayable()
        return {"dir": str(self.root), "ticks": self.ticks_kept(), "ticks_handed": self.rec.ticks, "can_frames": self.rec.frames_total,
                "dropped": self.handoff.dropped, "queued": self.handoff.queued,
                "failed": self.failed, "manifest_error": self.manifest_error, "replayable": self.manifest["replayable"],
                "not_replayable_because": self.manifest["not_replayable_because"],
                "not_recorded": sorted(k for k, v in self.notes.items() if not v["recorded"])}

    def close(self) -> None:
        """The run is over: the manifest gets its outcome (the firmware closes after this)."""
        if self._closed:
            return
        self._closed = True
        self.settle()
        self.manifest.update(self._outcome())
        self._write_manifest()

    def _write_manifest(self) -> None:
        """The manifest with the outcome; when it cannot be written (a full disk), the old one stays
        (``complete: false``: readers take the log as cut short) and the summary says so."""
        try:
            write_manifest(self.root, self.manifest)
            self.manifest_error = None
        except OSError as exc:
            first = self.manifest_error is None
            self.manifest_error = (f"{self.root}/manifest.json not updated ({exc.strerror or exc}): it still says "
                                   f"the run did not finish; the log holds {self.ticks_kept()} ticks")
            if first:
                log.error("run log: %s", self.manifest_error)

    def finish(self) -> None:
        """After the firmware's own closers: frames sent while closing, then the writer finishes the files."""
        if self._finished:
            return
        self._finished = True
        try:
            if self.failed is None:
                try:
                    self.rec.finish()
                except Exception as exc:  # noqa: BLE001 - the recording's failure, not the firmware's close
                    self._hook_failed(exc)
        finally:
            self.manifest.update(self._outcome())
            if self.sink is not None:
                self.sink.outcome = {k: self.manifest.get(k) for k in ("complete", "ticks", "last_tick", "stop",
                                                                       "stop_tick", "faults", "replayable",
                                                                       "not_replayable_because", "dropped_records")}
            self.rec.close()  # the taps and sniffers, then the hand-off: the writer writes what is queued
            failures = list(self.handoff.failures)
            if failures and self.failed is None:  # the writer failed at the end (it lagged the run, its last chunk)
                self._stop(f"{failures[0][0]}: {failures[0][1]}")  # said as a fault too, like one during the run
                self.manifest.update(self._outcome())
            self._write_manifest()
            log.info("run log: %d ticks, %d CAN frames in %s", self.ticks_kept(), self.rec.frames_total, self.root)


def _as_strings(manifest: dict[str, Any]) -> dict[str, str]:
    """MCAP metadata is text to text: each manifest key with its JSON value."""
    return {k: json.dumps(v, default=str) for k, v in manifest.items()}


def _remove_made(root: Path, existed: bool) -> None:
    """Take away what a refused recording made (the directory was new or empty): no half-made log."""
    if not existed:
        shutil.rmtree(root, ignore_errors=True)
        return
    for p in root.iterdir():
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
