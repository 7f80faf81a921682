"""The MFC fish's spine from its two strains (seed 001, eqs. 5-10).

Three segments, clamped at the head: bimorph I, an arc of length L and
curvature ε1/b (radius r1 = b/ε1); a straight passive part of length z;
bimorph II, an arc of length L and curvature ε2/b, tangent to the straight
part. The point at arc length ``l`` is

* ``0 <= l <= L``: ``(r1 sin α, r1 (1 - cos α))``, ``α = l / r1`` (eq. 5);
* ``L < l <= L + z``: ``R(β) (l - L, 0) + P(L)``, ``β = L / r1`` (eq. 6);
* ``l > L + z``: ``R(β) (x'' + z, y'') + P(L)``, with ``(x'', y'')`` the arc
  of bimorph II at ``γ = (l - L - z) / r2`` (eq. 7).

Written with the curvature ``κ = ε/b`` instead of the radius and with
``sin α / κ = l·sinc α`` and ``(1 - cos α)/κ = l·sin(α/2)·sinc(α/2)``, so that
ε = 0 (a straight segment, r = ∞) is an ordinary input, exact and NaN-free.
The gauges give the strains by eq. 9: ``ε_i = k_i (u_i - u_off,i)``.
Functions take numpy arrays and broadcast (markers × tests for the fit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True, slots=True)
class SpineGeometry:
    segment_mm: float = 85.0  # L
    passive_mm: float = 18.0  # z
    b_mm: float = 1.45

    @property
    def length_mm(self) -> float:
        return 2.0 * self.segment_mm + self.passive_mm


@dataclass(frozen=True, slots=True)
class GaugeParams:
    """P = {k1, k2, u_off1, u_off2} of eq. 10."""

    k1_per_v: float = 0.0029
    u_off1_v: float = 1.4464
    k2_per_v: float = 0.0025
    u_off2_v: float = 1.6156

    def strains(self, u1_v: ArrayLike, u2_v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Eq. 9."""
        return (self.k1_per_v * (np.asarray(u1_v, dtype=float) - self.u_off1_v),
                self.k2_per_v * (np.asarray(u2_v, dtype=float) - self.u_off2_v))


def _sinc(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """sin(a)/a, 1 at a = 0."""
    return np.sinc(a / np.pi)


def _arc(s: NDArray[np.float64], kappa: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    a = kappa * s
    return s * _sinc(a), s * np.sin(0.5 * a) * _sinc(0.5 * a)


def spine_xy(l_mm: ArrayLike, eps1: ArrayLike, eps2: ArrayLike,
             geom: SpineGeometry = SpineGeometry()) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(x, y) in mm of the spine points at arc lengths ``l_mm`` (eq. 8); broadcasts.

    ``l`` is clipped to 0..2L+z (the spine ends at the tip of bimorph II).
    """
    L, z = geom.segment_mm, geom.passive_mm
    l = np.clip(np.asarray(l_mm, dtype=float), 0.0, geom.length_mm)
    k1 = np.asarray(eps1, dtype=float) / geom.b_mm
    k2 = np.asarray(eps2, dtype=float) / geom.b_mm
    beta = k1 * L
    cb, sb = np.cos(beta), np.sin(beta)
    xL, yL = _arc(np.asarray(L, dtype=float), k1)
    # segment I
    x1, y1 = _arc(np.minimum(l, L), k1)
    # segment II (straight), and III (arc of bimorph II) in the frame rotated by beta
    s2 = np.clip(l - L, 0.0, z)
    s3 = np.clip(l - L - z, 0.0, L)
    x3, y3 = _arc(s3, k2)
    u = s2 + x3  # x'' + z where s3 > 0, l - L on the straight part
    v = y3
    xo = xL + cb * u - sb * v
    yo = yL + sb * u + cb * v
    on_one = l <= L
    return np.where(on_one, x1, xo) + 0.0 * k2, np.where(on_one, y1, yo) + 0.0 * k2  # + 0*k2: the full broadcast shape


def _sinc_f(a: float) -> float:
    return 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a


def spine_points(l_mm: list[float], eps1: float, eps2: float,
                 geom: SpineGeometry = SpineGeometry()) -> list[tuple[float, float]]:
    """:func:`spine_xy` for one pair of strains, in plain floats (the 1 kHz task's path).

    Same equations; about four times faster than numpy for a handful of points.
    """
    L, z, total = geom.segment_mm, geom.passive_mm, geom.length_mm
    k1, k2 = eps1 / geom.b_mm, eps2 / geom.b_mm
    beta = k1 * L
    cb, sb = math.cos(beta), math.sin(beta)
    xL, yL = L * _sinc_f(beta), L * math.sin(0.5 * beta) * _sinc_f(0.5 * beta)
    out = []
    for l in l_mm:
        l = min(max(l, 0.0), total)
        if l <= L:
            a = k1 * l
            out.append((l * _sinc_f(a), l * math.sin(0.5 * a) * _sinc_f(0.5 * a)))
            continue
        s2 = min(l - L, z)
        s3 = min(max(l - L - z, 0.0), L)
        g = k2 * s3
        u = s2 + s3 * _sinc_f(g)
        v = s3 * math.sin(0.5 * g) * _sinc_f(0.5 * g)
        out.append((xL + cb * u - sb * v, yL + sb * u + cb * v))
    return out


def rotations_deg(eps1: ArrayLike, eps2: ArrayLike, geom: SpineGeometry = SpineGeometry()) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The rotation of each bimorph segment, β = L ε1 / b and L ε2 / b, degrees."""
    return (np.degrees(np.asarray(eps1, dtype=float) * geom.segment_mm / geom.b_mm),
            np.degrees(np.asarray(eps2, dtype=float) * geom.segment_mm / geom.b_mm))


def tip_heading_deg(eps1: float, eps2: float, geom: SpineGeometry = SpineGeometry()) -> float:
    """Direction of the spine at its tip relative to the head's axis, degrees."""
    r1, r2 = rotations_deg(eps1, eps2, geom)
    return float(r1 + r2)
