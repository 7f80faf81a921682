"""The fault-spec grammar: ``NAME@START[+DURATION][:PARAMS]``.

::

    spec      = name "@" start [ "+" duration ] [ ":" params ]
    start     = time        seconds of simulated time from the start of the run
    duration  = time        how long the fault stays on; without it, to the end of the run
    time      = number [ "s" | "ms" ]          2, 2.5, 0.25s, 250ms
    params    = item { "," item }
    item      = value | key "=" value          a bare value is the fault's main parameter

Examples: ``imu-unplug@2+1`` (unplug the peduncle IMU at 2 s, replug at 3 s),
``imu-garbage@2+0.5:256`` (bursts of 256 random bytes for half a second),
``imu-drop@1:p=0.2,port=imu_fluke``, ``motor-delay@3+1.5:ms=20``,
``task-overrun@4+0.1:us=3000``, ``can-bus-off@5``.

Parsing checks only the shape; :mod:`sim_hal.faults.catalog` checks the name
and the parameters against what each fault accepts.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass


class FaultSpecError(ValueError):
    """A ``--fault`` spec that cannot be used; the message says how to write it."""


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """One scheduled fault: ``name`` on at ``start_s`` for ``duration_s`` (None: to the end)."""

    name: str
    start_s: float
    duration_s: float | None = None
    params: tuple[tuple[str, str], ...] = ()
    text: str = ""

    @property
    def end_s(self) -> float | None:
        return None if self.duration_s is None else self.start_s + self.duration_s

    def param(self, key: str) -> str | None:
        for k, v in self.params:
            if k == key:
                return v
        return None

    def __str__(self) -> str:
        return self.text or format_spec(self)


GRAMMAR = "NAME@START[+DURATION][:VALUE | :KEY=VALUE,...] (times in s, or with an 's'/'ms' suffix)"
_NAME = re.compile(r"[a-z][a-z0-9-]*\Z")
_TIME = re.compile(r"(?P<num>[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?P<unit>ms|s)?\Z")
_KEY = re.compile(r"[a-z_][a-z0-9_]*\Z")
MAIN = ""  # the key of a bare value: the fault's main parameter


def parse_time_s(text: str, what: str, spec: str) -> float:
    m = _TIME.match(text.strip())
    if m is None:
        raise FaultSpecError(f"fault {spec!r}: {what} {text!r} is not a time; write seconds (2, 0.5, 1.5s) "
                             f"or milliseconds (250ms). Form: {GRAMMAR}")
    value = float(m.group("num"))
    if m.group("unit") == "ms":
        value /= 1000.0
    if not math.isfinite(value):
        raise FaultSpecError(f"fault {spec!r}: {what} must be finite")
    return value


def parse_spec(text: str) -> FaultSpec:
    """Parse one ``--fault`` argument; :class:`FaultSpecError` says what is wrong."""
    raw = text.strip()
    head, sep, rest = raw.partition("@")
    if not sep:
        raise FaultSpecError(f"fault {text!r} has no '@START'; write it as {GRAMMAR}, e.g. imu-unplug@2+1")
    name = head.strip()
    if not _NAME.match(name):
        raise FaultSpecError(f"fault {text!r}: {name!r} is not a fault name (lower-case words joined by '-'); "
                             "'caudal run --list-faults' lists them")
    timing, colon, ptext = rest.partition(":")
    start_txt, plus, dur_txt = timing.partition("+")
    start_s = parse_time_s(start_txt, "start", text)
    duration_s = None
    if plus:
        duration_s = parse_time_s(dur_txt, "duration", text)
        if duration_s <= 0:
            raise FaultSpecError(f"fault {text!r}: the duration must be > 0; leave out '+DURATION' "
                                 "for a fault that stays on to the end of the run")
    params: list[tuple[str, str]] = []
    if colon:
        if not ptext.strip():
            raise FaultSpecError(f"fault {text!r}: nothing after ':'; give a value or KEY=VALUE pairs")
        for i, item in enumerate(ptext.split(",")):
            key, eq, value = item.partition("=")
            if not eq:
                if i != 0:
                    raise FaultSpecError(f"fault {text!r}: {item!r} needs a KEY= (only the first parameter "
                                         "may be a bare value, the fault's main parameter)")
                key, value = MAIN, item
            key, value = key.strip(), value.strip()
            if key != MAIN and not _KEY.match(key):
                raise FaultSpecError(f"fault {text!r}: {key!r} is not a parameter name")
            if not value:
                raise FaultSpecError(f"fault {text!r}: parameter {key or 'value'!r} is empty")
            if any(k == key for k, _ in params):
                raise FaultSpecError(f"fault {text!r}: parameter {key or 'value'!r} is given twice")
            params.append((key, value))
    return FaultSpec(name=name, start_s=start_s, duration_s=duration_s, params=tuple(params), text=raw)


def format_spec(spec: FaultSpec) -> str:
    out = f"{spec.name}@{spec.start_s:g}"
    if spec.duration_s is not None:
        out += f"+{spec.duration_s:g}"
    if spec.params:
        out += ":" + ",".join(v if k == MAIN else f"{k}={v}" for k, v in spec.params)
    return out
