"""The WitMotion standard protocol of the JY901 (SPEC §7): constants as tables.

Frames from the device are 11 bytes ``0x55 TYPE D0..D7 SUM`` (SUM is the low byte
of the sum of bytes 0-9; data little-endian signed 16-bit unless stated). Commands
to the device are 5 bytes ``0xFF 0xAA REG VALL VALH``.
"""
from __future__ import annotations

from typing import Final

HEADER: Final = 0x55
FRAME_LEN: Final = 11
CMD_PREFIX: Final = b"\xff\xaa"
CMD_LEN: Final = 5

# ---- frame types --------------------------------------------------------------------
TIME: Final = 0x50
ACCEL: Final = 0x51
RATE: Final = 0x52
ANGLES: Final = 0x53
MAG: Final = 0x54
PORT: Final = 0x55
PRESSURE: Final = 0x56
LONLAT: Final = 0x57
GPS: Final = 0x58
QUATERNION: Final = 0x59
SATELLITES: Final = 0x5A
REGISTER: Final = 0x5F

TYPE_NAMES: Final[dict[int, str]] = {
    TIME: "time", ACCEL: "accel", RATE: "rate", ANGLES: "angles", MAG: "mag", PORT: "port",
    PRESSURE: "pressure", LONLAT: "lonlat", GPS: "gps", QUATERNION: "quaternion",
    SATELLITES: "satellites", REGISTER: "register",
}
KNOWN_TYPES: Final = frozenset(TYPE_NAMES)

# ---- scales (raw / 32768 * full scale); all are exact binary fractions ---------------
ACCEL_G_PER_LSB: Final = 16.0 / 32768.0
RATE_DPS_PER_LSB: Final = 2000.0 / 32768.0
ANGLE_DEG_PER_LSB: Final = 180.0 / 32768.0
QUAT_PER_LSB: Final = 1.0 / 32768.0
TEMP_LSB_PER_C: Final = 100  # signed raw / 100 = degrees Celsius

# ---- registers ------------------------------------------------------------------------
REG_SAVE: Final = 0x00
REG_CALSW: Final = 0x01
REG_RSW: Final = 0x02
REG_RRATE: Final = 0x03
REG_BAUD: Final = 0x04
REG_READ: Final = 0x27
REG_KEY: Final = 0x69
UNLOCK_KEY: Final = 0xB588
UNLOCK_WINDOW_S: Final = 10.0

SAVE_PARAMS: Final = 0x0000
SAVE_FACTORY_RESET: Final = 0x0001
SAVE_RESTART: Final = 0x00FF

# CALSW values
CAL_NORMAL: Final = 0x00
CAL_ACCEL: Final = 0x01
CAL_MAG: Final = 0x02
CAL_HEIGHT_ZERO: Final = 0x03
CAL_YAW_ZERO: Final = 0x04
CAL_MAG_SPHERE: Final = 0x07
CAL_ANGLE_REFERENCE: Final = 0x08
CAL_MAG_DUAL_PLANE: Final = 0x09
CALIBRATIONS: Final[dict[str, int]] = {
    "normal": CAL_NORMAL, "accel": CAL_ACCEL, "mag": CAL_MAG, "height-zero": CAL_HEIGHT_ZERO,
    "yaw-zero": CAL_YAW_ZERO, "mag-sphere": CAL_MAG_SPHERE, "angle-reference": CAL_ANGLE_REFERENCE,
    "mag-dual-plane": CAL_MAG_DUAL_PLANE,
}

# RSW output-content bits: name -> (bit, frame type)
CONTENT_BITS: Final[dict[str, tuple[int, int]]] = {
    "time": (0, TIME), "accel": (1, ACCEL), "rate": (2, RATE), "angles": (3, ANGLES),
    "mag": (4, MAG), "port": (5, PORT), "pressure": (6, PRESSURE), "lonlat": (7, LONLAT),
    "gps": (8, GPS), "quaternion": (9, QUATERNION), "satellites": (10, SATELLITES),
}
CONTENT_NAMES: Final = tuple(CONTENT_BITS)
DEFAULT_RSW: Final = 0x001E  # accel, rate, angles, mag (factory default)

# RRATE codes -> output rate in Hz (0 = no output, -1 = one frame set on request)
RATE_CODES: Final[dict[int, float]] = {
    0x01: 0.2, 0x02: 0.5, 0x03: 1.0, 0x04: 2.0, 0x05: 5.0, 0x06: 10.0, 0x07: 20.0,
    0x08: 50.0, 0x09: 100.0, 0x0A: 125.0, 0x0B: 200.0, 0x0C: -1.0, 0x0D: 0.0,
}
DEFAULT_RRATE: Final = 0x06
RATES_HZ: Final = tuple(sorted(v for v in RATE_CODES.values() if v > 0))

# BAUD codes -> bit/s
BAUD_CODES: Final[dict[int, int]] = {
    0x00: 2400, 0x01: 4800, 0x02: 9600, 0x03: 19200, 0x04: 38400, 0x05: 57600,
    0x06: 115200, 0x07: 230400, 0x08: 460800, 0x09: 921600,
}
DEFAULT_BAUD_CODE: Final = 0x02
BAUDS: Final = tuple(BAUD_CODES.values())

BITS_PER_BYTE: Final = 10  # 8N1: start + 8 data + stop


def rsw_from_content(names: tuple[str, ...] | list[str]) -> int:
    """The RSW register value that enables the named outputs."""
    value = 0
    for n in names:
        if n not in CONTENT_BITS:
            raise ValueError(f"unknown JY901 output {n!r}; choose from {', '.join(CONTENT_NAMES)}")
        value |= 1 << CONTENT_BITS[n][0]
    return value


def content_from_rsw(rsw: int) -> tuple[str, ...]:
    """The output names an RSW value enables, in register-bit order."""
    return tuple(n for n, (bit, _) in CONTENT_BITS.items() if rsw >> bit & 1)


def rate_code(rate_hz: float) -> int:
    """The RRATE code of an output rate (one of :data:`RATES_HZ`)."""
    for code, hz in RATE_CODES.items():
        if hz == rate_hz and hz > 0:
            return code
    raise ValueError(f"JY901 output rate {rate_hz!r} Hz is not one the device has; use one of "
                     + ", ".join(f"{r:g}" for r in RATES_HZ))


def baud_code(baud: int) -> int:
    """The BAUD code of a bit rate (one of :data:`BAUDS`)."""
    for code, b in BAUD_CODES.items():
        if b == baud:
            return code
    raise ValueError(f"JY901 baud rate {baud!r} is not one the device has; use one of "
                     + ", ".join(str(b) for b in BAUDS))


def frames_per_s(baud: int) -> float:
    """How many 11-byte frames the UART carries per second at ``baud`` (8N1)."""
    return baud / (BITS_PER_BYTE * FRAME_LEN)
