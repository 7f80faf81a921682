"""The ``caudal sim --tap`` files: what each serial device put on the line, timestamped.

A tap file is a sequence of records ``<int64 t_ns><uint32 n><n bytes>``, little
endian: ``t_ns`` is ``time.monotonic_ns()`` when the bytes entered the pty (the
same clock for every process of the machine), then the bytes as the host reads
them. :func:`read_tap` gives the records back; ``b"".join(d for _, d in ...)`` is
the raw stream for any JY901 parser.
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

_HEAD = struct.Struct("<qI")


class TapError(ValueError):
    """A tap file that is not one (or cut in the middle of a record)."""


def write_record(f: BinaryIO, t_ns: int, data: bytes) -> None:
    f.write(_HEAD.pack(t_ns, len(data)))
    f.write(data)


def read_tap(path: str | Path) -> list[tuple[int, bytes]]:
    """``[(t_ns, bytes), ...]``; a record cut short at the end (a killed sim) is dropped."""
    raw = Path(path).read_bytes()
    out: list[tuple[int, bytes]] = []
    i = 0
    while i + _HEAD.size <= len(raw):
        t_ns, n = _HEAD.unpack_from(raw, i)
        if n > 1 << 24:
            raise TapError(f"{path}: record at byte {i} claims {n} bytes: not a caudal sim tap file")
        j = i + _HEAD.size + n
        if j > len(raw):
            break
        out.append((t_ns, raw[i + _HEAD.size:j]))
        i = j
    return out
