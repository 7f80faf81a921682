"""The link budget: which rate each stream gets, and a byte bucket that enforces it.

:func:`plan_rates` starts from the rates the streams ask for and, while their
bytes per second exceed the stream budget, lowers the *last* stream of the
priority list to ``min_rate_hz``, then the one before, and so on; if all are at
their floor and it still does not fit, it turns streams off from the end. The
heartbeat is never lowered. A faster link therefore gets the asked-for rates.

:class:`ByteBucket` is a token bucket over everything written (streams and
replies): it fills at ``rate_bps`` up to ``capacity`` bytes; a frame goes out
only when the bucket holds its whole length. With ``rate = budget - capacity``
no one-second window carries more than ``budget`` bytes.
"""
from __future__ import annotations

from dataclasses import dataclass

HEADER_LEN = 10  # MAVLink 2
CRC_LEN = 2
SIGNATURE_LEN = 13


def frame_len(payload_len: int, signed: bool) -> int:
    return HEADER_LEN + payload_len + CRC_LEN + (SIGNATURE_LEN if signed else 0)


@dataclass(frozen=True, slots=True)
class StreamPlan:
    rates_hz: dict[str, float]
    asked_hz: dict[str, float]
    stream_budget_bps: float  # bytes per second
    planned_bps: float
    lowered: tuple[str, ...]  # streams below what they asked for, last priority first
    off: tuple[str, ...]  # streams turned off to fit


def plan_rates(asked_hz: dict[str, float], frame_bytes: dict[str, int], priority: tuple[str, ...],
               budget_bps: float, min_rate_hz: float, fixed: tuple[str, ...] = ("heartbeat",)) -> StreamPlan:
    """Rates for the streams in ``frame_bytes`` (the available ones) that fit ``budget_bps``."""
    order = [n for n in priority if n in frame_bytes]
    rates = {n: max(0.0, asked_hz.get(n, 0.0)) for n in order}
    total = sum(rates[n] * frame_bytes[n] for n in order)
    lowered: list[str] = []
    off: list[str] = []
    movable = [n for n in reversed(order) if n not in fixed]
    for n in movable:
        if total <= budget_bps:
            break
        floor = min(min_rate_hz, rates[n])
        cut = min(rates[n] - floor, (total - budget_bps) / frame_bytes[n])
        if cut > 0:
            rates[n] -= cut
            total -= cut * frame_bytes[n]
            lowered.append(n)
    for n in movable:
        if total <= budget_bps * (1 + 1e-9):
            break
        if rates[n] > 0:
            total -= rates[n] * frame_bytes[n]
            rates[n] = 0.0
            off.append(n)
    return StreamPlan(rates_hz=rates, asked_hz={n: asked_hz.get(n, 0.0) for n in order},
                      stream_budget_bps=budget_bps, planned_bps=max(0.0, total),
                      lowered=tuple(n for n in lowered if n not in off), off=tuple(off))


class ByteBucket:
    """Token bucket in bytes, on the tick's clock (``now_ns``)."""

    __slots__ = ("rate_bps", "capacity", "tokens", "_t_ns")

    def __init__(self, rate_bps: float, capacity: float) -> None:
        if rate_bps <= 0 or capacity <= 0:
            raise ValueError(f"a byte bucket needs rate > 0 and capacity > 0, got {rate_bps}, {capacity}")
        self.rate_bps = rate_bps
        self.capacity = capacity
        self.tokens = capacity
        self._t_ns: int | None = None

    def refill(self, now_ns: int) -> None:
        if self._t_ns is not None and now_ns > self._t_ns:
            self.tokens = min(self.capacity, self.tokens + self.rate_bps * (now_ns - self._t_ns) / 1e9)
        self._t_ns = now_ns if self._t_ns is None else max(self._t_ns, now_ns)

    def take(self, n: int) -> bool:
        if n > self.tokens:
            return False
        self.tokens -= n
        return True


class WindowMeter:
    """Bytes per whole second of the tick clock: the largest second and the mean."""

    __slots__ = ("_sec", "_count", "max_bps", "total", "t0_ns", "last_ns")

    def __init__(self) -> None:
        self._sec: int | None = None
        self._count = 0
        self.max_bps = 0
        self.total = 0
        self.t0_ns: int | None = None
        self.last_ns = 0

    def add(self, n: int, now_ns: int) -> None:
        if self.t0_ns is None:
            self.t0_ns = now_ns
        sec = (now_ns - self.t0_ns) // 1_000_000_000
        if sec != self._sec:
            if self._sec is not None:
                self.max_bps = max(self.max_bps, self._count)
            self._sec, self._count = sec, 0
        self._count += n
        self.total += n
        self.last_ns = now_ns

    @property
    def peak_bps(self) -> int:
        """The busiest whole second so far (the current one included)."""
        return max(self.max_bps, self._count)

    def mean_bps(self, now_ns: int) -> float:
        if self.t0_ns is None or now_ns <= self.t0_ns:
            return 0.0
        return self.total / ((now_ns - self.t0_ns) / 1e9)
