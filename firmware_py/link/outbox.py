"""Everything we send goes through here: MAVLink 2 packing and signing, the byte
budget, and the accounting by message type."""
from __future__ import annotations

from collections import deque
from typing import Any

from pymavlink.dialects.v20 import common as mav2

from firmware_py.link.budget import ByteBucket, WindowMeter, frame_len
from firmware_py.link.signing import SigningKey
from firmware_py.link.transport import Transport

MAX_REPLIES = 64
STATUSTEXT_PAYLOAD = 54  # the largest payload we send


class Outbox:
    def __init__(self, transport: Transport, system_id: int, component_id: int, fluke_component_id: int,
                 key: SigningKey | None, link_id: int, signing_epoch: int, budget_bps: float,
                 period_s: float) -> None:
        self.transport = transport
        self.signed = key is not None
        self.codecs = {False: mav2.MAVLink(None, system_id, component_id),
                       True: mav2.MAVLink(None, system_id, fluke_component_id)}
        for c in self.codecs.values():
            if key is not None:
                c.signing.secret_key = key.secret
                c.signing.sign_outgoing = True
                c.signing.link_id = link_id
                c.signing.timestamp = signing_epoch
        self.signing_epoch = signing_epoch
        self._t0_ns: int | None = None
        self.budget_bps = budget_bps
        # room for the largest frame, and for two activations' worth of the budget
        self.capacity = max(frame_len(STATUSTEXT_PAYLOAD, self.signed), 2.0 * budget_bps * period_s)
        rate = budget_bps - self.capacity if budget_bps - self.capacity >= budget_bps / 4 else budget_bps / 4
        self.bucket = ByteBucket(rate, self.capacity)
        self.meter = WindowMeter()
        self.by_type: dict[str, list[int]] = {}  # type -> [messages, bytes]
        self.deferred: dict[str, int] = {}
        self.replies: deque[Any] = deque()
        self.replies_dropped = 0
        self._warm_up(key)

    @staticmethod
    def _warm_up(key: SigningKey | None) -> None:
        """Pack one of each message we send, so that no activation pays pymavlink's first-use costs."""
        scratch = mav2.MAVLink(None, 1, 1)
        if key is not None:
            scratch.signing.secret_key, scratch.signing.sign_outgoing = key.secret, True
        for msg in (mav2.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3),
                    mav2.MAVLink_sys_status_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
                    mav2.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0),
                    mav2.MAVLink_named_value_float_message(0, b"X", 0),
                    mav2.MAVLink_debug_vect_message(b"X", 0, 0, 0, 0),
                    mav2.MAVLink_servo_output_raw_message(0, 0, *([0] * 16)),
                    mav2.MAVLink_actuator_output_status_message(0, 0, [0.0] * 32),
                    mav2.MAVLink_param_value_message(b"X", 0, 9, 1, 0),
                    mav2.MAVLink_statustext_message(6, b"X"),
                    mav2.MAVLink_command_ack_message(0, 0, 0, 0, 0, 0)):
            msg.pack(scratch)

    @property
    def rate_bps(self) -> float:
        """What the bucket lets through in the long run (bytes/s)."""
        return self.bucket.rate_bps

    def signing_time(self, now_ns: int) -> int:
        if self._t0_ns is None:
            self._t0_ns = now_ns
        return self.signing_epoch + (now_ns - self._t0_ns) // 10_000

    def seen_timestamp(self, ts: int) -> None:
        """MAVLink signing: our next timestamp is at least the newest one accepted from others."""
        for c in self.codecs.values():
            c.signing.timestamp = max(c.signing.timestamp, ts)

    def tick(self, now_ns: int) -> None:
        self.bucket.refill(now_ns)
        if self.signed:
            t = self.signing_time(now_ns)
            for c in self.codecs.values():
                c.signing.timestamp = max(c.signing.timestamp, t)

    def send(self, msg: Any, now_ns: int, fluke: bool = False) -> int:
        """Pack, and write if the budget has room: the frame's length, or 0 if it waited."""
        mav = self.codecs[fluke]
        buf = msg.pack(mav)
        n = len(buf)
        if not self.bucket.take(n):
            t = msg.get_type()
            self.deferred[t] = self.deferred.get(t, 0) + 1
            return 0
        mav.seq = (mav.seq + 1) % 256
        self.transport.write(bytes(buf))
        rec = self.by_type.setdefault(msg.get_type(), [0, 0])
        rec[0] += 1
        rec[1] += n
        self.meter.add(n, now_ns)
        return n

    def reply(self, msg: Any) -> None:
        """Queue a reply (ACK, STATUSTEXT): sent before the streams, as the budget allows."""
        if len(self.replies) >= MAX_REPLIES:
            self.replies.popleft()
            self.replies_dropped += 1
        self.replies.append(msg)

    def flush_replies(self, now_ns: int) -> bool:
        """Send queued replies; False when the budget ran out first."""
        while self.replies:
            if not self.send(self.replies[0], now_ns):
                return False
            self.replies.popleft()
        return True
