"""The live view: a running firmware's topics served over the Foxglove WebSocket protocol.

``caudal run --foxglove [HOST:]PORT`` (and ``caudal jog ... --foxglove``) starts a
foxglove-sdk WebSocket server and feeds it from the same hand-off as the run log: the
tick queues references (:class:`~tools.runlog.handoff.Handoff`), the writer thread
encodes and logs them, each topic at most :data:`RATE_HZ` times a second (a 1 kHz
topic would flood a browser and the link). The server runs in the SDK's own threads:
no client, a slow client (the SDK keeps a bounded backlog per client and drops the
oldest) or a dead client cost the tick nothing; ``caudal bench --only live`` measures it.

Channels are the run log's: ``/cpg/output``... (JSON, each with its JSON schema),
``/caudal/faults`` and ``/caudal/lifecycle`` (every message, not rate-limited).
The server binds to 127.0.0.1 unless the user names an address: what it serves is
every topic of the robot, readable by anyone who can reach the port, with no
authentication (docs/experiments.md).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from firmware_py.supervisor import Fault
from tools.runlog import schema as sch
from tools.runlog.encode import dumps_bytes, encode_value
from tools.runlog.handoff import Handoff, pace_for
from tools.runlog.mcap_sink import topic_channel
from tools.runlog.recorder import RawTick, Recorder

log = logging.getLogger(__name__)

RATE_HZ = 50.0  # per channel: a 1 Hz swing drawn smoothly, a browser not flooded
DEFAULT_PORT = 8765  # Foxglove's own default
BACKLOG = 256  # messages kept per client before the oldest are dropped (a slow client)


class LiveViewError(Exception):
    """The live view cannot start (the SDK is missing, the address is taken); the message says what to do."""


@dataclass(frozen=True, slots=True)
class Address:
    host: str
    port: int

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"


def parse_address(text: str) -> Address:
    """``PORT``, ``HOST:PORT`` or ``:PORT`` (all addresses of this host: ``0.0.0.0``)."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    elif host == "":
        host = "0.0.0.0"
    host = host.strip("[]")
    try:
        p = int(port)
    except ValueError:
        raise LiveViewError(f"--foxglove {text!r}: the port must be a number (8765, or HOST:8765)") from None
    if not 0 <= p <= 65535:
        raise LiveViewError(f"--foxglove {text!r}: the port must be 0-65535 (0: any free port)")
    return Address(host, p)


class FoxgloveSink:
    """A consumer of the hand-off: logs each tick's topics to a foxglove-sdk context, rate-limited."""

    name = "live view"

    def __init__(self, address: Address, title: str, rate_hz: float = RATE_HZ, life: str = "") -> None:
        try:
            import foxglove
        except ImportError as exc:
            raise LiveViewError("--foxglove needs the foxglove-sdk package: pip install 'caudal[live]' "
                                "(or pip install foxglove-sdk)") from exc
        self._fg = foxglove
        self.ctx = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=title, host=address.host, port=address.port, context=self.ctx,
                                                message_backlog_size=BACKLOG)
        except Exception as exc:  # the SDK raises its own error types for a taken port or a bad host
            raise LiveViewError(f"--foxglove {address.host}:{address.port}: cannot serve there ({exc}); "
                                "pick another port (or 0 for any free one)") from exc
        self.address = Address(address.host, self.server.port)
        self.min_gap_ns = int(1e9 / rate_hz) if rate_hz > 0 else 0
        self._channels: dict[str, Any] = {}
        self._last: dict[str, int] = {}
        self.sent = 0
        # the run's own channels exist from the start, so a client can subscribe before anything happens
        self._life_ch = self._channel("/caudal/lifecycle", "lifecycle", "caudal.Lifecycle", sch.LIFECYCLE, "lifecycle")
        self._fault_ch = self._channel("/caudal/faults", "faults", "caudal.Fault", sch.schema_for_type(Fault), "fault")
        self.life = life
        self._life_sent_ns: int | None = None

    def _channel(self, topic: str, name: str, schema_name: str, schema: dict[str, Any], role: str) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            fg_schema = self._fg.Schema(name=schema_name, encoding="jsonschema", data=sch.dumps_schema(schema))
            ch = self._fg.Channel(topic, schema=fg_schema, message_encoding="json", context=self.ctx,
                                  metadata={"caudal.role": role, "caudal.name": name})
            self._channels[topic] = ch
        return ch

    def take(self, raw: RawTick) -> None:
        t = raw.t_ns
        life = raw.ins.get("life")
        # the state on each change, and again every second (the protocol has no latched messages: a
        # client that connects later still learns it)
        if life is not None or self._life_sent_ns is None or t - self._life_sent_ns >= 1_000_000_000:
            self.life = life or self.life
            self._life_sent_ns = t
            self._log(self._life_ch, {"state": self.life}, t)
        for name, smp in raw.pub:
            t_ns, value = smp.t_ns, smp.value
            topic = topic_channel(name)
            last = self._last.get(topic)
            if last is not None and t_ns - last < self.min_gap_ns:
                continue  # rate-limited: not even encoded
            self._last[topic] = t_ns
            tp = type(value)
            ch = self._channels.get(topic) or self._channel(topic, name, sch.type_schema_name(tp),
                                                            sch.schema_for_type(tp), "topic")
            if ch.has_sinks():
                self._log(ch, encode_value(value), t_ns)
        for f in raw.faults:
            self._log(self._fault_ch, encode_value(f), t)

    def _log(self, ch: Any, value: Any, t_ns: int) -> None:
        if ch.has_sinks():  # nobody subscribed: not even the bytes
            ch.log(dumps_bytes(value), log_time=t_ns)
            self.sent += 1

    def idle(self) -> None:
        pass

    def close(self) -> None:
        self.server.stop()


class LiveView:
    """The live view of one session: its own recorder (topics, faults, lifecycle: no taps) and hand-off."""

    def __init__(self, fw: Any, address: Address, rate_hz: float = RATE_HZ, queue_ticks: int = 2000) -> None:
        self.fw = fw
        self.sink = FoxgloveSink(address, f"caudal {fw.profile}", rate_hz, life=fw.lifecycle.state.value)
        pace = pace_for(fw)
        self.handoff = Handoff([self.sink], capacity=queue_ticks, pace=pace, report=self._report)
        self.rec = Recorder(fw, self.handoff, can_sources=[], serial_taps=[], pwm={}, adc={}, timing=False,
                            on_error=self._failed)
        fw.scheduler.add_before_tick(self.rec.pre)
        fw.scheduler.add_after_tick(self.rec.post)
        log.info("live view: %s (Foxglove: open connection, Foxglove WebSocket, this URL)", self.address.url)

    @property
    def address(self) -> Address:
        return self.sink.address

    def _failed(self, exc: Exception) -> None:
        """The live view's recorder failed in the tick: the view ends, the run goes on."""
        self._report("run-log-failed", f"{type(exc).__name__}: {exc}", "log")

    def _report(self, name: str, detail: str, action: str) -> None:
        if name == "run-log-failed":
            name, detail = "live-view-failed", f"{detail}; the run goes on without the live view"
            self.rec.closed = True
        elif name == "log-overflow":
            name = "live-view-overflow"
        self.fw.supervisor.report(name, detail, "log", source="live")

    def summary(self) -> dict[str, Any]:
        return {"url": self.address.url, "messages_sent": self.sink.sent, "dropped": self.handoff.dropped,
                "failed": [f"{n}: {w}" for n, w in self.handoff.failures] or None}

    def close(self) -> None:
        self.rec.close()  # the hand-off: the writer sends what is queued, then the server stops
