"""The shape of a declarative motor protocol table (no protocol knowledge here).

A protocol is a list of :class:`Command` rows, each with the fields of its
request and of its reply, packed back to back in the CAN data field in the
protocol's byte order. A field has a ``struct`` format letter and a scale
(physical value = raw x scale), after ODrive's ``cansimple`` table. The
Haitai HT table is :mod:`drivers.htmotor.protocol`; another motor family is
one new module that builds a :class:`Protocol` with the same command names.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

#: struct letters allowed in a field, and whether they are signed
FORMATS: dict[str, bool] = {"B": False, "b": True, "H": False, "h": True, "I": False, "i": True}


@dataclass(frozen=True, slots=True)
class Field:
    """One value in a frame: ``raw`` packed with ``fmt``, physical = raw x ``scale``."""

    name: str
    fmt: str
    scale: float = 1.0
    unit: str = ""
    doc: str = ""
    #: raw value -> name, for enumerations (fault codes, run states)
    choices: tuple[tuple[int, str], ...] = ()

    def __post_init__(self) -> None:
        if self.fmt not in FORMATS:
            raise ValueError(f"field {self.name}: format {self.fmt!r} is not one of {', '.join(FORMATS)}")
        if not self.scale > 0:
            raise ValueError(f"field {self.name}: scale must be > 0, got {self.scale}")

    @property
    def size(self) -> int:
        return struct.calcsize(self.fmt)

    @property
    def signed(self) -> bool:
        return FORMATS[self.fmt]

    @property
    def raw_range(self) -> tuple[int, int]:
        bits = 8 * self.size
        return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if self.signed else (0, (1 << bits) - 1)

    @property
    def integer(self) -> bool:
        """Decoded as an int (scale 1), else as a float."""
        return self.scale == 1.0


@dataclass(frozen=True, slots=True)
class Command:
    """A command code with its request and reply layouts."""

    name: str
    code: int
    request: tuple[Field, ...]
    reply: tuple[Field, ...]
    doc: str = ""
    #: whether the device replies at all
    replies: bool = True

    @property
    def request_dlc(self) -> int:
        return sum(f.size for f in self.request)

    @property
    def reply_dlc(self) -> int:
        return sum(f.size for f in self.reply)


@dataclass(frozen=True, slots=True)
class Protocol:
    """A motor protocol: how ids are built, byte order, and the command table."""

    name: str
    commands: tuple[Command, ...]
    #: arbitration id = (command code << id_shift) | motor_id
    id_shift: int
    byte_order: str = "<"
    counts_per_rev: int = 16384
    bitrate: int = 1_000_000
    doc: str = ""
    #: fault code -> what it means and what to do
    fault_codes: tuple[tuple[int, str], ...] = ()
    _by_name: dict[str, Command] = field(default_factory=dict, compare=False, repr=False)
    _by_code: dict[int, Command] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for c in self.commands:
            if c.name in self._by_name or c.code in self._by_code:
                raise ValueError(f"protocol {self.name}: command {c.name} (0x{c.code:02X}) is in the table twice")
            for layout, what in ((c.request, "request"), (c.reply, "reply")):
                if sum(f.size for f in layout) > 8:
                    raise ValueError(f"protocol {self.name}: {c.name} {what} is longer than 8 bytes")
            if (c.code << self.id_shift) | self.max_motor_id > 0x7FF:
                raise ValueError(f"protocol {self.name}: {c.name} does not fit an 11-bit id")
            self._by_name[c.name] = c
            self._by_code[c.code] = c

    @property
    def max_motor_id(self) -> int:
        return (1 << self.id_shift) - 1

    def command(self, name: str) -> Command:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"protocol {self.name} has no command {name!r}; "
                           f"commands are {', '.join(self._by_name)}") from None

    def by_code(self, code: int) -> Command | None:
        return self._by_code.get(code)

    def arbitration_id(self, code: int, motor_id: int) -> int:
        return (code << self.id_shift) | motor_id

    def split_id(self, arbitration_id: int) -> tuple[int, int]:
        """(command code, motor id) of an arbitration id."""
        return arbitration_id >> self.id_shift, arbitration_id & self.max_motor_id

    def fault_text(self, code: int) -> str:
        for c, text in self.fault_codes:
            if c == code:
                return text
        return f"unknown fault code {code} (not in the {self.name} table; see the motor's manual)"
