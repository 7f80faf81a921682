"""Topic values as JSON: exact, stable, and the same in a run and in its replay.

A topic's value is a frozen dataclass of numbers, strings, tuples and nested
dataclasses (``docs/DEVELOPING.md``). :func:`encode_value` turns it into plain
JSON values; floats keep their ``repr`` (JSON round-trips them exactly; NaN and the
infinities, which JSON has not, become the strings ``"NaN"``, ``"Infinity"``,
``"-Infinity"``), so two runs that publish the same values produce the same bytes. The dataclass's field names are kept, so a log
reads with ``jq`` and plots look fields up by name.
"""
from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Callable
from operator import attrgetter
from typing import Any

import orjson

_PLAIN = (int, bool, str, type(None))  # exact types: JSON as they are (an IntEnum is not one)


def _float(x: float) -> float | str:
    """A float as JSON can hold it: the number, or the name of a non-finite one (JSON has no NaN)."""
    if x - x == 0.0:  # finite (inf - inf and nan - nan are nan)
        return x
    return "NaN" if x != x else ("Infinity" if x > 0 else "-Infinity")


Encoder = Callable[[Any], Any]

#: each type's encoder, made at its first value: what to do with a value depends only on its type (but for the
#: last resorts, numpy's ``tolist`` and the ``repr``: :func:`_other`, asked again each time)
_ENCODERS: dict[type, Encoder] = {}


def encode_value(v: Any) -> Any:
    """A JSON-ready form of ``v`` (dataclass -> dict of its fields, tuple -> list...)."""
    enc = _ENCODERS.get(type(v))
    if enc is None:
        enc = _encoder_for(type(v))
    return enc(v)


def _encoder_for(t: type) -> Encoder:
    """The encoder of a type's values, cached (the writer thread meets the same few types every tick)."""
    enc: Encoder
    if t in _PLAIN:
        enc = _same
    elif t is float:
        enc = _float
    elif dataclasses.is_dataclass(t):
        enc = _dataclass_encoder(t)
    elif issubclass(t, enum.Enum):
        enc = _enum
    elif issubclass(t, int):  # subclasses (bool has none): as the base type
        enc = int
    elif issubclass(t, float):  # numpy's float64 is a float
        enc = _float_sub
    elif issubclass(t, str):
        enc = str
    elif issubclass(t, (tuple, list)):
        enc = _sequence
    elif issubclass(t, dict):
        enc = _mapping
    elif issubclass(t, (bytes, bytearray, memoryview)):
        enc = _hex
    else:
        return _other
    _ENCODERS[t] = enc
    return enc


def _dataclass_encoder(t: type) -> Encoder:
    names = tuple(f.name for f in dataclasses.fields(t))
    if not names:
        return lambda v: {}
    get = attrgetter(*names)
    if len(names) == 1:
        return lambda v: {names[0]: encode_value(get(v))}

    def enc(v: Any) -> dict[str, Any]:
        out = {}
        for n, x in zip(names, get(v)):  # the fields' values in one C call; floats and plain values inline
            tx = type(x)
            if tx is float:
                out[n] = x if x - x == 0.0 else _float(x)
            elif tx in _PLAIN:
                out[n] = x
            else:
                out[n] = encode_value(x)
        return out

    return enc


def _same(v: Any) -> Any:
    return v


def _enum(v: enum.Enum) -> Any:
    return encode_value(v.value)


def _float_sub(v: float) -> float | str:
    return _float(float(v))


def _sequence(v: tuple[Any, ...] | list[Any]) -> list[Any]:
    return [x if type(x) is float and x - x == 0.0 else encode_value(x) for x in v]


def _mapping(v: dict[Any, Any]) -> dict[str, Any]:
    return {str(k): encode_value(x) for k, x in v.items()}


def _hex(v: bytes | bytearray | memoryview) -> str:
    return bytes(v).hex()


def _other(v: Any) -> Any:
    if hasattr(v, "tolist"):  # numpy scalars and arrays
        return encode_value(v.tolist())
    # anything else: its repr (flagged, so a reader knows it is not a number)
    return {"__repr__": repr(v)}


def dumps(obj: Any) -> str:
    """Compact JSON, one line, deterministic (an encoded value has no NaN left: plain JSON)."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


#: the same JSON as :func:`dumps`, as UTF-8 bytes, by orjson (the writer thread's hot path: 5-10x faster; floats in
#: their shortest exact form, so they read back to the bit). orjson's own function: no Python call around it.
dumps_bytes = orjson.dumps


def canonical(obj: Any) -> str:
    """One text per value whatever its keys' order: what a run and its replay are compared by."""
    return json.dumps(obj, separators=(",", ":"), sort_keys=True, allow_nan=False)


_NAMED = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def flatten(v: Any, prefix: str = "") -> dict[str, float]:
    """Numeric leaves of an encoded value by dotted path (``state.x1``, ``rates_dps.0``)."""
    out: dict[str, float] = {}
    if isinstance(v, bool):
        out[prefix or "value"] = float(v)
    elif is_number(v):
        out[prefix or "value"] = float(v)
    elif isinstance(v, str) and v in _NAMED:
        out[prefix or "value"] = _NAMED[v]
    elif isinstance(v, dict):
        if "__repr__" in v:
            return out
        for k, x in v.items():
            out.update(flatten(x, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(v, list) and len(v) <= 16:  # long lists (spine points) are not series
        for i, x in enumerate(v):
            out.update(flatten(x, f"{prefix}.{i}" if prefix else str(i)))
    return out


def first_difference(a: Any, b: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """The first (path, a, b) where two encoded values differ, or None when equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                return (f"{path}.{k}" if path else k, a.get(k, "<absent>"), b.get(k, "<absent>"))
            d = first_difference(a[k], b[k], f"{path}.{k}" if path else k)
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{path}[{i}]")
            if d is not None:
                return d
        if len(a) != len(b):
            return (f"{path} (length)", len(a), len(b))
        return None
    if is_number(a) and is_number(b) and isinstance(a, float) and isinstance(b, float):
        if (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b)):
            return None
        return (path, a, b)
    if type(a) is not type(b) or a != b:
        return (path, a, b)
    return None
