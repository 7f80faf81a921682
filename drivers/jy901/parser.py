"""Streaming JY901 frame parser: bytes in any chunking -> typed samples, never raises.

How it keeps sync (SPEC §7, the traps of real lines):

* **In sync** (the previous bytes were a frame), the next frame must start right
  after it. Runs of back-to-back frames are checked in bulk: the headers with one
  step-11 slice, the checksums of the whole run with one big-integer product
  (every byte spread to a 16-bit lane and multiplied by ``sum(2**(16*j), j<10)``,
  the lane at frame offset 9 then holds that frame's byte sum: no carries, as
  10 * 255 < 2**16), the data with ``struct.iter_unpack``. A 0x55 inside a payload
  is never looked at.
* A frame with a **bad checksum** loses one byte, and the parser resynchronises.
* **Out of sync** (start-up, garbage, after a bad checksum) the parser searches the
  next 0x55 with ``bytes.find`` and tries it as a frame of a known type. Where 0x55
  bytes are dense (a stuck line sending 0x55, garbage full of them) the candidates of
  a whole stretch are tested at once (headers, types and the ten-byte sums with numpy),
  so the worst case costs about what random bytes cost, not a Python step per byte. Garbage can
  hold a 0x55 whose "frame" passes the checksum by chance (1 in 256) and overlaps
  the real frame that follows; so a candidate is compared with every other valid
  candidate starting within its 11 bytes, and the one followed by another valid
  frame (or the end of the capture) wins, the earlier on a tie. That choice looks at most 32 bytes ahead, so the parser waits
  for them (``flush()`` decides with what is there at the end of a
  capture): the result never depends on how the bytes were chunked.
* **Partial frames** stay in the buffer until the rest arrives; what is kept is
  bounded (< 32 bytes).
* Unknown frame types with a valid checksum are kept as :class:`UnknownFrame`
  when in sync (a newer firmware's packet), and are not trusted to resync.

Counters: frames by type, checksum errors, bytes skipped, unknown types, resyncs.
"""
from __future__ import annotations

import struct
from collections import Counter
from typing import Any

import numpy as np

from drivers.jy901 import protocol as p
from drivers.jy901.samples import (Acceleration, Angles, AngularRate, Magnetometer, Quaternion, Sample,
                                   TimeSample, decode_payload)

_RAW = struct.Struct("<xB4hx")  # type, four int16 (the common layout), skip header and sum
_PACK4 = struct.Struct("<4h").pack
_LANES = sum(1 << (16 * j) for j in range(10))
_RUN = 256  # frames checked per bulk step
_SMALL_RUN = 3  # up to this many frames, checksums are checked one by one
_HDR = b"\x55"
_KNOWN = p.KNOWN_TYPES
_LOOKAHEAD = 32  # a candidate in [i, i+11) and the frame after it
_AS = p.ANGLE_DEG_PER_LSB
_GS = p.ACCEL_G_PER_LSB
_RS = p.RATE_DPS_PER_LSB
_QS = p.QUAT_PER_LSB
_KNOWN_LUT = np.zeros(256, dtype=bool)
_KNOWN_LUT[sorted(_KNOWN)] = True
_WINDOW = 2048  # out of sync, a stretch this long with at least _DENSE 0x55s is tested in one go
_DENSE = 32  # (below it, bytes.find and a test per 0x55 is cheaper)
_MISSES = 8  # ... once this many candidates in a row were rejected (a resync after ordinary garbage takes fewer)
# the frame-type counts are kept lazily (the hot loop only keeps each block's type bytes) and folded in this
# often: a fold's cost grows with what waits, and it lands inside one IMU task run (4,096 blocks took 0.5-0.9 ms
# here, a real-time task budget over, every ~10 s); 256 blocks keep each fold to a few microseconds
_FOLD_BLOCKS = 256
_KNOWN_ORDER = tuple(sorted(_KNOWN))
_KNOWN_BYTES = bytes(_KNOWN_ORDER)


def _sums_ok(block: bytes, m: int) -> bool:
    """True when all ``m`` frames of ``block`` (11*m bytes, aligned) have good checksums."""
    lanes = bytearray(22 * m)
    lanes[::2] = block
    total = (int.from_bytes(lanes, "little") * _LANES).to_bytes(22 * m + 20, "little")
    return total[18::22][:m] == block[10::11]


def _good_prefix(block: bytes, m: int) -> int:
    """How many leading frames of ``block`` have good checksums (block has a bad one)."""
    lo, hi = 0, m  # frames [0, lo) good; some frame in [lo, hi) bad
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _sums_ok(block[: 11 * mid], mid):
            lo = mid
        else:
            hi = mid
    return lo


def _leading_good(block: bytes, m: int) -> int:
    """How many leading frames of ``block`` (11*m bytes, aligned) have good checksums."""
    if m <= _SMALL_RUN:  # a few frames (a live line's usual chunk): one sum each beats the big product
        for k in range(m):
            j = 11 * k
            if sum(block[j:j + 10]) & 0xFF != block[j + 10]:
                return k
        return m
    return m if _sums_ok(block, m) else _good_prefix(block, m)


def _valid(buf: bytes, i: int) -> bool:
    return sum(buf[i:i + 10]) & 0xFF == buf[i + 10]


class Jy901Parser:
    """Feed bytes, get samples. ``feed`` never raises, whatever the input."""

    __slots__ = ("_buf", "_synced", "_types", "_pending_types", "checksum_errors", "bytes_skipped", "unknown_types",
                 "resyncs", "bytes_in")

    def __init__(self) -> None:
        self._buf = b""
        self._synced = False
        self._types: Counter[int] = Counter()
        self._pending_types: list[bytes] = []  # type bytes of decoded blocks, counted lazily
        self.checksum_errors = 0
        self.bytes_skipped = 0
        self.unknown_types = 0
        self.resyncs = 0
        self.bytes_in = 0

    # ---- public ----------------------------------------------------------------------
    def feed(self, data: bytes | bytearray | memoryview) -> list[Sample]:
        """Decode what ``data`` completes; keep the rest for the next call."""
        try:
            chunk = data if type(data) is bytes else memoryview(data).tobytes()
        except (TypeError, ValueError):
            return []  # not bytes-like: nothing to decode
        self.bytes_in += len(chunk)
        buf = self._buf + chunk if self._buf else chunk
        out: list[Sample] = []
        self._buf = buf[self._scan(buf, out, False):]
        return out

    def flush(self) -> list[Sample]:
        """End of the stream: decide with what is buffered, and drop what is left."""
        buf = self._buf
        out: list[Sample] = []
        i = self._scan(buf, out, True)
        self.bytes_skipped += len(buf) - i
        self._buf = b""
        self._synced = False
        return out

    def reset(self) -> None:
        """Forget buffered bytes and sync (counters are kept), e.g. after a baud change."""
        self.bytes_skipped += len(self._buf)
        self._buf = b""
        self._synced = False

    @property
    def frames(self) -> int:
        self._fold_types()
        return sum(self._types.values())

    @property
    def buffered(self) -> int:
        return len(self._buf)

    def frames_by_type(self) -> dict[int, int]:
        self._fold_types()
        return dict(sorted(self._types.items()))

    def counters(self) -> dict[str, Any]:
        self._fold_types()
        by_type = {p.TYPE_NAMES.get(t, f"0x{t:02x}"): n for t, n in sorted(self._types.items())}
        return {"frames": self.frames, "frames_by_type": by_type, "checksum_errors": self.checksum_errors,
                "bytes_skipped": self.bytes_skipped, "unknown_types": self.unknown_types,
                "resyncs": self.resyncs, "bytes_in": self.bytes_in}

    # ---- the scan --------------------------------------------------------------------
    def _scan(self, buf: bytes, out: list[Sample], final: bool) -> int:
        """Decode from ``buf`` into ``out``; return the index of the first byte kept."""
        n = len(buf)
        i = 0
        find = buf.find
        misses = 0  # candidates rejected one by one since sync was lost (a stuck line makes many)
        while n - i >= 11:
            if buf[i] != 0x55:
                j = find(_HDR, i)
                if j < 0:
                    self.bytes_skipped += n - i
                    self._synced = False
                    return n
                self.bytes_skipped += j - i
                self._synced = False
                i = j
                continue
            if self._synced:
                i, wait = self._run(buf, i, n, out, final)
                if wait:
                    return i
                continue
            # out of sync: is there a frame at i?
            # after _MISSES rejected candidates, a stretch dense in 0x55 is tested in one go (a resync after
            # ordinary garbage finds its frame within a few candidates, and the frames' own headers are dense)
            limit = min(n - 10 if final else n - _LOOKAHEAD + 1, i + _WINDOW)  # candidates decidable now
            if misses >= _MISSES and limit - i >= _DENSE and buf.count(_HDR, i, limit) >= _DENSE:
                j = self._skip_invalid(buf, i, limit)
                if j > i:
                    i = j
                    continue
            if not final and n - i < _LOOKAHEAD:
                return i
            if buf[i + 1] not in _KNOWN or not _valid(buf, i):
                if buf[i + 1] in _KNOWN:
                    self.checksum_errors += 1
                self.bytes_skipped += 1
                i += 1
                misses += 1
                continue
            best = self._best_candidate(buf, i, n, final)
            if best is None:
                return i
            self.bytes_skipped += best - i
            self.resyncs += 1
            i = best  # decoded by the in-sync run that starts here
            self._synced = True
            misses = 0
        return i

    def _skip_invalid(self, buf: bytes, i: int, limit: int) -> int:
        """The first k in [i, limit) where a known-type frame with a good checksum starts (else
        ``limit``), counting what is passed exactly as the byte-by-byte search would."""
        m = limit - i
        a = np.frombuffer(buf, dtype=np.uint8, count=limit + 10)[i:]
        cand = (a[:m] == 0x55) & _KNOWN_LUT[a[1:m + 1]]
        cs = np.zeros(m + 10, dtype=np.int64)
        np.cumsum(a[:m + 9], out=cs[1:])
        good = cand & (((cs[10:m + 10] - cs[:m]) & 0xFF) == a[10:m + 10])
        hits = np.flatnonzero(good)
        end = int(hits[0]) if len(hits) else m
        self.checksum_errors += int(np.count_nonzero(cand[:end]))  # a known type whose sum is bad
        self.bytes_skipped += end
        return i + end

    def _score(self, buf: bytes, c: int, n: int, final: bool) -> int | None:
        """How well a valid frame at ``c`` fits what follows it: 2 = a valid frame or the
        end of the data, 0 = anything else; None = wait for more bytes."""
        e = c + 11
        if e >= n:
            if final:
                return 2
            # at the end of the data: final only if no frame could start inside this one
            r = buf.find(_HDR, c + 1, e)
            while r >= 0:
                if r + 1 >= e or buf[r + 1] in _KNOWN:
                    return None
                r = buf.find(_HDR, r + 1, e)
            return 2
        if buf[e] != 0x55:
            return 0
        if e + 11 > n:
            return 0 if final else None
        return 2 if buf[e + 1] in _KNOWN and _valid(buf, e) else 0

    def _best_candidate(self, buf: bytes, i: int, n: int, final: bool) -> int | None:
        """The best fitting of the valid frame at ``i`` and the valid frames starting inside
        it (the earlier on a tie); None = wait for more bytes."""
        best_score = self._score(buf, i, n, final)
        if best_score is None or best_score == 2:
            return None if best_score is None else i
        best = i
        r = buf.find(_HDR, i + 1, i + 11)
        while r >= 0:
            if r + 11 > n:
                return best if final else None
            if buf[r + 1] in _KNOWN and _valid(buf, r):
                sc = self._score(buf, r, n, final)
                if sc is None:
                    return None
                if sc > best_score:
                    best, best_score = r, sc
                    if sc == 2:
                        break
            r = buf.find(_HDR, r + 1, i + 11)
        return best

    def _run(self, buf: bytes, i: int, n: int, out: list[Sample], final: bool) -> tuple[int, bool]:
        """In sync at ``i`` (a 0x55): decode the run of aligned good frames.

        The last good frame of the run is checked against overlapping candidates (it
        may be a chance-valid "frame" in garbage that hides the real one). Returns
        (next index, wait): ``wait`` asks for more bytes before deciding.
        """
        hdr = buf[i:i + 11 * _RUN:11]
        m = len(hdr) - len(hdr.lstrip(_HDR))
        whole = (n - i) // 11
        if m > whole:
            m = whole
        block = buf[i:i + 11 * m]
        good = _leading_good(block, m)
        if good == 0:
            return self._drop(buf, i), False
        last = i + 11 * (good - 1)
        best = self._best_candidate(buf, last, n, final)
        if best is None:
            if good > 1:
                self._decode(block[:11 * (good - 1)], out)
            return last, True
        if best == last and buf[last + 1] not in _KNOWN and self._score(buf, last, n, final) != 2:
            best = -1  # an unknown type is trusted only when a valid frame follows it
        if best != last:
            if good > 1:
                self._decode(block[:11 * (good - 1)], out)
            if best < 0:
                return self._drop(buf, last), False
            self.bytes_skipped += best - last
            self.resyncs += 1
            self._decode(buf[best:best + 11], out)
            return best + 11, False
        self._decode(block[:11 * good], out)
        if good == m:
            return i + 11 * m, False
        return self._drop(buf, i + 11 * good), False

    def _drop(self, buf: bytes, i: int) -> int:
        """The frame at ``i`` is not good: lose one byte, resynchronise."""
        if buf[i + 1] in _KNOWN:
            self.checksum_errors += 1
        self.bytes_skipped += 1
        self._synced = False
        return i + 1

    def _decode(self, block: bytes, out: list[Sample]) -> None:
        """Typed samples of an aligned block of good frames (the hot loop)."""
        types = self._pending_types
        types.append(block[1::11])
        if len(types) >= _FOLD_BLOCKS:
            self._fold_types()
        app = out.append
        new = tuple.__new__
        ang, acc, rate, quat, mag, tim = Angles, Acceleration, AngularRate, Quaternion, Magnetometer, TimeSample
        ks, kg, kr, kq = _AS, _GS, _RS, _QS
        for t, a, b, c, d in _RAW.iter_unpack(block):
            if t == 0x53:
                app(new(ang, (a * ks, b * ks, c * ks, d & 0xFFFF)))
            elif t == 0x51:
                app(new(acc, (a * kg, b * kg, c * kg, d / 100)))
            elif t == 0x52:
                app(new(rate, (a * kr, b * kr, c * kr, d / 100)))
            elif t == 0x59:
                app(new(quat, (a * kq, b * kq, c * kq, d * kq)))
            elif t == 0x54:
                app(new(mag, (a, b, c, d / 100)))
            elif t == 0x50:
                app(new(tim, (2000 + (a & 0xFF), a >> 8 & 0xFF, b & 0xFF, b >> 8 & 0xFF, c & 0xFF, c >> 8 & 0xFF,
                              d & 0xFFFF)))
            else:
                if t not in _KNOWN:
                    self.unknown_types += 1
                app(decode_payload(t, _PACK4(a, b, c, d)))

    def _fold_types(self) -> None:
        if self._pending_types:
            data = b"".join(self._pending_types)
            self._pending_types.clear()
            counts = self._types
            for t in _KNOWN_ORDER:  # bytes.count runs in C: a Counter over the bytes took ~40 ns a byte
                n = data.count(t)
                if n:
                    counts[t] += n
            rest = data.translate(None, _KNOWN_BYTES)  # unknown types: rare (a line that garbles the type byte)
            if rest:
                counts.update(rest)
