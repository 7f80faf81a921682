"""The seed 000 §IV.A verification: the model's fluke trajectory against the measured one.

The tail is held at ``points`` equal intervals of φ over a full turn at one θ
(the seed: ten experiments at the same θ). The set-points come from the
firmware's own model (inverse kinematics, eq. 6, with the configured a, b);
the measured pose is the peduncle IMU's bend relative to the rest pose. Both
poses go through eq. 4 with the configured l to the fluke position d; the
RMSE is over the distances between model and measured positions (the seed:
9.0963 mm).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from firmware_py.models.kinematics import Vec3, drive_from_joint_deg, position_mm
from tools.experiments.identify import planted_offsets
from tools.experiments.rig import TailRig, pose_deg


class VerifyError(ValueError):
    """A verification plan that cannot run; the message says what to change."""


@dataclass(frozen=True, slots=True)
class VerifyPlan:
    theta_deg: float = 30.0
    points: int = 10
    settle_s: float = 0.4
    hold_s: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.theta_deg) and 0.0 < self.theta_deg <= 90.0):
            raise VerifyError(f"--theta-deg {self.theta_deg!r}: give a bend from 0 (excluded) to 90°")
        if not 3 <= self.points <= 360:
            raise VerifyError(f"--points {self.points}: give 3 to 360 values of φ")


@dataclass(frozen=True, slots=True)
class Point:
    phi_deg: float  # commanded
    gamma1_deg: float
    gamma2_deg: float
    model_mm: Vec3
    measured_mm: Vec3
    measured_theta_deg: float
    measured_phi_deg: float
    error_mm: float


@dataclass(frozen=True, slots=True)
class Verification:
    theta_deg: float
    points: tuple[Point, ...]
    rmse_mm: float
    max_error_mm: float
    l_mm: float
    a_mm: float
    b_mm: float
    true_a_mm: float | None
    true_b_mm: float | None

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "rmse_mm": self.rmse_mm, "max_error_mm": self.max_error_mm, "theta_deg": self.theta_deg,
            "n": len(self.points), "l_mm": self.l_mm, "a_mm": self.a_mm, "b_mm": self.b_mm,
            "points": [{"phi_deg": p.phi_deg, "gamma1_deg": p.gamma1_deg, "gamma2_deg": p.gamma2_deg,
                        "model_mm": list(p.model_mm), "measured_mm": list(p.measured_mm),
                        "measured_theta_deg": p.measured_theta_deg, "measured_phi_deg": p.measured_phi_deg,
                        "error_mm": p.error_mm} for p in self.points],
        }
        if self.true_a_mm is not None:
            d.update(true_a_mm=self.true_a_mm, true_b_mm=self.true_b_mm)
        return d


def trajectory_rmse_mm(model: list[Vec3], measured: list[Vec3]) -> tuple[float, list[float]]:
    """RMSE of the distances between matching points, and the distances."""
    if len(model) != len(measured) or not model:
        raise VerifyError(f"{len(model)} model points but {len(measured)} measured; give one of each per φ")
    errs = [math.dist(m, x) for m, x in zip(model, measured)]
    return math.sqrt(math.fsum(e * e for e in errs) / len(errs)), errs


def verify(session: Any, plan: VerifyPlan = VerifyPlan(), on_point: Callable[[int, int, Point], None] | None = None
           ) -> Verification:
    rig = TailRig(session, settle_s=plan.settle_s, hold_s=plan.hold_s)
    kin = rig.kin
    rest = rig.hold(0.0, 0.0).rotation
    pts: list[Point] = []
    th = math.radians(plan.theta_deg)
    for i in range(plan.points):
        phi = 360.0 * i / plan.points
        g1, g2 = drive_from_joint_deg(plan.theta_deg, phi, kin)
        h = rig.hold(g1, g2)
        mt, mp = pose_deg(rest, h.rotation)
        model = position_mm(th, math.radians(phi), kin)
        measured = position_mm(math.radians(mt), math.radians(mp), kin)
        pts.append(Point(phi, h.gamma1_deg, h.gamma2_deg, model, measured, mt, mp, math.dist(model, measured)))
        if on_point is not None:
            on_point(i + 1, plan.points, pts[-1])
    rig.hold(0.0, 0.0)
    rmse, errs = trajectory_rmse_mm([p.model_mm for p in pts], [p.measured_mm for p in pts])
    true_a, true_b = planted_offsets(session)
    return Verification(plan.theta_deg, tuple(pts), rmse, max(errs), kin.l_mm, kin.a_mm, kin.b_mm, true_a, true_b)
