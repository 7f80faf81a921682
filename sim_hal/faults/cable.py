"""Faults on a simulated serial cable (``sim_hal.serial_pipe.MemorySerial``).

Each cable end may carry one :class:`CableTap`, the cable's effect on the
bytes that end sends; active line faults add an effect to it and take it away
when they clear. Effects are seeded, so a run with faults repeats bit for bit.
Unplugging pulls the firmware's end out (reads and writes raise
``serial.SerialException``, the device's bytes are lost) and replugging puts
it back; the firmware must reopen the port to use it again.
"""
from __future__ import annotations

import random
from collections.abc import Callable
from typing import Protocol

from sim_hal.serial_pipe import MemorySerial


class LineEffect(Protocol):
    def __call__(self, data: bytes) -> bytes: ...


class CableTap:
    """The composed effects on bytes leaving one cable end (installed as ``end.tap``)."""

    def __init__(self, end: MemorySerial) -> None:
        self.end = end
        self.effects: list[LineEffect] = []

    def __call__(self, data: bytes) -> bytes:
        for effect in self.effects:
            data = effect(data)
            if not data:
                break
        return data

    @staticmethod
    def on(end: MemorySerial) -> CableTap:
        tap = end.tap
        if isinstance(tap, CableTap):
            return tap
        if tap is not None:
            raise RuntimeError(f"serial end {end.name} already has a tap that is not a fault tap")
        tap = CableTap(end)
        end.tap = tap
        return tap

    def remove(self, effect: LineEffect) -> None:
        if effect in self.effects:
            self.effects.remove(effect)
        if not self.effects and self.end.tap is self:
            self.end.tap = None


class DropBytes:
    """Each byte is lost with probability ``p``."""

    def __init__(self, p: float, rng: random.Random) -> None:
        self.p, self.rng = p, rng
        self.dropped = 0

    def __call__(self, data: bytes) -> bytes:
        r = self.rng.random
        out = bytes(b for b in data if r() >= self.p)
        self.dropped += len(data) - len(out)
        return out


class CorruptBytes:
    """Each byte has one random bit flipped with probability ``p``."""

    def __init__(self, p: float, rng: random.Random) -> None:
        self.p, self.rng = p, rng
        self.corrupted = 0

    def __call__(self, data: bytes) -> bytes:
        r = self.rng.random
        out = bytearray(data)
        for i in range(len(out)):
            if r() < self.p:
                out[i] ^= 1 << self.rng.randrange(8)
                self.corrupted += 1
        return bytes(out)


class GarbageBursts:
    """Bursts of random bytes; :meth:`arm` queues one, the next write carries it
    at a random place (inside a frame as often as between frames)."""

    def __init__(self, burst_bytes: int, rng: random.Random) -> None:
        self.burst_bytes, self.rng = burst_bytes, rng
        self.pending = 0
        self.inserted = 0

    def arm(self) -> None:
        self.pending += 1

    def __call__(self, data: bytes) -> bytes:
        if not self.pending:
            return data
        out = bytearray(data)
        for _ in range(self.pending):
            at = self.rng.randrange(len(out) + 1)
            out[at:at] = self.rng.randbytes(self.burst_bytes)
            self.inserted += self.burst_bytes
        self.pending = 0
        return bytes(out)


class WrongBaud:
    """The two ends disagree on the baud rate: the receiver sees framing garbage,
    ``len * rx_baud / tx_baud`` bytes of it (more bytes when the sender is slower)."""

    def __init__(self, tx_baud: Callable[[], int], rx_baud: Callable[[], int], rng: random.Random) -> None:
        self.tx_baud, self.rx_baud, self.rng = tx_baud, rx_baud, rng
        self.garbled = 0
        self._carry = 0.0

    def __call__(self, data: bytes) -> bytes:
        tx, rx = self.tx_baud(), self.rx_baud()
        if tx == rx:
            return data
        self._carry += len(data) * rx / tx
        n = int(self._carry)
        self._carry -= n
        self.garbled += len(data)
        return self.rng.randbytes(n)


def cable_ends(port: object, port_name: str) -> tuple[MemorySerial, MemorySerial]:
    """(firmware end, device end) of the in-memory cable behind ``port``.

    Faults act where the device's bytes leave it, so a recorder's tap
    (``caudal run --log``: the ends' ``monitor``) holds what the firmware received.
    """
    peer = getattr(port, "peer", None)
    if not isinstance(port, MemorySerial) or not isinstance(peer, MemorySerial):
        raise TypeError(f"serial port '{port_name}' is {type(port).__name__}, not an in-memory cable; "
                        "line faults are injected on the lockstep simulator's cables (caudal run --hal sim)")
    return port, peer
