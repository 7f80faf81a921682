"""The dolphin's spine under its tendons, its weight and the water: the moment balance per plane (SPEC §9).

The firmware's model (eq. 7) takes the tendons as rigid: ``ξ = r·cos(slant)·γ / o`` in each
plane (ξ1 = θ·cos φ yaw, with the servo's γ1 and b; ξ2 = θ·sin φ pitch, with the motor's
γ2 and a). Here each plane is a balance of generalized forces on the spine's one degree of
freedom per plane, the constant-curvature bend ξ (loads enter by virtual work: a force at a
point does the work it does as that point moves with ξ):

    J(ξ)·ξ''  =  o·(T+ − T−)  −  K·ξ  −  c·ξ'  +  Q_load  ±  M_friction

* ``T±``: the pair's tensions for its stretch ``Δ − o·ξ`` (:mod:`sim_hal.plant.tendons`:
  stretch, pretension and slack); the disc feels ``r·cos(slant)·(T+ − T−)``, what its
  actuator must give (:meth:`TendonSpine.disc_torque`);
* ``K·ξ``: the bending stiffness of the NiTi wire (``E·I / l``, I = π·d⁴/64) plus that of the
  skin and the vertebrae's joints; ``c``: the skin's and joints' damping (``damping_ratio``);
* ``Q_load``: the weight and buoyancy, and in the tank the water (:mod:`sim_hal.plant.tank`);
  ``J``: the tail's inertia (and the water's added inertia), see :mod:`sim_hal.plant.tail_body`;
* ``M_friction``: the tendons' capstan friction in the vertebrae: while the drive's moment
  stays within it the spine does not move (stick), beyond it the spine slides with the
  friction against it. Up and down strokes end at different bends: the hysteresis the seed's
  yaw and pitch fits carry.

This module holds the forces and the **static** balance (ξ'' = ξ' = 0: where the spine rests
for given disc angles, with the friction's memory), used for the rest pose a run starts in
and as the reference the dynamic model settles to; :mod:`sim_hal.plant.spine_motion`
integrates the whole equation in time.

* gravity (:meth:`TendonSpine.gravity_pitch_nmm`, the tail out of the tank): the tail's
  weight at its centre of gravity less the water's buoyancy at its centre of buoyancy, both
  points on the bent tail (along the arc within the peduncle, then straight along the
  fluke), each times how far the point rises per radian of bend. The tail hangs level (x
  along it, z up), so gravity loads only the pitch plane: a droop the pitch tendons hold;
* ``M_external``: an outside moment per plane (N·m, positive bends toward +ξ, pitch-up in the
  pitch plane), zero by default (:meth:`TendonSpine.set_external_moment_nm`).

Statically, per plane the net moment falls monotonically with ξ (at least as steeply as K),
so its zero is bracketed; it is found by Newton's method (one or two steps), or where that
would leave the bracket by solving the segment between the tendons' knots as the quadratic
it is. The friction's wrap angle uses the plane's own bend. With ``[plant.tendons] ideal =
true`` this is eq. 7 exactly.

Defaults ([plant.spine]; stated and plausible, the seed gives only l, the 1.42 kg of the
whole robot and the 475 mm length): a NiTi wire of 2.0 mm, E = 60 GPa (austenite 40-75 GPa):
K = 224 N·mm/rad, plus 300 N·mm/rad for the skin and joints; 0.60 kg of peduncle and fluke
displacing 0.50 l of water, centre of gravity 240 mm and of buoyancy 215 mm from the base
(the fluke's weight sits behind the peduncle's end): 0.98 N net, a droop of about 3°.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from firmware_py.models.kinematics import KinematicParams, joint_from_drive_deg
from sim_hal.plant.tendons import TendonConfig, TendonPair

G_M_S2 = 9.80665
_MOMENT_TOL_NMM = 1e-9  # a root's net moment: far below anything that moves the spine measurably


@dataclass(frozen=True, slots=True)
class SpineConfig:
    """``[plant.spine]``: the NiTi spine's stiffness and the tail's weight in the water."""

    modulus_gpa: float = field(default=60.0, metadata={"min": 1.0, "max": 500.0, "unit": "GPa",
        "doc": "spine wire Young's modulus (NiTi austenite: 40-75 GPa)"})
    diameter_mm: float = field(default=2.0, metadata={"min": 0.1, "max": 20.0, "unit": "mm", "doc": "spine wire diameter"})
    skin_stiffness_nmm_per_rad: float = field(default=300.0, metadata={"min": 0.0, "max": 1e6, "unit": "N*mm/rad",
        "doc": "bending stiffness the skin and the vertebrae's joints add to the wire's"})
    tail_mass_kg: float = field(default=0.60, metadata={"min": 0.0, "max": 50.0, "unit": "kg",
        "doc": "mass beyond the spine's base (peduncle, vertebrae, fluke)"})
    displaced_volume_l: float = field(default=0.50, metadata={"min": 0.0, "max": 50.0, "unit": "l",
        "doc": "volume of water that part displaces (buoyancy)"})
    cg_mm: float = field(default=240.0, metadata={"min": 0.0, "max": 2000.0, "unit": "mm",
        "doc": "centre of gravity: distance from the spine's base along the tail"})
    cb_mm: float = field(default=215.0, metadata={"min": 0.0, "max": 2000.0, "unit": "mm",
        "doc": "centre of buoyancy: distance from the spine's base along the tail"})
    fluid_density_kg_m3: float = field(default=1000.0, metadata={"min": 0.0, "max": 2000.0, "unit": "kg/m^3",
        "doc": "density of what the tail is in (water 1000; air 1.2)"})
    damping_ratio: float = field(default=0.1, metadata={"min": 0.0, "max": 2.0,
        "doc": "damping of the spine's bending by its silicone skin and the vertebrae's joints, as a ratio of critical at rest (estimate: a"
               " silicone-skinned spine, loss factor ~0.2)"})
    step_ms: float = field(default=1.0, metadata={"min": 0.05, "max": 5.0, "unit": "ms",
        "doc": "longest integration step of the spine's bending out of the tank (in the tank [plant.fluid] step_ms); the fastest mode, the"
               " tail on its tendons, rings at ~4 Hz dry"})

    def stiffness_nmm_per_rad(self, length_mm: float) -> float:
        """K: the wire's E·I / l plus the skin's."""
        i_mm4 = math.pi * self.diameter_mm ** 4 / 64.0
        return self.modulus_gpa * 1e3 * i_mm4 / length_mm + self.skin_stiffness_nmm_per_rad


class TendonSpine:
    """The spine's bend in each plane for the disc angles it is given; keeps the friction's memory."""

    def __init__(self, kin: KinematicParams, tendons: TendonConfig | None = None,
                 spine: SpineConfig | None = None) -> None:
        self.kin = kin
        self.tendons = tendons or TendonConfig()
        self.cfg = spine or SpineConfig()
        self.ideal = self.tendons.ideal
        self._pairs = (TendonPair(self.tendons, kin.b_mm), TendonPair(self.tendons, kin.a_mm))
        self._drive = (kin.r_mm * math.cos(kin.eps_rad), kin.r_mm * math.cos(kin.delta_rad))  # mm of Δ per rad of γ
        self._k = self.cfg.stiffness_nmm_per_rad(kin.l_mm)
        c = self.cfg
        self._weight_n = c.tail_mass_kg * G_M_S2
        self._buoyancy_n = c.fluid_density_kg_m3 * c.displaced_volume_l * 1e-3 * G_M_S2
        self._xi = [0.0, 0.0]  # rad, yaw and pitch components of the bend
        self._external_nmm = (0.0, 0.0)
        self._key: tuple[float, float, float, float] | None = None
        self._pose = (0.0, 0.0)
        self.solves = 0

    def set_external_moment_nm(self, yaw_nm: float, pitch_nm: float) -> None:
        """An outside moment about the spine's base per plane, N·m (positive bends toward +ξ)."""
        if math.isfinite(yaw_nm) and math.isfinite(pitch_nm):
            self._external_nmm = (yaw_nm * 1e3, pitch_nm * 1e3)

    @property
    def external_moment_nm(self) -> tuple[float, float]:
        return self._external_nmm[0] * 1e-3, self._external_nmm[1] * 1e-3

    def pose_deg(self, gamma1_deg: float, gamma2_deg: float) -> tuple[float, float]:
        """(θ ≥ 0, φ) in degrees for these disc angles, from the state the last call left."""
        if self.ideal:
            return joint_from_drive_deg(gamma1_deg, gamma2_deg, self.kin)
        key = (gamma1_deg, gamma2_deg, *self._external_nmm)
        if key != self._key:
            self._key = key
            self._solve(math.radians(gamma1_deg), math.radians(gamma2_deg))
            x1, x2 = self._xi
            theta = math.hypot(x1, x2)
            self._pose = (math.degrees(theta), math.degrees(math.atan2(x2, x1)) if theta > 0.0 else 0.0)
        return self._pose

    # ---- the forces --------------------------------------------------------------------------
    @property
    def pairs(self) -> tuple[TendonPair, TendonPair]:
        """The yaw pair (servo, offset b) and the pitch pair (motor, offset a)."""
        return self._pairs

    @property
    def drive_mm(self) -> tuple[float, float]:
        """Δ per radian of each disc: r·cos(slant), mm."""
        return self._drive

    @property
    def stiffness_nmm_per_rad(self) -> float:
        return self._k

    def disc_torque(self, j: int, gamma_rad: float, xi_rad: float) -> tuple[float, float]:
        """(N·m, N·m/rad): the torque disc ``j`` (0 servo, 1 motor) must give to hold its tendons at
        ``gamma_rad`` with the bend at ``xi_rad``, and how it grows with the disc's angle."""
        pair, d = self._pairs[j], self._drive[j]
        tp, tm, kp, km = pair.tensions_n(d * gamma_rad - pair.offset_mm * xi_rad)
        return d * (tp - tm) * 1e-3, d * d * (kp + km) * 1e-3

    def gravity_pitch_nmm(self, theta_rad: float) -> float:
        """The generalized force of weight and buoyancy on the pitch bend, N·mm (negative: droops):
        each load times how far its point rises per radian of bend (virtual work)."""
        l, cg, cb = self.kin.l_mm, self.cfg.cg_mm, self.cfg.cb_mm
        if cg > l and cb > l:  # both on the fluke (the defaults): the spine's part of the rise is the same for both
            arc, c = _arc_rise_mm(l, theta_rad, l), math.cos(theta_rad)
            return -(self._weight_n * (arc + (cg - l) * c) - self._buoyancy_n * (arc + (cb - l) * c))
        return -(self._weight_n * _rise_mm(cg, theta_rad, l) - self._buoyancy_n * _rise_mm(cb, theta_rad, l))

    # ---- the static balance -------------------------------------------------------------------
    def equilibrium(self, gamma1_rad: float, gamma2_rad: float,
                    static_nmm: tuple[Callable[[float], float], Callable[[float], float]]) -> tuple[float, float]:
        """Where the spine rests (rad per plane) under these disc angles and static loads (N·mm per plane,
        functions of the plane's bend), from the friction's memory; the memory moves there."""
        self._solve(gamma1_rad, gamma2_rad, static_nmm)
        return self._xi[0], self._xi[1]

    def set_rest(self, xi1_rad: float, xi2_rad: float) -> None:
        """Tell the static balance where the spine is (the dynamic model moved it)."""
        self._xi = [xi1_rad, xi2_rad]
        self._key = None

    def _own_static(self) -> tuple[Callable[[float], float], Callable[[float], float]]:
        ext = self._external_nmm
        return (lambda x: ext[0]), (lambda x: ext[1] + self.gravity_pitch_nmm(x))

    def _solve(self, g1_rad: float, g2_rad: float,
               static_nmm: tuple[Callable[[float], float], Callable[[float], float]] | None = None) -> None:
        static = static_nmm or self._own_static()
        k = self._k
        for j, gamma in enumerate((g1_rad, g2_rad)):
            pair = self._pairs[j]
            o = pair.offset_mm
            delta = self._drive[j] * gamma
            xi = self._xi[j]
            load = static[j](xi)  # at the last bend: it changes slowly with it
            lam = pair.loss(xi)
            tp, tm, kp, km = pair.tensions_n(delta - o * xi)
            elastic = o * (tp - tm) - k * xi + load  # what drives the spine, without friction
            friction = o * lam * (tp + tm)  # what the vertebrae can hold back
            if elastic > friction:  # the drive beats friction: the spine slides up
                cp, cm, net0 = 1.0 - lam, 1.0 + lam, elastic - friction
            elif elastic < -friction:  # the load beats it: down
                cp, cm, net0 = 1.0 + lam, 1.0 - lam, elastic + friction
            else:
                continue  # it sticks where it was
            self._xi[j] = self._root(pair, delta, load, cp, cm, xi, net0, o * o * (cp * kp + cm * km) + k)
        self.solves += 1

    def _root(self, pair: TendonPair, delta: float, load: float, cp: float, cm: float, xi0: float, net0: float,
              stiff0: float) -> float:
        """The bend where the net moment is zero, from ``xi0`` where it is ``net0`` (and falls at
        ``stiff0`` per rad).

        The net moment falls with ξ at least as steeply as the spine's stiffness K, so the root
        lies between ``xi0`` and ``xi0 + net0 / K``. It is linear in ξ except across the knots
        where a tendon goes slack or leaves its toe (and quadratic within a toe): Newton's
        method finds it in one or two steps; should a step leave the bracket, the segment
        between knots where the sign changes is solved as the quadratic it is."""
        o, k = pair.offset_mm, self._k
        lo, hi = (xi0, xi0 + net0 / k) if net0 > 0.0 else (xi0 + net0 / k, xi0)
        x = xi0 + net0 / stiff0
        for _ in range(8):
            if not lo <= x <= hi:
                break
            tp, tm, kp, km = pair.tensions_n(delta - o * x)
            f = o * (cp * tp - cm * tm) - k * x + load
            if abs(f) <= _MOMENT_TOL_NMM:
                return x
            if f > 0.0:
                lo = x
            else:
                hi = x
            x += f / (o * o * (cp * kp + cm * km) + k)
        return self._segment_root(pair, delta, load, cp, cm, lo, hi)

    def _segment_root(self, pair: TendonPair, delta: float, load: float, cp: float, cm: float,
                      a: float, b: float) -> float:
        """The zero in [a, b] (net moment > 0 at a, <= 0 at b): the segment between knots where
        it changes sign, then the quadratic through that segment's ends and middle."""
        o, e0, toe = pair.offset_mm, pair.e0, pair.toe

        def net(x: float) -> float:
            tp, tm, _, _ = pair.tensions_n(delta - o * x)
            return o * (cp * tp - cm * tm) - self._k * x + load

        fa, fb = net(a), net(b)
        for x in sorted(((e0 + delta) / o, (e0 + delta - toe) / o, (delta - e0) / o, (delta - e0 + toe) / o)):
            if a < x < b:
                fx = net(x)
                if fx > 0.0:
                    a, fa = x, fx
                else:
                    b, fb = x, fx
                    break
        if fa <= 0.0:
            return a
        fm = net(0.5 * (a + b))
        qa = 2.0 * (fa + fb) - 4.0 * fm  # net(a + t (b - a)) = qa t^2 + qb t + fa on the segment
        qb = fb - fa - qa
        if abs(qa) <= 1e-12 * (abs(qb) + abs(fa)):
            t = -fa / qb
        else:
            disc = math.sqrt(max(qb * qb - 4.0 * qa * fa, 0.0))
            q = -0.5 * (qb + math.copysign(disc, qb))
            t1, t2 = q / qa, fa / q
            t = t1 if -1e-9 <= t1 <= 1.0 + 1e-9 else t2
        return a + min(max(t, 0.0), 1.0) * (b - a)


def _arc_rise_mm(s_mm: float, theta_rad: float, l: float) -> float:
    """d z / d theta of the point at arc length ``s_mm <= l`` on the bent spine (mm per rad)."""
    u = theta_rad * s_mm / l
    if abs(u) < 1e-3:
        slope = 0.5 - u * u / 8.0
    else:
        slope = (u * math.sin(u) - 1.0 + math.cos(u)) / (u * u)  # d/du of (1 - cos u) / u
    return s_mm * s_mm / l * slope


def _rise_mm(s_mm: float, theta_rad: float, l: float) -> float:
    """d z / d theta of the point at arc length ``s_mm`` on the bent tail (mm per rad): along the arc within
    the spine of length ``l``, then straight along the fluke."""
    if s_mm > l:
        return _arc_rise_mm(l, theta_rad, l) + (s_mm - l) * math.cos(theta_rad)
    return _arc_rise_mm(s_mm, theta_rad, l)
