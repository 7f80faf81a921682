"""The streaming parser against the traps of real lines (SPEC §7), with hypothesis."""
from __future__ import annotations

import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.jy901 import protocol as p
from drivers.jy901.parser import Jy901Parser
from drivers.jy901.samples import encode, frame

KNOWN = sorted(p.KNOWN_TYPES)
PROPS = settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])

# payloads biased towards 0x55, the byte that breaks parsers which split on it
payloads = st.lists(st.sampled_from([0x55, 0x55, 0x00, 0xFF, 0x51, 0x53]) | st.integers(0, 255),
                    min_size=8, max_size=8).map(bytes)
frames = st.builds(frame, st.sampled_from(KNOWN), payloads)
no55 = st.binary(max_size=40).map(lambda b: b.replace(b"\x55", b"\x54"))


def parse_all(data: bytes, chunks: list[int] | None = None) -> tuple[list[bytes], dict]:
    parser = Jy901Parser()
    out = []
    if chunks is None:
        out += parser.feed(data)
    else:
        i = 0
        for c in chunks:
            out += parser.feed(data[i:i + c])
            i += c
        out += parser.feed(data[i:])
    out += parser.flush()
    return [encode(s) for s in out], parser.counters()


def test_payload_bytes_equal_to_0x55_do_not_break_it():
    f = [frame(0x53, b"\x55" * 8), frame(0x55, b"\x55\x51\x55\x53\x55\x55\x55\x55"), frame(0x51, b"\x55\x00" * 4)]
    got, c = parse_all(b"".join(f) * 3)
    assert got == f * 3
    assert c["checksum_errors"] == 0 and c["bytes_skipped"] == 0


def test_a_bad_checksum_drops_one_byte_and_the_next_frame_is_recovered():
    good = [frame(0x51, bytes([1, 2, 3, 4, 5, 6, 7, 8])), frame(0x52, bytes(8)), frame(0x53, b"\x10" * 8)]
    bad = bytearray(good[1])
    bad[10] ^= 0xFF
    got, c = parse_all(good[0] + bytes(bad) + good[2])
    assert got == [good[0], good[2]]
    assert c["checksum_errors"] == 1 and c["bytes_skipped"] == 11
    assert c["frames_by_type"] == {"accel": 1, "angles": 1}


def test_a_corrupted_payload_with_0x55_inside_still_resyncs_on_the_next_frame():
    nxt = frame(0x53, bytes(8))
    broken = bytearray(frame(0x51, b"\x55\x52\x00\x00\x55\x53\x01\x02"))
    broken[10] ^= 0x01
    got, _ = parse_all(bytes(broken) + nxt + nxt)
    assert got == [nxt, nxt]


def test_partial_frames_across_reads():
    f = [frame(0x51, bytes(range(8))), frame(0x53, bytes(range(8, 16)))]
    data = b"".join(f)
    parser = Jy901Parser()
    seen = []
    for b in data:
        seen += parser.feed(bytes([b]))
        assert parser.buffered < 32  # bounded whatever arrives
    assert [encode(s) for s in seen + parser.flush()] == f


def test_garbage_at_start_up_is_skipped_and_counted():
    f = frame(0x53, bytes(8))
    got, c = parse_all(b"\x00\xff\x13\x37\x55\x99\xaa" + f + f)
    assert got == [f, f]
    assert c["bytes_skipped"] == 7


def test_a_frame_in_sync_is_accepted_at_once_not_held_back():
    parser = Jy901Parser()
    f = frame(0x53, bytes([1, 2, 3, 4, 5, 6, 7, 8]))
    assert parser.feed(f + f) == []             # out of sync: the first frame needs 32 bytes of look-ahead
    assert len(parser.feed(f)) == 3             # found; the rest of the run follows it
    for _ in range(3):                          # in sync: each frame comes out as soon as it is complete
        assert len(parser.feed(f)) == 1 and parser.buffered == 0


def test_an_unknown_type_is_trusted_only_when_a_valid_frame_follows():
    f = frame(0x53, bytes(8))
    unknown = frame(0x7E, bytes(8))
    got, c = parse_all(f + unknown + f)
    assert got == [f, unknown, f] and c["unknown_types"] == 1
    got, c = parse_all(f + unknown + b"\x01\x02" + f)
    assert got == [f, f] and c["unknown_types"] == 0


def test_not_bytes_is_not_an_error():
    parser = Jy901Parser()
    assert parser.feed("55 51") == [] and parser.feed(5) == [] and parser.feed(None) == []  # type: ignore[arg-type]  # wrong types on purpose
    assert parser.feed(memoryview(frame(0x53, bytes(8))) ) == []  # first frame waits for look-ahead
    assert len(parser.flush()) == 1


def test_a_long_random_stream_loses_no_frame():
    rng = random.Random(4)
    sent = []
    data = bytearray()
    for k in range(5000):
        if rng.random() < 0.1:
            data += rng.randbytes(rng.randint(1, 7))
        f = frame(KNOWN[k % len(KNOWN)], rng.randbytes(8))
        sent.append(f)
        data += f
    got, c = parse_all(bytes(data), [rng.randint(1, 300) for _ in range(1000)])
    assert got == sent
    assert c["frames"] == len(sent)


@PROPS
@given(st.binary(max_size=600), st.lists(st.integers(1, 64), max_size=40))
def test_never_raises_on_any_input_and_chunking_changes_nothing(data, chunks):
    whole, cw = parse_all(data)
    split, cs = parse_all(data, chunks)
    assert whole == split and cw == cs
    assert cw["bytes_in"] == len(data)


@PROPS
@given(st.lists(st.tuples(no55, frames), min_size=1, max_size=25), no55,
       st.lists(st.integers(1, 40), max_size=60))
def test_garbage_without_0x55_between_frames_every_frame_is_recovered(items, tail, chunks):
    data = b"".join(g + f for g, f in items) + tail
    want = [f for _, f in items]
    whole, c = parse_all(data)
    assert whole == want
    assert parse_all(data, chunks)[0] == want
    assert c["bytes_skipped"] == sum(len(g) for g, _ in items) + len(tail)


@PROPS
@given(st.lists(st.tuples(st.binary(max_size=30), frames), min_size=1, max_size=20),
       st.lists(st.integers(1, 40), max_size=60))
def test_random_garbage_between_frames_every_frame_is_recovered(items, chunks):
    data = b"".join(g + f for g, f in items)
    want = [f for _, f in items]
    whole, _ = parse_all(data)
    # every real frame comes out, in order (garbage may add a chance-valid frame of its own)
    it = iter(whole)
    assert all(any(x == f for x in it) for f in want), (data.hex(), whole)
    assert parse_all(data, chunks)[0] == whole


def test_frame_counts_by_type_are_exact_over_a_long_stream_of_known_and_unknown_types():
    # the counts are kept lazily and folded in batches: across many batches, in odd chunks, every type counts,
    # an unknown type byte included (a line that garbles the type), and frames() agrees with the table
    rng = random.Random(7)
    types = [*KNOWN, 0x20, 0x7F]
    sent = [rng.choice(types) for _ in range(20_000)]
    data = b"".join(frame(t, bytes(rng.randrange(256) for _ in range(8))) for t in sent)
    parser = Jy901Parser()
    i = 0
    while i < len(data):
        n = rng.randrange(1, 400)
        parser.feed(data[i:i + n])
        i += n
    parser.flush()
    want: dict[int, int] = {}
    for t in sent:
        want[t] = want.get(t, 0) + 1
    assert parser.frames_by_type() == dict(sorted(want.items()))
    assert parser.frames == len(sent)
    assert parser.counters()["unknown_types"] == want[0x20] + want[0x7F]
