"""JY901 commands (host -> device): ``FF AA REG VALL VALH``, both ways.

The encoders build what the host sends; :class:`CommandParser` splits what a
device receives into :class:`Command` s (the emulator uses it, and so can a
test that listens on the host's side of a line).
"""
from __future__ import annotations

from dataclasses import dataclass

from drivers.jy901 import protocol as p


@dataclass(frozen=True, slots=True)
class Command:
    register: int
    value: int

    @property
    def name(self) -> str:
        return _NAMES.get(self.register, f"reg 0x{self.register:02x}")

    def encode(self) -> bytes:
        return write_register(self.register, self.value)


_NAMES = {p.REG_SAVE: "save", p.REG_CALSW: "calibrate", p.REG_RSW: "content", p.REG_RRATE: "rate",
          p.REG_BAUD: "baud", p.REG_READ: "read", p.REG_KEY: "unlock"}


def write_register(register: int, value: int) -> bytes:
    """``FF AA reg valL valH``."""
    if not 0 <= register <= 0xFF:
        raise ValueError(f"JY901 register 0x{register:x} is out of range 0x00..0xff")
    if not 0 <= value <= 0xFFFF:
        raise ValueError(f"JY901 register value {value} is out of range 0..65535")
    return bytes((0xFF, 0xAA, register, value & 0xFF, value >> 8))


def unlock() -> bytes:
    """``FF AA 69 88 B5``: allows register writes for the next 10 s."""
    return write_register(p.REG_KEY, p.UNLOCK_KEY)


def save() -> bytes:
    """``FF AA 00 00 00``: keep the current settings over a power cycle."""
    return write_register(p.REG_SAVE, p.SAVE_PARAMS)


def restart() -> bytes:
    return write_register(p.REG_SAVE, p.SAVE_RESTART)


def factory_reset() -> bytes:
    return write_register(p.REG_SAVE, p.SAVE_FACTORY_RESET)


def set_rate(rate_hz: float) -> bytes:
    """Output rate (RRATE); one of :data:`protocol.RATES_HZ`."""
    return write_register(p.REG_RRATE, p.rate_code(rate_hz))


def set_baud(baud: int) -> bytes:
    """UART bit rate (BAUD); one of :data:`protocol.BAUDS`. The device switches at once."""
    return write_register(p.REG_BAUD, p.baud_code(baud))


def set_content(names: tuple[str, ...] | list[str]) -> bytes:
    """Which frames the device outputs (RSW), by name (``accel``, ``angles``...)."""
    return write_register(p.REG_RSW, p.rsw_from_content(names))


def calibrate(mode: str) -> bytes:
    """CALSW: ``accel``, ``mag``, ``yaw-zero``, ``angle-reference``... and ``normal`` to end."""
    if mode not in p.CALIBRATIONS:
        raise ValueError(f"unknown JY901 calibration {mode!r}; choose from {', '.join(p.CALIBRATIONS)}")
    return write_register(p.REG_CALSW, p.CALIBRATIONS[mode])


def read_register(register: int) -> bytes:
    """``FF AA 27 regL regH``: the device answers a 0x5F frame with 4 registers from ``register``."""
    return write_register(p.REG_READ, register)


class CommandParser:
    """Splits a received byte stream into commands; anything else is skipped and counted."""

    __slots__ = ("_buf", "bytes_skipped", "commands")

    def __init__(self) -> None:
        self._buf = b""
        self.bytes_skipped = 0
        self.commands = 0

    def feed(self, data: bytes) -> list[Command]:
        buf = self._buf + bytes(data)
        out: list[Command] = []
        i = 0
        n = len(buf)
        while n - i >= p.CMD_LEN:
            j = buf.find(p.CMD_PREFIX, i)
            if j < 0:
                keep = n - 1 if buf[-1] == 0xFF else n
                self.bytes_skipped += keep - i
                i = keep
                break
            self.bytes_skipped += j - i
            if n - j < p.CMD_LEN:
                i = j
                break
            out.append(Command(buf[j + 2], buf[j + 3] | buf[j + 4] << 8))
            i = j + p.CMD_LEN
        self._buf = buf[i:]
        self.commands += len(out)
        return out
