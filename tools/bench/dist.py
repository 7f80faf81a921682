"""Distributions of timing samples: the quantiles the benchmark reports, from samples or a histogram."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

QUANTILES: tuple[tuple[str, float], ...] = (("p50", 0.50), ("p99", 0.99), ("p99_9", 0.999))


def _rank(n: int, q: float) -> int:
    """0-based index of the q-quantile of n sorted samples (nearest rank)."""
    return min(n - 1, max(0, math.ceil(q * n) - 1))


def summarize(samples: Sequence[float], digits: int = 2) -> dict[str, float | int | None]:
    """count, p50, p99, p99.9, max and mean of ``samples`` (nearest-rank quantiles)."""
    n = len(samples)
    if n == 0:
        return {"count": 0, **{k: None for k, _ in QUANTILES}, "max": None, "mean": None}
    s = sorted(samples)
    out: dict[str, float | int | None] = {"count": n}
    for key, q in QUANTILES:
        out[key] = round(s[_rank(n, q)], digits)
    out["max"] = round(s[-1], digits)
    out["mean"] = round(sum(s) / n, digits)
    return out


def summarize_histogram(counts: Mapping[int, int], overflows: int = 0, max_value: float | None = None,
                        digits: int = 2) -> dict[str, float | int | None]:
    """The same figures from a histogram of whole units (``counts[value] = samples``).

    ``overflows`` are samples beyond the histogram's range: they count in the
    ranks and sit at ``max_value`` (which must then be given).
    """
    n = sum(counts.values()) + overflows
    if n == 0:
        return {"count": 0, **{k: None for k, _ in QUANTILES}, "max": None, "mean": None}
    keys = sorted(counts)
    top = max_value if max_value is not None else (keys[-1] if keys else 0.0)
    out: dict[str, float | int | None] = {"count": n}
    for key, q in QUANTILES:
        r = _rank(n, q)
        seen = 0
        value: float = top
        for k in keys:
            seen += counts[k]
            if seen > r:
                value = float(k)
                break
        out[key] = round(value, digits)
    out["max"] = round(float(top), digits)
    in_range = sum(k * c for k, c in counts.items())
    out["mean"] = round((in_range + overflows * float(top)) / n, digits)
    return out
