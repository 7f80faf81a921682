"""The spine's bending in time: the tail's inertia (and the water's) against the tendons, per plane.

Each plane's bend ξ (yaw ξ1, pitch ξ2) is one degree of freedom (:mod:`sim_hal.plant.tail_spine`):

    J(ξ)·ξ''  =  τ(γ, ξ)  −  K·ξ  −  c·ξ'  +  Q(ξ, ξ')  +  M_ext  ±  F_friction,    |F_friction| ≤ o·λ·(T+ + T−)

with ``τ = o·(T+ − T−)`` the tendons' drive from the disc at γ (a compliant one: the nylon
stretches), ``J`` and ``Q`` the inertia and the generalized force of what the spine carries
(a :class:`Plane`: the tail in air, or in the tank with the water's added mass and the fluke
on its joint, reduced to the bend). A step of ``h`` is the trapezoidal rule in the stiff,
linear part (the tendons' and the spine's stiffness and the damping, linearized at the step's
start), and exact for the friction's stick:

    (J + h·c/2 + h²·k/4) · Δv  =  h·(τ − K·ξ − c·v + Q − h·k·v/2)  −  h·f,      ξ ← ξ + h·(2v + Δv)/2

(``k = o²·(k+ + k−) + K`` the tendons' and the spine's stiffness). The friction ``f`` is the
capstan's (Moreau's time stepping): if holding the spine still needs no more than the friction
can give, it sticks (``v = 0``, exactly; so a spine at rest under a load within the friction
does not creep, and up and down strokes end apart), else it slides with the whole friction
against it. The inertia is on the left (the water's added inertia is several times the
tail's own: as an explicit force it would diverge); the trapezoidal rule is A-stable and keeps
a linear spring's energy exactly (no numerical damping), so the step is stable for any ``h``
in the linear part and ``h`` is set for accuracy (1 ms: the fastest mode, the tail on its
tendons, is ~25 rad/s out of the tank, 1/250 of a cycle).

(``M_ext`` the spine's external-moment input, :meth:`TendonSpine.set_external_moment_nm`.)
At rest and stuck, with the disc and the external moment still and a plane whose load does
not change by itself (:attr:`Plane.still`), nothing can move: the step is skipped.
"""
from __future__ import annotations

import math
from typing import Protocol

from sim_hal.plant.tail_spine import TendonSpine


class Plane(Protocol):
    """What the spine carries in one plane, reduced to its bend."""

    @property
    def still(self) -> bool:
        """At rest its load depends on the bend alone (nothing else in it moves)."""
        ...

    def terms(self, xi: float, rate: float) -> tuple[float, float]:
        """(J kg m², Q N m): the generalized inertia and the generalized force, accelerations left out."""
        ...

    def commit(self, xi: float, rate: float, accel: float, h: float, t_ns: int) -> None:
        """The step from (xi, rate) had the acceleration ``accel`` over ``h`` s, ending at ``t_ns``."""
        ...


class SpineMotion:
    """Both planes' bend and rate (rad, rad/s), integrated in steps of at most ``step_ns``."""

    def __init__(self, spine: TendonSpine, planes: tuple[Plane, Plane], step_ns: int, damping_ratio: float) -> None:
        self.spine = spine
        self.xi = [0.0, 0.0]
        self.rate = [0.0, 0.0]
        self.accel = [0.0, 0.0]
        self.stuck = [True, True]
        self.steps = 0
        self._damping_ratio = damping_ratio
        self._still_at: list[tuple[float, float] | None] = [None, None]  # (disc angle, external moment) stuck at
        self.set_planes(planes, step_ns)

    def set_planes(self, planes: tuple[Plane, Plane], step_ns: int) -> None:
        """What the spine carries (the tail in air or in the tank) and the step; the damping from the new inertia."""
        self.planes = planes
        self.step_ns = max(1, step_ns)
        sp = self.spine
        # the spine's constants, read once instead of through its properties at every step
        self._pairs, self._drive, self._k_spine = sp.pairs, sp.drive_mm, sp.stiffness_nmm_per_rad * 1e-3
        self._c = []
        for j, plane in enumerate(planes):
            pair = sp.pairs[j]
            _, _, kp, km = pair.tensions_n(0.0)
            k = (pair.offset_mm ** 2 * (kp + km) + sp.stiffness_nmm_per_rad) * 1e-3
            self._c.append(2.0 * self._damping_ratio * math.sqrt(k * max(plane.terms(0.0, 0.0)[0], 0.0)))
        self._still_at = [None, None]

    def rest(self, gamma1_rad: float, gamma2_rad: float) -> None:
        """Start at rest where the static balance puts the spine under the planes' loads at rest."""
        yaw, pitch = self.planes
        ext = self.spine.external_moment_nm
        x1, x2 = self.spine.equilibrium(gamma1_rad, gamma2_rad,
                                        (lambda x: (yaw.terms(x, 0.0)[1] + ext[0]) * 1e3,
                                         lambda x: (pitch.terms(x, 0.0)[1] + ext[1]) * 1e3))
        self.xi = [x1, x2]
        self.rate = [0.0, 0.0]
        self.accel = [0.0, 0.0]
        self._still_at = [None, None]

    def advance(self, dt_ns: int, gamma1_rad: float, gamma2_rad: float, t_end_ns: int) -> None:
        """Integrate ``dt_ns`` with the discs held at these angles."""
        left = dt_ns
        t = t_end_ns - dt_ns
        ext1, ext2 = self.spine.external_moment_nm  # set between advances, never during one
        while left > 0:
            h_ns = self.step_ns if left > self.step_ns else left
            left -= h_ns
            t += h_ns
            h = h_ns / 1e9
            self._step(0, h, gamma1_rad, t, ext1)
            self._step(1, h, gamma2_rad, t, ext2)

    def disc_torque(self, j: int, gamma_rad: float) -> tuple[float, float]:
        """(N m, N m/rad) disc ``j`` must give to hold its tendons at ``gamma_rad``, the bend as it is now."""
        return self.spine.disc_torque(j, gamma_rad, self.xi[j])

    def _step(self, j: int, h: float, gamma: float, t_ns: int, ext: float) -> None:
        plane = self.planes[j]
        v = self.rate[j]
        if v == 0.0 and self._still_at[j] == (gamma, ext) and plane.still:
            return  # stuck, nothing changed: it stays
        xi = self.xi[j]
        pair = self._pairs[j]
        o = pair.offset_mm
        tp, tm, kp, km = pair.tensions_n(self._drive[j] * gamma - o * xi)
        m, q = plane.terms(xi, v)
        k_spine = self._k_spine
        k = o * o * (kp + km) * 1e-3 + k_spine
        c = self._c[j]
        force = o * (tp - tm) * 1e-3 - k_spine * xi - c * v + q + ext
        m_step = m + 0.5 * h * c + 0.25 * h * h * k
        v_free = v + h * (force - 0.5 * h * k * v) / m_step
        friction = o * pair.loss(xi) * (tp + tm) * 1e-3
        if abs(m_step * v_free) <= h * friction:
            v1 = 0.0
            self.stuck[j] = True
            self._still_at[j] = (gamma, ext)
        else:
            v1 = v_free - math.copysign(h * friction / m_step, v_free)
            self.stuck[j] = False
            self._still_at[j] = None
        accel = (v1 - v) / h
        self.xi[j] = xi + 0.5 * h * (v + v1)
        self.rate[j] = v1
        self.accel[j] = accel
        self.steps += 1
        plane.commit(xi, v, accel, h, t_ns)
