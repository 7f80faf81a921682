"""mcap's :class:`~mcap.writer.Writer` with a fast path for the run log's many small messages.

The library's ``add_message`` builds a ``Message`` dataclass, a ``MessageIndex`` entry per
message (kept even when message indexes are not written), updates the statistics and packs each
field with its own ``struct.pack`` into the chunk's buffer: it was half of the writer thread's time
(lockstep dolphin ticks here: 56-59 of 119-126 us a tick, 8.4 messages; this path: 15). :meth:`FastWriter.add_messages`
takes a tick's messages (one log time) at once: each Message record (opcode, length, channel id,
sequence, log time, publish time, data) is one precompiled :class:`struct.Struct` pack, and the
tick's records go into the library's own chunk builder in one write. It keeps consistent what the
library's ``add_message`` keeps: the statistics (message count, first and last log time, the count
per channel), the chunk's message count and time range, and the chunk size check after each
message, so a chunk ends at the same message (finished by the library's ``__finalize_chunk``).
Everything else (the header, schemas and channels, chunks and their compression, the indexes,
metadata, attachments, the summary) is the library's code, and the file is byte for byte what
``add_message`` writes (``tests/test_mcap_writer.py`` holds it to that over a run's ticks).

The fast path reads the writer's private state (``_Writer__statistics``, ``_Writer__chunk_builder``,
``_Writer__finalize_chunk``): when an mcap release changes it, or the writer is set up so that a
message needs more than the chunk (message indexes, no chunking), :attr:`FastWriter.fast` is False
and :meth:`~FastWriter.add_messages` calls the library's ``add_message`` for each message.
"""
from __future__ import annotations

import struct
from typing import Any

from mcap.opcode import Opcode
from mcap.writer import IndexType, Writer

#: a Message record's head: opcode, record length (after these 9 bytes), channel id, sequence, log time, publish time
_HEAD = struct.Struct("<BQHIQQ")
_FIELDS = 2 + 4 + 8 + 8  # the record length before the data
_MESSAGE = int(Opcode.MESSAGE)


#: a message for :meth:`FastWriter.add_messages`: channel id, data, publish time, sequence
Message = tuple[int, bytes, int, int]


class FastWriter(Writer):
    """An mcap ``Writer`` whose :meth:`add_messages` writes a tick's messages (one log time) with one pack each."""

    def __init__(self, output: Any, *, chunk_size: int, index_types: IndexType, **kwargs: Any) -> None:
        super().__init__(output, chunk_size=chunk_size, index_types=index_types, **kwargs)
        stats = getattr(self, "_Writer__statistics", None)
        builder = getattr(self, "_Writer__chunk_builder", None)
        finalize = getattr(self, "_Writer__finalize_chunk", None)
        self.fast = (stats is not None and builder is not None and callable(finalize)
                     and getattr(self, "_Writer__chunk_size", None) == chunk_size
                     and not index_types & IndexType.MESSAGE
                     and all(hasattr(stats, a) for a in ("message_count", "message_start_time", "message_end_time",
                                                         "channel_message_counts"))
                     and all(hasattr(builder, a) for a in ("num_messages", "message_start_time", "message_end_time",
                                                           "record_writer")))
        if not self.fast:
            return  # add_messages is the library's add_message, as it is
        self._stats = stats
        self._builder = builder
        self._counts = stats.channel_message_counts  # type: ignore[union-attr]  # a defaultdict(int), the library's
        self._finalize = finalize
        self._chunk_size = chunk_size

    def add_messages(self, log_time: int, messages: list[Message]) -> None:
        """``add_message(channel_id, log_time, data, publish_time, sequence)`` for each of ``messages`` (``(channel_id,
        data, publish_time, sequence)``, in order, all at ``log_time``): the same bytes in the file."""
        if not self.fast:
            for cid, data, publish_time, seq in messages:
                self.add_message(cid, log_time, data, publish_time, seq)
            return
        if not messages:
            return
        st = self._stats
        _widen(st, st.message_count == 0, log_time)
        st.message_count += len(messages)
        counts = self._counts
        cb = self._builder
        size = cb.record_writer.count  # nothing else writes into the chunk until this returns
        limit = self._chunk_size
        pack = _HEAD.pack
        parts: list[bytes] = []
        for cid, data, publish_time, seq in messages:
            counts[cid] += 1
            rec = pack(_MESSAGE, _FIELDS + len(data), cid, seq, log_time, publish_time) + data
            parts.append(rec)
            size += len(rec)
            if size > limit:  # the library's check after each message, and its own finish of the chunk
                self._put(log_time, parts)
                self._finalize()
                parts = []
                size = cb.record_writer.count
        if parts:
            self._put(log_time, parts)

    def _put(self, log_time: int, parts: list[bytes]) -> None:
        """Message records into the open chunk, and the chunk's message count and time range as the library keeps them."""
        cb = self._builder
        _widen(cb, cb.num_messages == 0, log_time)
        cb.num_messages += len(parts)
        cb.record_writer.write(b"".join(parts))

    @property
    def open_messages(self) -> int:
        """How many messages the chunk in progress holds (0: every message so far is in a finished chunk; -1: not known,
        on the library's path, so a caller counts the last tick as not yet whole)."""
        if not self.fast:
            return -1
        return int(self._builder.num_messages)


def _widen(rec: Any, empty: bool, log_time: int) -> None:
    """A time range as the library keeps it (the file's statistics, a chunk's): from the first message, widened."""
    if empty or log_time < rec.message_start_time:
        rec.message_start_time = log_time
    if log_time > rec.message_end_time:
        rec.message_end_time = log_time
