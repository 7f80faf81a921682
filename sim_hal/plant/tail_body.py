"""What the spine carries in a plane where the fluke does not turn on its joint: the tail as one body.

The peduncle's sections (``[plant.body]``: its mass spread along the arc; in water also the
cross-flow drag and added mass of its sections, :mod:`sim_hal.plant.body_table`) and the fluke
fixed on the tip (``[plant.fluke]``: its planform's mass ``m``, centre ``s_g`` and inertia ``I``
about the joint's axis, moving with the tip's tangent). By virtual work, the fluke's centre moves
at ``(J + s_g n) ξ'`` (``J`` the tip's velocity per ξ', ``n`` the tip's normal), so it adds

    m |J + s_g n|^2 + (I - m s_g^2)                                   to the inertia, and
    -m ξ'^2 (b . J + s_g (b . n - J . e))                             to the force (its centripetal part)

(``b`` the tip's acceleration per ξ'^2, ``e`` the tangent). Out of the tank this is the tail in
both planes (the passive joint is then the spring-damper filter of :mod:`sim_hal.plant.tail`,
which loads nothing), with the weight and buoyancy of ``[plant.spine]`` in the pitch plane; in the
tank it is the yaw plane, where the horizontal fluke moves edge-on (no water on it, and the hinge
does not turn in yaw) and the peduncle's sections meet the water across their height.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim_hal.plant.body_table import GEN, BodyTable
from sim_hal.plant.hydro_config import BodyConfig, FlukeConfig
from sim_hal.plant.planform import build_planform


class RigidPlane:
    """A :class:`~sim_hal.plant.spine_motion.Plane`: the sections of ``table`` and a fluke fixed on the tip."""

    def __init__(self, table: BodyTable, fluke_mass_kg: float, fluke_cg_m: float, fluke_inertia_kgm2: float,
                 static_nm: Callable[[float], float] | None = None, wet: bool = False) -> None:
        self.table = table
        self._m, self._sg, self._i = fluke_mass_kg, fluke_cg_m, fluke_inertia_kgm2
        self._static = static_nm
        self.still = True  # no water, or water that only answers the bend's own motion
        self._wet = wet

    def terms(self, xi: float, rate: float) -> tuple[float, float]:
        r, d, f = self.table.at(xi)  # only the eight columns used, each as BodyTable.row forms it
        jx, jz, bx, bz = r[2] + f * d[2], r[3] + f * d[3], r[4] + f * d[4], r[5] + f * d[5]
        c, s = math.cos(xi), math.sin(xi)
        j_n = -jx * s + jz * c
        j_e = jx * c + jz * s
        m, sg = self._m, self._sg
        inertia = -(r[GEN + 2] + f * d[GEN + 2]) + m * (jx * jx + jz * jz + 2.0 * sg * j_n) + self._i
        sq = rate * rate
        force = ((r[GEN] + f * d[GEN]) * rate * abs(rate) + (r[GEN + 1] + f * d[GEN + 1]) * sq + (r[GEN + 3] + f * d[GEN + 3])
                 - m * sq * (bx * jx + bz * jz + sg * (-bx * s + bz * c - j_e)))
        if self._static is not None:
            force += self._static(xi)
        return inertia, force

    def commit(self, xi: float, rate: float, accel: float, h: float, t_ns: int) -> None:
        """Nothing to keep: the body has no state of its own."""


def sections(body: BodyConfig, length_m: float) -> tuple[np.ndarray, float, np.ndarray]:
    """The peduncle's sections: arc lengths (the tip appended last), length of each, their taper factor."""
    n = body.n_elements
    s = (np.arange(n) + 0.5) / n * length_m
    return np.append(s, length_m), length_m / n, 1.0 - (1.0 - body.taper) * s / length_m


def yaw_table(body: BodyConfig, length_m: float, density_kg_m3: float, body_cd: float,
              added_mass_factor: float) -> BodyTable:
    """The peduncle swinging sideways: its sections meet the water across their height (no weight in yaw)."""
    s, ds, taper = sections(body, length_m)
    height = body.height_m * taper
    rho = density_kg_m3
    return BodyTable(length_m, s, drag=0.5 * rho * body_cd * height * ds,
                     added=added_mass_factor * rho * math.pi * height ** 2 / 4.0 * ds,
                     mass=np.full(body.n_elements, body.mass_kg / body.n_elements), weight_each=0.0)


def dry_planes(body: BodyConfig, fluke: FlukeConfig, length_m: float,
               gravity_pitch_nm: Callable[[float], float]) -> tuple[RigidPlane, RigidPlane]:
    """The tail out of the tank: its own inertia in both planes, ``gravity_pitch_nm`` in the pitch plane."""
    s, _, _ = sections(body, length_m)
    zero = np.zeros(body.n_elements)
    table = BodyTable(length_m, s, drag=zero, added=zero,
                      mass=np.full(body.n_elements, body.mass_kg / body.n_elements), weight_each=0.0)
    p = build_planform(fluke, 0.0, 0.0)
    return (RigidPlane(table, p.mass_kg, p.cg_s_m, p.inertia_kgm2),
            RigidPlane(table, p.mass_kg, p.cg_s_m, p.inertia_kgm2, static_nm=gravity_pitch_nm))
