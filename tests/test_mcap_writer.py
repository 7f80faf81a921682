"""The run log's fast MCAP message path writes the file the mcap library's own ``Writer.add_message`` writes."""
from __future__ import annotations

import dataclasses
import enum
import io
import math
from itertools import groupby

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from firmware_py.config import load_config
from tools.runlog.encode import dumps_bytes, encode_value
from tools.runlog.mcap_sink import CHUNK_BYTES
from tools.runlog.mcap_writer import FastWriter
from tools.runner import open_session

INDEXES = IndexType.CHUNK | IndexType.ATTACHMENT | IndexType.METADATA  # the run log's


@pytest.fixture(scope="module")
def run_messages(tmp_path_factory: pytest.TempPathFactory):
    """A real lockstep dolphin run's log: its schemas, channels and messages grouped by tick (log time), file order."""
    root = tmp_path_factory.mktemp("fastlog") / "log"
    s = open_session(load_config(None, profile="dolphin"), hal="sim", log_dir=root)
    try:
        s.firmware.run(1.5)
    finally:
        s.close()
    with open(root / "run.mcap", "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        items = [(c.id, m.log_time, m.data, m.publish_time, m.sequence)
                 for _, c, m in r.iter_messages(log_time_order=False)]
    assert summary is not None and summary.statistics is not None
    ticks = [(t, [(cid, data, pub, seq) for cid, _, data, pub, seq in group])
             for t, group in groupby(items, key=lambda m: m[1])]
    return summary, ticks


def _write(summary, ticks, fast: bool, chunk_size: int = CHUNK_BYTES) -> bytes:
    """The same schemas, channels and messages through the library's add_message or the fast path; one channel is
    registered halfway (its record goes into the open chunk, as a topic first published late does)."""
    buf = io.BytesIO()
    w = (FastWriter(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=INDEXES) if fast
         else Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=INDEXES))
    w.start(profile="", library="caudal-test")
    w.add_metadata("manifest", {"k": "v"})
    for sid in sorted(summary.schemas):
        sc = summary.schemas[sid]
        assert w.register_schema(name=sc.name, encoding=sc.encoding, data=sc.data) == sid
    for cid in sorted(summary.channels):
        ch = summary.channels[cid]
        assert w.register_channel(topic=ch.topic, message_encoding=ch.message_encoding, schema_id=ch.schema_id,
                                  metadata=dict(ch.metadata)) == cid
    late = None
    for k, (t, msgs) in enumerate(ticks):
        if k == len(ticks) // 2:
            late = w.register_channel(topic="/late", message_encoding="json", schema_id=1, metadata={})
        if late is not None:
            msgs = [*msgs, (late, b'{"late":true}', t, k)]
        if fast:
            w.add_messages(t, msgs)
        else:
            for cid, data, pub, seq in msgs:
                w.add_message(cid, t, data, pub, seq)
        if k % 700 == 699:
            w.flush()  # the sink's flush every 0.5 s: a chunk cut short
    w.finish()
    return buf.getvalue()


def test_fast_path_writes_the_libraries_file_byte_for_byte(run_messages):
    summary, ticks = run_messages
    assert len(ticks) > 1000
    plain = _write(summary, ticks, fast=False)
    fast = _write(summary, ticks, fast=True)
    assert FastWriter(io.BytesIO(), chunk_size=CHUNK_BYTES, index_types=INDEXES).fast  # not the fallback
    assert fast == plain
    # and what a reader finds in it: every message, the statistics, the chunks (many: the boundaries were crossed)
    r = make_reader(io.BytesIO(fast))
    got = [(c.id, m.log_time, m.data, m.publish_time, m.sequence) for _, c, m in r.iter_messages(log_time_order=False)]
    n_late = len(ticks) - len(ticks) // 2
    assert len(got) == sum(len(m) for _, m in ticks) + n_late
    want = [(cid, t, d, p, s) for t, msgs in ticks[: len(ticks) // 2] for cid, d, p, s in msgs]
    assert got[: len(want)] == want
    st = r.get_summary().statistics
    assert st.message_count == len(got) and st.chunk_count > 40
    assert st.message_start_time == ticks[0][0] and st.message_end_time == ticks[-1][0]
    assert sum(st.channel_message_counts.values()) == len(got)
    chunk_sizes = [ci.uncompressed_size for ci in r.get_summary().chunk_indexes]
    assert max(chunk_sizes) > CHUNK_BYTES  # chunks end after the message that crossed the size, as the library ends them


@pytest.mark.parametrize("chunk_size", [1, 300, 5000])
def test_fast_path_matches_at_any_chunk_size(run_messages, chunk_size):
    """Chunk boundaries inside a tick's messages (a chunk per message, at 1 byte) end where the library ends them."""
    summary, ticks = run_messages
    part = ticks[:200]
    assert _write(summary, part, fast=True, chunk_size=chunk_size) == _write(summary, part, fast=False,
                                                                           chunk_size=chunk_size)


def test_a_writer_set_up_for_message_indexes_takes_the_librarys_path(run_messages):
    _, ticks = run_messages
    buf_fast, buf_plain = io.BytesIO(), io.BytesIO()
    w = FastWriter(buf_fast, chunk_size=2000, index_types=IndexType.ALL)
    p = Writer(buf_plain, chunk_size=2000, index_types=IndexType.ALL)
    assert not w.fast
    for x in (w, p):
        x.start()
        x.register_schema(name="s", encoding="jsonschema", data=b"{}")
        x.register_channel(topic="/a", message_encoding="json", schema_id=1)
    for t, msgs in ticks[:100]:
        w.add_messages(t, [(1, d, pub, seq) for _, d, pub, seq in msgs])
        for _, d, pub, seq in msgs:
            p.add_message(1, t, d, pub, seq)
    w.finish()
    p.finish()
    assert buf_fast.getvalue() == buf_plain.getvalue()


class _Mode(enum.IntEnum):
    ON = 2


class _Big(int):
    pass


@dataclasses.dataclass(frozen=True, slots=True)
class _One:
    rates_dps: tuple[float, ...]


@dataclasses.dataclass(frozen=True, slots=True)
class _Empty:
    pass


def test_every_kind_of_value_encodes_as_json_can_hold_it():
    """Each type's encoder (made once per type) gives what the value means in JSON, the non-finite floats named."""
    cases = [
        (_One((1.5, math.inf, -math.inf, math.nan, 2)), {"rates_dps": [1.5, "Infinity", "-Infinity", "NaN", 2]}),
        (_Empty(), {}),
        ([_Mode.ON, _Big(7), True, None, "s"], [2, 7, True, None, "s"]),
        ({1: b"\x01\xff", "k": bytearray(b"\x02")}, {"1": "01ff", "k": "02"}),
        (np.array([1.0, 2.5]), [1.0, 2.5]),
        (np.int64(3), 3),
        (np.float64(math.nan), "NaN"),
        ((x for x in ()), None),  # a generator: its repr, flagged
    ]
    for value, want in cases:
        got = encode_value(value)
        if want is None:
            assert set(got) == {"__repr__"}
            continue
        assert dumps_bytes(got) == dumps_bytes(want), value
        assert dumps_bytes(encode_value(value)) == dumps_bytes(want)  # the cached encoder, the second time

