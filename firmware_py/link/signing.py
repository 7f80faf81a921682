"""MAVLink 2 message signing: the key file, and the check of what comes in.

The key is read from a file that only its owner may read (like ssh's keys):
64 hex digits are the 32-byte key itself; any other content is a passphrase,
hashed with SHA-256 as MAVProxy's ``signing setup PASSPHRASE`` does. The key
is never logged, never shown in an error and never part of a ``repr``.

Incoming messages are checked here, not by pymavlink's parser: pymavlink
records a stream's timestamp *before* it checks the signature (so one forged
packet with a far-future timestamp locks the real ground station out), and it
does not tell unsigned, wrongly signed and replayed packets apart. Outgoing
messages are signed by pymavlink (``MAVLink.signing``) with our timestamps.
"""
from __future__ import annotations

import enum
import hashlib
import hmac
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_py.link.errors import SigningKeyError

MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13
# MAVLink signing time: units of 10 us since 2015-01-01 00:00:00 UTC
SIGNING_EPOCH_UNIX_S = 1_420_070_400
TICKS_PER_S = 100_000


@dataclass(frozen=True, slots=True)
class SigningKey:
    secret: bytes = field(repr=False)
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.secret) != 32:
            raise SigningKeyError("a MAVLink signing key is 32 bytes")


def load_key(path: str | os.PathLike[str]) -> SigningKey:
    """The key in ``path``; refuses a file that its group or others may read or write."""
    p = Path(path).expanduser()
    try:
        fd = os.open(p, os.O_RDONLY)
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {p} does not exist; create it with "
                              f"'(umask 077; openssl rand -hex 32 > {p})'") from None
    except PermissionError:
        raise SigningKeyError(f"signing key file {p} is not readable by this user; chown it to the user "
                              "that runs caudal") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SigningKeyError(f"signing key file {p} is not a regular file")
        if st.st_mode & 0o077:
            raise SigningKeyError(f"signing key file {p} is accessible by group or others "
                                  f"(mode {stat.S_IMODE(st.st_mode):03o}); run 'chmod 600 {p}'")
        if st.st_uid not in (os.getuid(), 0):
            raise SigningKeyError(f"signing key file {p} belongs to another user (uid {st.st_uid}); "
                                  "chown it to the user that runs caudal")
        raw = os.read(fd, 4096)
    finally:
        os.close(fd)
    return SigningKey(key_from_bytes(raw, str(p)), str(p))


def key_from_bytes(raw: bytes, where: str = "the key file") -> bytes:
    text = raw.strip()
    if not text:
        raise SigningKeyError(f"{where} is empty; put 64 hex digits or a passphrase in it")
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()


def signing_time(unix_s: float) -> int:
    """MAVLink signing timestamp (10 us since 2015) for a Unix time."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S))


class Verdict(enum.Enum):
    OK = "ok"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"


class SignatureChecker:
    """Checks incoming messages against ``key``; a stream is (link id, system, component)."""

    def __init__(self, key: SigningKey, allow_unsigned: tuple[str, ...], replay_window_s: float) -> None:
        self._key = key.secret
        self.allow_unsigned = frozenset(allow_unsigned)
        self.window = int(replay_window_s * TICKS_PER_S)
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts = {v.value: 0 for v in Verdict}

    def check(self, msg: Any, our_time: int) -> tuple[Verdict, int]:
        """(verdict, the message's signing timestamp or 0)."""
        hdr = msg.get_header()
        buf = bytes(msg.get_msgbuf())
        if not (buf[0] == 0xFD and hdr.incompat_flags & MAVLINK_IFLAG_SIGNED and len(buf) > SIGNATURE_LEN):
            v = Verdict.OK if msg.get_type() in self.allow_unsigned else Verdict.UNSIGNED
            self.counts[v.value] += 1
            return v, 0
        digest = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, buf[-6:]):
            self.counts[Verdict.BAD_SIGNATURE.value] += 1
            return Verdict.BAD_SIGNATURE, 0
        link_id = buf[-SIGNATURE_LEN]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, hdr.srcSystem, hdr.srcComponent)
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + self.window < our_time):
            self.counts[Verdict.REPLAYED.value] += 1
            return Verdict.REPLAYED, ts
        self.streams[stream] = ts
        self.counts[Verdict.OK.value] += 1
        return Verdict.OK, ts
