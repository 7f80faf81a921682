"""Values and errors of the HT-S-6025 driver: what it knows of the motor, and what went wrong."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields
from operator import attrgetter
from typing import Any


class MotorError(Exception):
    """Base of the motor driver's errors; every message says what to do."""


class MotorBusError(MotorError):
    """A frame could not be sent (bus down, no acknowledge, adapter gone)."""


class MotorNotAnsweringError(MotorError):
    """No reply within the time asked for."""


class MotorCommandError(MotorError, ValueError):
    """A command that cannot be sent as asked (not finite, origin outside the bounds...)."""


class MotorStateError(MotorError):
    """A command that needs something the driver does not have yet (a position, motor off...)."""


@dataclass(frozen=True, slots=True)
class MotorState:
    """The latest the motor told us; output angles and speeds (after the gear). None = not yet read."""

    angle_deg: float | None = None
    speed_rpm: float | None = None
    single_turn_counts: int | None = None
    multi_turn_counts: int | None = None
    voltage_v: float | None = None
    current_a: float | None = None
    temperature_c: float | None = None
    fault_code: int | None = None
    run_state: int | None = None
    loop_speed_rpm: float | None = None
    origin_ok: bool | None = None
    position_ns: int | None = None  # when the latest position reply was read
    position_request_ns: int | None = None  # when the request it answered was sent
    status_ns: int | None = None


_STATE_FIELDS = tuple(f.name for f in fields(MotorState))
_STATE_INDEX = {n: i for i, n in enumerate(_STATE_FIELDS)}
_state_values = attrgetter(*_STATE_FIELDS)


def replace_state(s: MotorState, **kw: Any) -> MotorState:
    """``dataclasses.replace(s, **kw)``, 1.7x faster (the driver takes a reply per motor period through it)."""
    v = list(_state_values(s))
    for name, value in kw.items():
        v[_STATE_INDEX[name]] = value
    return MotorState(*v)


@dataclass(frozen=True, slots=True)
class Reply:
    """One reply read by :meth:`HtMotor.poll`: ``latency_ns`` is None when no request was waiting for it."""

    command: str
    values: dict[str, Any]
    rx_ns: int
    latency_ns: int | None


@dataclass(frozen=True, slots=True)
class DriverFault:
    """A condition the driver sees: ``name`` is stable, ``detail`` says what, ``fix`` what to do."""

    name: str
    detail: str
    fix: str

    def __str__(self) -> str:
        return f"{self.detail}. {self.fix}"


class LatencyStats:
    """Reply latencies: count, min, max, mean, and quantiles over the last ``keep`` replies."""

    __slots__ = ("count", "total_ns", "min_ns", "max_ns", "last_ns", "_recent")

    def __init__(self, keep: int = 4096) -> None:
        self.count = 0
        self.total_ns = 0
        self.min_ns: int | None = None
        self.max_ns = 0
        self.last_ns: int | None = None
        self._recent: deque[int] = deque(maxlen=keep)

    def add(self, ns: int) -> None:
        self.count += 1
        self.last_ns = ns
        self.total_ns += ns
        self.max_ns = max(self.max_ns, ns)
        self.min_ns = ns if self.min_ns is None else min(self.min_ns, ns)
        self._recent.append(ns)

    def quantile_us(self, q: float) -> float:
        if not self._recent:
            return 0.0
        s = sorted(self._recent)
        return s[min(len(s) - 1, int(q * len(s)))] / 1e3

    def as_dict(self) -> dict[str, float]:
        return {
            "latency_us_p50": round(self.quantile_us(0.5), 1),
            "latency_us_p99": round(self.quantile_us(0.99), 1),
            "latency_us_max": round(self.max_ns / 1e3, 1),
            "latency_us_mean": round(self.total_ns / self.count / 1e3, 1) if self.count else 0.0,
        }
