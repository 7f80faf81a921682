"""Writing the run log's MCAP file (and the candump ``can.log`` beside it), in the writer thread.

One tick record becomes a few MCAP messages, all with the tick's nominal time as
``log_time``, written in this order: the lifecycle change (``/caudal/lifecycle``),
each topic published in the tick (``/cpg/output``...: the topic's name with ``/`` for
``.``; ``publish_time`` = when it was published, ``sequence`` = its sequence number),
new faults (``/caudal/faults``), the CAN frames (``/can/PORT``), the serial bytes
(``/serial/PORT/rx``, ``.../tx``), the task timing (``/caudal/timing``) and last the
tick itself (``/caudal/tick``: what is left of the record). A reader that meets the
tick message has the whole record; one cut short by a kill ends at the previous one.

Every channel is JSON with a JSON schema (:mod:`tools.runlog.schema`); its metadata says
what it is to this project (``caudal.role``: topic, lifecycle, fault, can, serial,
timing, tick; ``caudal.name``: the topic or port). Chunks are zstd-compressed and
finished at least every :data:`FLUSH_EVERY_S`, so a reader sees the run up to the
last flush while it goes on, and after a SIGKILL. The file is written unbuffered
(:class:`_Written`): a chunk is in the kernel once written, and the sink knows which
ticks the file holds whole (:attr:`McapSink.kept_records`), which is what it reports
when the disk fills.
"""
from __future__ import annotations

import base64
import errno
import json
import logging
import os
import time
from pathlib import Path
from collections.abc import Iterator
from typing import IO, Any

import can
from can.io.canutils import CanutilsLogWriter
from mcap.writer import CompressionType, IndexType

from firmware_py.supervisor import Fault
from tools.runlog import schema as sch
from tools.runlog.encode import dumps_bytes, encode_value
from tools.runlog.layout import CAN_LOG, MCAP_FILE
from tools.runlog.mcap_writer import FastWriter, Message
from tools.runlog.recorder import RawTick, log_frames, tick_rest

log = logging.getLogger(__name__)

FLUSH_EVERY_S = 0.5  # the most a SIGKILL loses, in wall time
CHUNK_BYTES = 32 * 1024  # uncompressed: compressing a chunk holds the interpreter's lock, 32 kB is ~0.2 ms of it
PROFILE = ""  # not a ROS profile: plain JSON channels


def topic_channel(name: str) -> str:
    """``cpg.output`` -> ``/cpg/output`` (Foxglove's message paths take slashes unquoted)."""
    return "/" + name.replace(".", "/")


class _Written:
    """The MCAP file without a user-space buffer: each write reaches the kernel whole (a short write is
    continued), and :attr:`writes` counts the writes that did, so the sink can tell which chunks are in the file."""

    def __init__(self, path: Path) -> None:
        self._raw = open(path, "wb", buffering=0)
        self.pos = 0
        self.writes = 0

    def write(self, data: bytes) -> int:
        if not data:
            return 0
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            if not n:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # nothing taken and no error: treat as full
            view = view[n:]
        self.pos += len(data)
        self.writes += 1
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass  # nothing is buffered here

    def fileno(self) -> int:
        return self._raw.fileno()

    def close(self) -> None:
        self._raw.close()


class McapSink:
    """The run log's files, written from the writer thread (:class:`tools.runlog.handoff.Handoff`)."""

    name = "run log"

    def __init__(self, root: Path, *, tasks: list[str], header: dict[str, str],
                 attachments: dict[str, tuple[str, bytes]], can_log: bool = True, fsync: bool = False) -> None:
        self.root = root
        self.tasks = tasks
        self._file = _Written(root / MCAP_FILE)
        # no per-message indexes: they were a third of the file and of the writer's work; readers seek
        # by the chunk indexes (each chunk's time range) and read a chunk whole
        self.w = FastWriter(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD,
                            index_types=IndexType.CHUNK | IndexType.ATTACHMENT | IndexType.METADATA)
        self.w.start(profile=PROFILE, library=header.get("library", "caudal"))
        self._can_file: IO[str] | None = open(root / CAN_LOG, "w", encoding="ascii", newline="\n") if can_log else None
        self._can = CanutilsLogWriter(self._can_file) if self._can_file is not None else None
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str, str], int] = {}
        self._fsync = fsync
        self._totals: list[tuple[str, int, float]] | None = None  # the scheduler's run totals at the last tick
        self.records = 0
        self._seen_writes = 0
        self.kept_records = 0  # the first ticks the file holds whole: in chunks the kernel took (what a kill keeps)
        self.outcome: dict[str, Any] | None = None  # set by the recording before close: written as metadata
        self.w.add_metadata("manifest", header)
        now = time.time_ns()
        for name, (media, data) in attachments.items():
            self.w.add_attachment(create_time=now, log_time=now, name=name, media_type=media, data=data)
        self._last_flush = time.monotonic()
        self.flush()

    # ---- channels ----------------------------------------------------------------------
    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self.w.register_schema(name=name, encoding="jsonschema", data=sch.dumps_schema(schema))
            self._schemas[name] = sid
        return sid

    def _channel(self, role: str, name: str, topic: str, schema_name: str, schema: dict[str, Any],
                 extra: dict[str, str] | None = None) -> int:
        key = (role, name, topic)
        cid = self._channels.get(key)
        if cid is None:
            sid = self._schema(schema_name, schema)
            meta = {"caudal.role": role, "caudal.name": name, **(extra or {})}
            cid = self.w.register_channel(topic=topic, message_encoding="json", schema_id=sid, metadata=meta)
            self._channels[key] = cid
        return cid

    # ---- one tick ----------------------------------------------------------------------
    def take(self, raw: RawTick) -> Iterator[None]:
        """Write one tick's messages, in three steps (the hand-off paces the steps in real time): the topics, the
        faults and the ports' traffic encoded, then the file's records written at once (:class:`FastWriter`)."""
        t = raw.t_ns
        out: list[Message] = []
        put = out.append
        life = raw.ins.get("life")
        if life is not None:
            cid = self._channel("lifecycle", "lifecycle", "/caudal/lifecycle", "caudal.Lifecycle", sch.LIFECYCLE)
            put((cid, dumps_bytes({"state": life}), t, 0))
        channels = self._channels
        for name, smp in raw.pub:
            tp = type(smp.value)
            cid = channels.get(("topic", name, tp.__name__))
            if cid is None:
                cid = self._topic(name, tp)
            put((cid, dumps_bytes(encode_value(smp.value)), smp.t_ns, smp.seq & 0xFFFFFFFF))
        yield
        for f in raw.faults:
            cid = self._channel("fault", "faults", "/caudal/faults", "caudal.Fault", sch.schema_for_type(Fault))
            put((cid, dumps_bytes(encode_value(f)), t, 0))
        for m in log_frames(raw):
            port = str(m.channel)
            cid = self._channel("can", port, f"/can/{port}", "caudal.CanFrame", sch.CAN_FRAME)
            put((cid, dumps_bytes(frame_json(m)), t, 0))
            if self._can is not None:
                self._can.on_message_received(m)
        for direction, table in (("rx", raw.rx), ("tx", raw.tx)):
            for port, data in table.items():
                if not data:
                    continue
                cid = self._channel("serial", port, f"/serial/{port}/{direction}", "caudal.SerialBytes", sch.SERIAL,
                                    {"caudal.direction": direction})
                put((cid, dumps_bytes({"n": len(data), "data_base64": base64.b64encode(data).decode()}), t, 0))
        yield
        if raw.timing is not None:
            cid = self._channel("timing", "timing", "/caudal/timing", "caudal.TickTiming", sch.TIMING)
            tick_us, totals = raw.timing
            prev = self._totals if self._totals is not None else totals
            tasks = {n: round(tot1 - tot0, 2) for n, tot0, tot1 in zip(self.tasks, prev, totals) if tot1 != tot0}
            self._totals = totals
            put((cid, dumps_bytes({"tick_us": round(tick_us, 2), "tasks_us": tasks}), t, 0))
        cid = self._channel("tick", "tick", "/caudal/tick", "caudal.Tick", sch.TICK)
        put((cid, dumps_bytes(tick_rest(raw)), t, self.records & 0xFFFFFFFF))
        before = self._file.writes
        if before != self._seen_writes:  # a chunk went to the file while channels were added: the ticks before are whole
            self.kept_records = self.records
        self.w.add_messages(t, out)
        self.records += 1
        if self._file.writes != before:  # a chunk went to the file with this tick's messages: the ticks before it are
            # whole, and this one too when its last message (the tick message) finished the chunk
            self.kept_records = self.records if self.w.open_messages == 0 else self.records - 1
        self._seen_writes = self._file.writes

    def _topic(self, name: str, tp: type) -> int:
        key = ("topic", name, tp.__name__)
        sid = self._schema(sch.type_schema_name(tp), sch.schema_for_type(tp))
        meta = {"caudal.role": "topic", "caudal.name": name}
        # a topic whose value changes type (rare) gets a channel per type, on the same topic name
        cid = self.w.register_channel(topic=topic_channel(name), message_encoding="json", schema_id=sid, metadata=meta)
        self._channels[key] = cid
        return cid

    def idle(self) -> None:
        if time.monotonic() - self._last_flush >= FLUSH_EVERY_S:
            self.flush()

    def flush(self) -> None:
        """Finish the chunk in progress and push both files to the kernel (what a SIGKILL keeps)."""
        self.w.flush()
        if self._can_file is not None:
            self._can_file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self.kept_records = self.records
        self._seen_writes = self._file.writes
        self._last_flush = time.monotonic()

    def close(self) -> None:
        """The summary and the indexes: the file becomes a finished MCAP (seekable, with statistics)."""
        try:
            if self.outcome is not None:
                self.w.add_metadata("outcome", {k: json.dumps(v, default=str) for k, v in self.outcome.items()})
            self.w.finish()
            os.fsync(self._file.fileno())
            self.kept_records = self.records
        finally:
            self._file.close()
            if self._can_file is not None:
                try:
                    self._can_file.flush()
                    os.fsync(self._can_file.fileno())
                finally:
                    self._can_file.close()


def frame_json(m: can.Message) -> dict[str, Any]:
    return {"id": int(m.arbitration_id), "extended": bool(m.is_extended_id), "remote": bool(m.is_remote_frame),
            "error": bool(m.is_error_frame), "dlc": int(m.dlc), "data_hex": bytes(m.data).hex(),
            "direction": "R" if m.is_rx else "T"}


def frame_from_json(d: dict[str, Any], t_s: float, port: str) -> can.Message:
    return can.Message(timestamp=t_s, arbitration_id=int(d["id"]), is_extended_id=bool(d["extended"]),
                       is_remote_frame=bool(d["remote"]), is_error_frame=bool(d["error"]), dlc=int(d["dlc"]),
                       data=bytes.fromhex(d["data_hex"]), is_rx=d["direction"] == "R", channel=port)
