"""caudal jog servo: the HS-7940TN pulse for an angle (``--dry-run``)."""
from __future__ import annotations

import argparse

from drivers.servo_hs7940 import ServoEncoder
from firmware_py.config import load_config
from tools.jog import common_arguments, emit, finite, require_dry_run

HELP = "the servo pulse for an angle (gamma1)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--angle-deg", type=float, required=True, metavar="DEG",
                   help="traction-disc angle gamma1, degrees (clamped to [servo] min/max_angle_deg)")
    common_arguments(p)


def main(args: argparse.Namespace) -> int:
    angle = finite("--angle-deg", args.angle_deg)
    require_dry_run("servo", args)
    cfg = load_config(args.config).servo
    pulse = ServoEncoder(cfg).encode(angle)
    result = {
        "device": "servo", "dry_run": True, "angle_deg_requested": angle,
        "angle_deg_applied": pulse.angle_deg_applied, "clamped": pulse.clamped,
        "pulse_us": pulse.pulse_us, "pulse_ns": pulse.pulse_ns, "frame_period_ms": cfg.frame_period_ms,
        "neutral_us": cfg.neutral_us, "deg_per_us": cfg.deg_per_us,
        "angle_range_deg": [cfg.min_angle_deg, cfg.max_angle_deg],
    }
    note = " (clamped)" if pulse.clamped else ""
    emit(result, args, f"servo: {angle:g} deg -> {pulse.angle_deg_applied:g} deg{note}: pulse {pulse.pulse_us:.3f} us "
                       f"every {cfg.frame_period_ms:g} ms (dry run, nothing sent)")
    return 0
