"""The seed 000 §IV.A identification of the tendon offsets a and b, run on a session.

Yaw run (b): the servo disc γ1 steps 0 → 90° (10° steps), the motor held at 0;
pitch run (a): the motor disc γ2 steps 0 → 90° (5° steps), the servo at 0. At
each step the tail is held and the peduncle IMU read; θ is its bend relative to
the rest pose (read at γ = 0 before each run), signed, in the run's plane
(φ = 0° for yaw, 90° for pitch). Each run's (γ, θ) are fitted by eq. 9
(:func:`firmware_py.models.identification.fit_tendon_offset`) with the
firmware's own r, ε and δ.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from firmware_py.models.identification import OffsetFit, fit_tendon_offset, gamma_steps_deg
from tools.experiments.rig import Hold, TailRig, bend_in_plane_deg


@dataclass(frozen=True, slots=True)
class Plan:
    motor_step_deg: float = 5.0
    servo_step_deg: float = 10.0
    max_deg: float = 90.0
    both_ways: bool = False
    settle_s: float = 0.4
    hold_s: float = 0.3


@dataclass(frozen=True, slots=True)
class Step:
    """Progress of the procedure: which run, which step of how many, the set-point and θ measured."""

    run: str  # "yaw" (servo, b) or "pitch" (motor, a)
    index: int
    total: int
    gamma_deg: float
    theta_deg: float
    actuator_deg: float | None
    samples: int


@dataclass(frozen=True, slots=True)
class RunPoints:
    gamma_deg: tuple[float, ...]
    theta_deg: tuple[float, ...]
    actuator_deg: tuple[float | None, ...]


@dataclass(frozen=True, slots=True)
class Identification:
    a: OffsetFit
    b: OffsetFit
    pitch: RunPoints
    yaw: RunPoints
    nominal_a_mm: float
    nominal_b_mm: float
    true_a_mm: float | None
    true_b_mm: float | None
    sim_time_s: float

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "a_mm": self.a.offset_mm, "b_mm": self.b.offset_mm,
            "r2_a": self.a.r2, "r2_b": self.b.r2,
            "rmse_a_deg": self.a.rmse_deg, "rmse_b_deg": self.b.rmse_deg,
            "n_a": self.a.n, "n_b": self.b.n,
            "nominal_a_mm": self.nominal_a_mm, "nominal_b_mm": self.nominal_b_mm,
            "sim_time_s": round(self.sim_time_s, 6),
            "points": {
                "pitch": {"gamma2_deg": list(self.pitch.gamma_deg), "theta_deg": list(self.pitch.theta_deg),
                          "motor_deg": list(self.pitch.actuator_deg)},
                "yaw": {"gamma1_deg": list(self.yaw.gamma_deg), "theta_deg": list(self.yaw.theta_deg),
                        "servo_deg": list(self.yaw.actuator_deg)},
            },
        }
        if self.true_a_mm is not None and self.true_b_mm is not None:
            d.update(true_a_mm=self.true_a_mm, true_b_mm=self.true_b_mm,
                     error_a_mm=self.a.offset_mm - self.true_a_mm, error_b_mm=self.b.offset_mm - self.true_b_mm)
        return d


def planted_offsets(session: Any) -> tuple[float | None, float | None]:
    """The simulated plant's "true" a and b (None on the real robot)."""
    world = getattr(session, "world", None)
    tail = getattr(getattr(world, "plant", None), "tail", None)
    if tail is None:
        return None, None
    return float(tail.a_mm), float(tail.b_mm)


def _run(rig: TailRig, name: str, steps: tuple[float, ...], on_step: Callable[[Step], None] | None) -> RunPoints:
    yaw = name == "yaw"
    rest = rig.hold(0.0, 0.0).rotation
    plane = 0.0 if yaw else 90.0
    gs, ts, acts = [], [], []
    for i, g in enumerate(steps):
        h: Hold = rig.hold(g, 0.0) if yaw else rig.hold(0.0, g)
        theta = bend_in_plane_deg(rest, h.rotation, plane)
        gs.append(h.gamma1_deg if yaw else h.gamma2_deg)
        ts.append(theta)
        act = h.servo_deg if yaw else h.motor_deg
        acts.append(act)
        if on_step is not None:
            on_step(Step(name, i + 1, len(steps), gs[-1], theta, act, h.samples))
    return RunPoints(tuple(gs), tuple(ts), tuple(acts))


def identify(session: Any, plan: Plan = Plan(), on_step: Callable[[Step], None] | None = None) -> Identification:
    """Run both planar runs on ``session`` (started) and fit a and b; the tail ends straight."""
    rig = TailRig(session, settle_s=plan.settle_s, hold_s=plan.hold_s)
    kin = rig.kin
    yaw = _run(rig, "yaw", gamma_steps_deg(plan.servo_step_deg, plan.max_deg, plan.both_ways), on_step)
    pitch = _run(rig, "pitch", gamma_steps_deg(plan.motor_step_deg, plan.max_deg, plan.both_ways), on_step)
    rig.hold(0.0, 0.0)
    b = fit_tendon_offset(yaw.gamma_deg, yaw.theta_deg, kin.r_mm, kin.eps_rad)
    a = fit_tendon_offset(pitch.gamma_deg, pitch.theta_deg, kin.r_mm, kin.delta_rad)
    true_a, true_b = planted_offsets(session)
    return Identification(a=a, b=b, pitch=pitch, yaw=yaw, nominal_a_mm=kin.a_mm, nominal_b_mm=kin.b_mm,
                          true_a_mm=true_a, true_b_mm=true_b, sim_time_s=rig.now_s)
