"""Serial-line faults at the cable: what each does to the bytes, seeded and repeatable, and
unplugging/replugging as a tty does it (the handle is dead until reopened)."""
from __future__ import annotations

import random

import pytest
import serial

from sim_hal.faults.cable import CableTap, CorruptBytes, DropBytes, GarbageBursts, WrongBaud, cable_ends
from sim_hal.serial_pipe import memory_pair

DATA = bytes(range(256)) * 40  # 10 240 bytes


def _through(effect, data=DATA, chunk=97):
    dev, host = memory_pair("imu")
    tap = CableTap.on(dev)
    tap.effects.append(effect)
    for i in range(0, len(data), chunk):
        dev.write(data[i:i + chunk])
    out = host.read(host.in_waiting)
    tap.remove(effect)
    assert dev.tap is None
    dev.write(b"clean")
    assert host.read(5) == b"clean"  # the cable is clean once the fault is gone
    return out


def test_dropped_bytes_are_lost_at_the_stated_rate_and_the_rest_keep_their_order():
    e = DropBytes(0.1, random.Random(7))
    out = _through(e)
    assert len(out) + e.dropped == len(DATA)
    assert 0.08 < e.dropped / len(DATA) < 0.12
    it = iter(DATA)  # out is a subsequence of DATA
    assert all(b in it for b in out)


def test_corrupted_bytes_differ_by_one_bit():
    e = CorruptBytes(0.05, random.Random(7))
    out = _through(e)
    assert len(out) == len(DATA)
    diffs = [a ^ b for a, b in zip(out, DATA) if a != b]
    assert len(diffs) == e.corrupted and 0.03 < e.corrupted / len(DATA) < 0.07
    assert all(bin(d).count("1") == 1 for d in diffs)


def test_a_garbage_burst_lands_inside_the_next_write():
    e = GarbageBursts(64, random.Random(7))
    e.arm()
    e.arm()
    dev, host = memory_pair("imu")
    CableTap.on(dev).effects.append(e)
    dev.write(b"A" * 50)
    dev.write(b"B" * 50)
    out = host.read(host.in_waiting)
    assert len(out) == 100 + 128 and e.inserted == 128
    assert out.endswith(b"B" * 50)  # both bursts went into the first write
    assert out.count(b"A") >= 50


def test_wrong_baud_turns_the_stream_into_framing_garbage_scaled_by_the_rate_ratio():
    dev, host = memory_pair("imu", baudrate=9600)
    dev.baudrate = 115200
    e = WrongBaud(lambda: dev.baudrate, lambda: host.baudrate, random.Random(7))
    CableTap.on(dev).effects.append(e)
    dev.write(DATA)
    got = host.read(host.in_waiting)
    assert len(got) == int(len(DATA) * 9600 / 115200)
    assert got != DATA[:len(got)]
    dev.baudrate = 9600
    dev.write(b"in step")
    assert host.read(7) == b"in step"


def test_the_same_seed_gives_the_same_bytes():
    a = _through(CorruptBytes(0.05, random.Random("s")))
    b = _through(CorruptBytes(0.05, random.Random("s")))
    c = _through(CorruptBytes(0.05, random.Random("t")))
    assert a == b != c


def test_unplug_fails_reads_and_writes_and_replug_needs_a_reopen():
    dev, host = memory_pair("imu")
    dev.write(b"before")
    host.unplug()
    with pytest.raises(serial.SerialException, match="disconnected"):
        host.read(1)
    with pytest.raises(serial.SerialException):
        host.in_waiting  # noqa: B018 - a real tty's ioctl fails too
    with pytest.raises(serial.SerialException):
        host.write(b"x")
    dev.write(b"lost")
    assert dev.bytes_dropped == 4
    with pytest.raises(serial.SerialException, match="No such file"):
        host.close()
        host.open()  # the device node is gone while unplugged
    host.replug()
    with pytest.raises(serial.SerialException):
        host.read(1)  # still the dead handle
    host.close()
    host.open()
    assert host.reopens == 1 and host.in_waiting == 0  # what was in flight is gone
    dev.write(b"after")
    assert host.read(5) == b"after"


def test_cable_ends_of_a_recorded_cable_and_the_recording_holds_what_the_firmware_got():
    from tools.runlog.taps import CableTap

    dev, host = memory_pair("imu")
    tap = CableTap("imu", host)  # what caudal run --log puts on the cable
    assert cable_ends(host, "imu") == (host, dev)
    dev.tap = lambda b: b[1:]  # a line fault where the device's bytes leave it: the first byte of each write lost
    dev.write(b"\x55\x51ab")
    assert host.read(16) == b"\x51ab" and tap.take_rx() == b"\x51ab"
    host.write(b"cmd")
    assert tap.take_tx() == b"cmd" and dev.read(16) == b"cmd"
    with pytest.raises(ValueError, match="tapped already"):
        CableTap("imu", host)
    tap.close()
    dev.write(b"xy")
    assert tap.take_rx() == b"" and host.read(16) == b"y"
    with pytest.raises(TypeError, match="not an in-memory cable"):
        cable_ends(object(), "imu")


@pytest.mark.live
def test_a_real_pty_unplugged_fails_the_reader_and_replugged_works_once_reopened(tmp_path):
    from sim_hal.serial_pipe import PtyPair

    link = str(tmp_path / "imu_peduncle")
    pty = PtyPair(link)
    host = serial.Serial(link, 115200, timeout=0)
    try:
        pty.write(b"before")
        assert _read_some(host, 6) == b"before"
        pty.unplug()
        with pytest.raises(serial.SerialException):  # EIO: the other side is gone
            _read_some(host, 1)
        with pytest.raises(serial.SerialException):  # and so is the device node
            serial.Serial(link, 115200, timeout=0)
        assert pty.write(b"lost") == 4 and pty.bytes_lost == 4
        pty.replug()
        host.close()
        host.open()
        pty.write(b"after")
        assert _read_some(host, 5) == b"after"
    finally:
        host.close()
        pty.close()
    assert not (tmp_path / "imu_peduncle").exists()


def _read_some(port, n: int, timeout_s: float = 60.0) -> bytes:
    """Up to ``n`` bytes, waiting for them as long as it takes the kernel on a busy machine (bounded)."""
    import time

    out = b""
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        out += port.read(n - len(out))
        if len(out) < n:
            time.sleep(0.005)
    return out
