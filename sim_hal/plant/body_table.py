"""The peduncle's loads and the tip's motion, tabulated against the bend once.

Every load on the peduncle's sections (:mod:`sim_hal.plant.tank`) is, for a given
bend ``theta``, a sum of three shapes in the bend's rates: cross-flow drag goes
with ``theta' |theta'|``, the centripetal parts of added mass and inertia with
``theta'^2``, the tangential ones with ``theta''``; the net weight is constant. So
each (force x, force z, moment about the spine's base) is
``P(theta) theta'|theta'| + Q(theta) theta'^2 + R(theta) theta'' + C(theta)``, and the
tip's position, velocity per ``theta'`` and acceleration per ``theta'^2`` are
functions of ``theta`` alone. The same shapes projected on each section's velocity per
``theta'`` (virtual work) give the generalized force on the bend: what drives the
spine's one degree of freedom (its ``R`` the sections' inertia with their added mass, on
the mass side of the spine's equation). They are computed exactly (:mod:`sim_hal.plant.spine_path`)
on a grid of 0.02 deg and read by linear interpolation (relative error ~1e-8): a
step costs one row lookup instead of a dozen array operations.
"""
from __future__ import annotations

import math
import numpy as np
from numpy.typing import NDArray

from sim_hal.plant.spine_path import arc_shape

_STEP_RAD = math.radians(0.1)
_MAX_RAD = math.radians(135.0)  # past the workspace (theta <= 90 deg) with room

# columns: 0-5 the tip: dx, dz, vx and vz per theta', ax and az per theta'^2 (plus v per theta' times theta'');
# 6-17 (P, Q, R, C) x (fx, fz, moment) of water + inertia + weight; 18-20 (P, Q, R) of the water's moment alone;
# 21-24 (P, Q, R, C) of the generalized force on the bend (water + inertia + weight, by virtual work)
N_COLS = 25
GEN = 21


def _columns(theta: NDArray[np.float64], s: NDArray[np.float64], length: float, drag: NDArray[np.float64],
             added: NDArray[np.float64], mass: NDArray[np.float64], weight_each: float) -> NDArray[np.float64]:
    k = s / length
    u = theta[:, None] * k[None, :]
    g1, g2, d1, d2, dd1, dd2 = arc_shape(u)
    sk, skk = s * k, s * k * k
    px, pz = s * g1, s * g2
    avx, avz = sk * d1, sk * d2       # velocity per theta'
    bx, bz = skk * dd1, skk * dd2     # acceleration per theta'^2
    sn, cs = np.sin(u), np.cos(u)
    an = -avx * sn + avz * cs
    at = avx * cs + avz * sn
    bn = -bx * sn + bz * cs
    out = np.empty((len(theta), N_COLS))
    out[:, 0], out[:, 1] = px[:, -1], pz[:, -1]
    out[:, 2], out[:, 3] = avx[:, -1], avz[:, -1]
    out[:, 4], out[:, 5] = bx[:, -1], bz[:, -1]
    px, pz, sn, cs, an, at, bn = (a[:, :-1] for a in (px, pz, sn, cs, an, at, bn))
    avx, avz, bx, bz, k = avx[:, :-1], avz[:, :-1], bx[:, :-1], bz[:, :-1], k[:-1]
    # along the section's normal n = (-sin, cos) and tangent t = (cos, sin)
    p_n = -drag * np.abs(an) * an
    q_n, q_t = -added * (bn - k * at), added * an * k
    r_n = -added * an
    shapes_water = [(p_n * -sn, p_n * cs), (q_n * -sn + q_t * cs, q_n * cs + q_t * sn), (r_n * -sn, r_n * cs)]
    shapes_all = [shapes_water[0], (shapes_water[1][0] - mass * bx, shapes_water[1][1] - mass * bz),
                  (shapes_water[2][0] - mass * avx, shapes_water[2][1] - mass * avz),
                  (np.zeros_like(px), np.full_like(px, -weight_each))]
    col = 6
    for fx, fz in shapes_all:
        out[:, col] = fx.sum(axis=1)
        out[:, col + 1] = fz.sum(axis=1)
        out[:, col + 2] = (px * fz - pz * fx).sum(axis=1)
        col += 3
    for fx, fz in shapes_water:
        out[:, col] = (px * fz - pz * fx).sum(axis=1)
        col += 1
    for fx, fz in shapes_all:
        out[:, col] = (avx * fx + avz * fz).sum(axis=1)
        col += 1
    return out


_BUILT: dict[bytes, tuple[NDArray[np.float64], NDArray[np.float64], list[list[float]], list[list[float]]]] = {}


class BodyTable:
    """Points at arc lengths ``s_m`` (sections), the last being the tip (``s = length``)."""

    def __init__(self, length_m: float, s_m: NDArray[np.float64], drag: NDArray[np.float64],
                 added: NDArray[np.float64], mass: NDArray[np.float64], weight_each: float) -> None:
        n = round(_MAX_RAD / _STEP_RAD)
        self._theta0 = -n * _STEP_RAD
        s_m, drag, added, mass = (np.asarray(a, dtype=float) for a in (s_m, drag, added, mass))
        key = np.concatenate(([length_m, weight_each], s_m, drag, added, mass)).tobytes()
        built = _BUILT.get(key)
        if built is None:
            grid = self._theta0 + np.arange(2 * n + 1) * _STEP_RAD
            table = _columns(grid, s_m, length_m, drag, added, mass, weight_each)
            delta = np.diff(table, axis=0)
            built = _BUILT[key] = (table, delta, table.tolist(), delta.tolist())
        self.table, self._delta, self._rows, self._deltas = built
        self._last = len(self.table) - 2

    def at(self, theta: float) -> tuple[list[float], list[float], float]:
        """(row, its difference to the next row, the fraction between them) at ``theta`` (clamped to the
        table's +-135 deg): column ``c`` is ``row[c] + f * next[c]``. Plain floats: a caller that needs a
        few columns forms only those (numpy on a row of 25 costs more than the arithmetic)."""
        x = (theta - self._theta0) / _STEP_RAD
        i = int(x)
        i = 0 if i < 0 else self._last if i > self._last else i
        return self._rows[i], self._deltas[i], x - i

    def row(self, theta: float) -> list[float]:
        """The columns at ``theta`` (clamped to the table's +-135 deg)."""
        r, d, f = self.at(theta)
        return [a + f * b for a, b in zip(r, d)]
