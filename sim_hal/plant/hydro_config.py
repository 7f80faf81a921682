"""``[plant.fluid]``, ``[plant.fluke]``, ``[plant.body]``: the tail in the tank (seed 000 §IV.B, SPEC §10).

Every coefficient of the hydrodynamic plant is a setting here, with where its
default comes from. Three kinds of source:

* **seed**: stated in seed 000 (Table I, §II.C, §IV.B);
* **literature**: a textbook value for a flat plate or a cylinder in water
  (Hoerner, *Fluid-Dynamic Drag*; thin-aerofoil theory; potential-flow added mass);
* **estimate**: a plausible number for a part the seed does not describe;
* **calibrated**: the two free numbers fitted to the seed's Fig. 10 headline (rigid
  fluke, joint free), as ``docs/thrust.md`` says how: the fluke's root chord (how much
  water it moves) to the thrust maximum, 2.8996 N at 1.5 Hz and 60 deg, and the passive
  joint's travel (where the fluke stops turning, so the attack angle it leaves) to the
  pitch-moment maximum, 4.6113 N m at 3 Hz and 60 deg.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

G_M_S2 = 9.80665
_SPRING_N_PER_M = 0.0443 * G_M_S2 / 1e-3  # 44.3 g/mm (seed Table I) = 434.4 N/m


@dataclass(frozen=True, slots=True)
class FluidConfig:
    """``[plant.fluid]``: the water, and the quasi-steady force coefficients of a flat plate."""

    enabled: bool = field(default=False, metadata={"doc": "the tail swings in water (the fluid model and the "
                                                          "hydrodynamic passive joint); on by itself when [rig] is enabled"})
    density_kg_m3: float = field(default=998.0, metadata={"min": 500.0, "max": 2000.0, "unit": "kg/m^3", "doc": "fresh water at 20 C (literature)"})
    cn_90: float = field(default=1.18, metadata={"min": 0.1, "max": 3.0,
        "doc": "normal-force coefficient of the fluke broadside to the flow (Hoerner: a flat plate of aspect ratio 4, 1.17-1.2)"})
    stall_deg: float = field(default=15.0, metadata={"min": 1.0, "max": 60.0, "unit": "deg",
        "doc": "attack angle where attached flow gives way to the separated plate (a low-aspect-ratio flat plate stalls late, 12-18 deg:"
               " literature)"})
    stall_width_deg: float = field(default=3.0, metadata={"min": 0.1, "max": 30.0, "unit": "deg",
        "doc": "width of the blend between attached and separated flow (estimate)"})
    cd0: float = field(default=0.02, metadata={"min": 0.0, "max": 1.0,
        "doc": "skin-friction drag of the plate, both sides, Re ~ 5e4 (literature, Blasius 2 x 1.33/sqrt(Re) plus thickness)"})
    oswald: float = field(default=0.9, metadata={"min": 0.1, "max": 1.0, "doc": "span efficiency of the attached-flow induced drag (literature)"})
    added_mass_factor: float = field(default=1.0, metadata={"min": 0.0, "max": 3.0,
        "doc": "times the potential-flow added mass of a flat plate strip, rho pi c^2 / 4 (literature: 1)"})
    body_cd: float = field(default=1.1, metadata={"min": 0.0, "max": 3.0,
        "doc": "cross-flow drag coefficient of the peduncle's sections (Hoerner: an elliptic section broadside, 1.0-1.2)"})
    step_ms: float = field(default=1.0, metadata={"min": 0.05, "max": 5.0, "unit": "ms",
        "doc": "longest integration step of the spine and the passive joint in the tank (the joint rings at ~1.9 Hz in water, the tail on"
               " its tendons at ~3 Hz: 1 ms is 1/50 of a rad)"})


@dataclass(frozen=True, slots=True)
class FlukeConfig:
    """``[plant.fluke]``: the fluke's planform, its passive joint, and the rig's condition."""

    joint: Literal["free", "locked"] = field(default="free",
        metadata={"doc": "the passive joint turns against its springs, or is screwed stiff (seed Fig. 9 a/b)"})
    material: Literal["rigid", "flexible"] = field(default="rigid",
        metadata={"doc": "PLA (does not deform) or silicone Shore 40A (bends chordwise under load): seed Fig. 4"})
    span_m: float = field(default=0.25, metadata={"min": 0.01, "max": 2.0, "unit": "m",
        "doc": "fluke span = the tail's width (seed Table I: 250 mm)"})
    root_chord_m: float = field(default=0.055, metadata={"min": 0.005, "max": 1.0, "unit": "m",
        "doc": "chord at the root (calibrated: the chord whose thrust at Fig. 10's headline point, 1.5 Hz and 60 deg, comes nearest the"
               " seed's 2.90 N; docs/thrust.md)"})
    tip_chord_m: float = field(default=0.035, metadata={"min": 0.0, "max": 1.0, "unit": "m",
        "doc": "chord at the tips (estimate: a dolphin fluke tapers to about a third)"})
    sweep_deg: float = field(default=30.0, metadata={"min": 0.0, "max": 70.0, "unit": "deg",
        "doc": "sweep-back of the quarter-chord line (estimate: bottlenose dolphin flukes, 25-35 deg)"})
    hinge_gap_m: float = field(default=0.012, metadata={"min": 0.0, "max": 0.5, "unit": "m",
        "doc": "from the joint's axis to the fluke's root leading edge (estimate: the joint block of Fig. 1e)"})
    thickness_m: float = field(default=0.006, metadata={"min": 0.0005, "max": 0.1, "unit": "m",
        "doc": "mean thickness of the fluke (estimate), for its mass and the flexible fluke's stiffness"})
    rigid_density_kg_m3: float = field(default=1240.0, metadata={"min": 100.0, "max": 10000.0, "unit": "kg/m^3", "doc": "PLA (literature)"})
    flexible_density_kg_m3: float = field(default=1120.0, metadata={"min": 100.0, "max": 10000.0, "unit": "kg/m^3",
        "doc": "platinum-cure silicone, Shore 40A (literature)"})
    flexible_modulus_pa: float = field(default=1.69e6, metadata={"min": 1e3, "max": 1e11, "unit": "Pa",
        "doc": "Young's modulus of Shore 40A silicone (Gent's relation from the hardness, seed §II.C): the flexible fluke's chordwise flaps"
               " and its spanwise fold"})
    flap_fraction: float = field(default=0.6, metadata={"min": 0.05, "max": 0.95,
        "doc": "the flexible fluke bends as a rear flap over this fraction of each chord, hinged where the root part ends (estimate)"})
    spring_n_per_m: float = field(default=_SPRING_N_PER_M, metadata={"min": 1.0, "max": 1e6, "unit": "N/m",
        "doc": "each of the joint's two springs (seed Table I: 44.3 g/mm)"})
    spring_arm_m: float = field(default=0.020, metadata={"min": 0.001, "max": 0.2, "unit": "m",
        "doc": "distance of each spring from the joint's axis, above and below it (estimate: within the peduncle's end, [plant.body]"
               " height_m x taper = 45 mm tall; the seed does not give it)"})
    joint_damping_nms: float = field(default=0.002, metadata={"min": 0.0, "max": 10.0, "unit": "N m s/rad",
        "doc": "friction of the joint (estimate; the water's damping is far larger and comes from the fluid model)"})
    joint_limit_deg: float = field(default=52.0, metadata={"min": 1.0, "max": 89.0, "unit": "deg",
        "doc": "the joint's travel, where its stop is (calibrated: the travel whose mean |T_x| at 3 Hz and 60 deg comes nearest the seed's"
               " Fig. 10 maximum, 4.6113 N m, seed 000 sec. IV.B; docs/thrust.md. The seed gives no travel: what bounds it is the springs'"
               " stroke, a 44.3 g/mm coil spring of 12-17 mm stroke at spring_arm_m allowing 37-58 deg; the fluke's root meeting the"
               " peduncle's end face, 80 deg, gave 2.81 N m there)"})
    n_span: int = field(default=6, metadata={"min": 1, "max": 64, "doc": "blade-element strips over half the span (the planform is symmetric)"})
    n_chord: int = field(default=4, metadata={"min": 1, "max": 32, "doc": "elements along each strip's chord"})

    def __post_init__(self) -> None:
        if self.tip_chord_m > self.root_chord_m:
            raise ValueError(f"plant.fluke.tip_chord_m ({self.tip_chord_m}) must not exceed root_chord_m ({self.root_chord_m})")

    @property
    def spring_nm_per_rad(self) -> float:
        """Two springs at +-arm: each adds k arm^2 about the axis."""
        return 2.0 * self.spring_n_per_m * self.spring_arm_m ** 2

    @property
    def density_kg_m3(self) -> float:
        return self.rigid_density_kg_m3 if self.material == "rigid" else self.flexible_density_kg_m3

    @property
    def area_m2(self) -> float:
        return 0.5 * (self.root_chord_m + self.tip_chord_m) * self.span_m

    @property
    def aspect_ratio(self) -> float:
        return self.span_m ** 2 / self.area_m2


@dataclass(frozen=True, slots=True)
class BodyConfig:
    """``[plant.body]``: the peduncle as it moves through the water, and where the sensor holds the tail."""

    width_m: float = field(default=0.040, metadata={"min": 0.001, "max": 0.5, "unit": "m",
        "doc": "the peduncle's width across a pitch stroke (estimate: elliptic sections, narrower than tall, seed §II.B)"})
    height_m: float = field(default=0.090, metadata={"min": 0.001, "max": 0.5, "unit": "m",
        "doc": "the peduncle's height (estimate, under the tail's 142 mm, seed Table I)"})
    taper: float = field(default=0.5, metadata={"min": 0.05, "max": 1.0,
        "doc": "section size at the fluke end over that at the base (estimate: tapered, seed §II.B)"})
    mass_kg: float = field(default=0.50, metadata={"min": 0.0, "max": 10.0, "unit": "kg",
        "doc": "moving mass of the peduncle: vertebrae, spine, skin, tendons, spread along the arc (estimate: [plant.spine] tail_mass_kg,"
               " 0.60 kg, less the fluke's 0.10 kg); also the tail's inertia out of the tank"})
    n_elements: int = field(default=6, metadata={"min": 1, "max": 64, "doc": "blade elements along the spine"})
    mount_x_m: float = field(default=-0.20, metadata={"min": -2.0, "max": 0.0, "unit": "m",
        "doc": "the sensor's origin ahead of the spine's base, along the tail (estimate: the 475 mm tail less the 210 mm spine and the"
               " fluke, plus the bracket)"})
    mount_z_m: float = field(default=0.0, metadata={"min": -1.0, "max": 1.0, "unit": "m",
        "doc": "the sensor's origin above the tail's axis (estimate: on the axis)"})
    gravity: bool = field(default=True, metadata={"doc": "the net weight in water of the moving parts (the tail swings in a vertical pitch plane)"})
    rate_window_ms: float = field(default=8.0, metadata={"min": 0.0, "max": 100.0, "unit": "ms",
        "doc": "only with ideal tendons (a bend prescribed by the discs): its rate and acceleration come from a parabola fitted over this"
               " window (0: the last three samples), since the motor chases each 2 ms set-point at its acceleration limit and"
               " nothing compliant is between (estimate)"})
    net_mass_kg: float = field(default=0.08, metadata={"min": -5.0, "max": 5.0, "unit": "kg",
        "doc": "the peduncle's weight less its buoyancy, as a mass (estimate: [plant.spine]'s 0.60 kg in 0.50 l, 0.10 kg net, less the PLA"
               " fluke's 0.02 kg)"})


def flexible_stiffness_nm_per_rad_per_m(cfg: FlukeConfig, chord_m: float) -> float:
    """Rotational stiffness per unit span of the flexible fluke's flap: a uniformly loaded
    silicone cantilever of length L turns its tip by M L / (3 E I), so K = 3 E I / L."""
    length = cfg.flap_fraction * chord_m
    ei = cfg.flexible_modulus_pa * cfg.thickness_m ** 3 / 12.0
    return 3.0 * ei / max(length, 1e-6)


def lift_slope_per_rad(aspect_ratio: float) -> float:
    """Attached-flow lift slope of a thin wing of aspect ratio AR (Helmbold's low-AR form of lifting-line theory)."""
    a0 = 2.0 * math.pi
    return a0 / (math.sqrt(1.0 + (a0 / (math.pi * aspect_ratio)) ** 2) + a0 / (math.pi * aspect_ratio))
