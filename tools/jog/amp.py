"""caudal jog amp: the AMD2012 pulse and F28069 registers for a voltage (``--dry-run``).

The numbers come from the interlock itself (on a recording port, on a virtual
clock), so they are exactly what the firmware would hold on the channel once
the ramp from the safe level has finished.
"""
from __future__ import annotations

import argparse

from drivers.interlock import AmpInterlock
from firmware_py.config import load_config
from sim_hal.clock import VirtualClock
from sim_hal.pwm import RecordingPwm
from tools.jog import common_arguments, emit, finite, require_dry_run

HELP = "the amplifier pulse and ePWM registers for a voltage"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--channel", type=int, required=True, choices=(1, 2, 3, 4), help="amplifier channel (amp1..amp4)")
    p.add_argument("--volts", type=float, required=True, metavar="V", help="requested output voltage (clamped to the envelope)")
    common_arguments(p)


def main(args: argparse.Namespace) -> int:
    volts = finite("--volts", args.volts)
    require_dry_run("amplifier", args)
    cfg = load_config(args.config).amplifier
    clock = VirtualClock()
    name = f"amp{args.channel}"
    il = AmpInterlock(name, RecordingPwm(name, clock, period_ns=cfg.period_ns), cfg, clock)
    il.update(None)  # the first pulse: the safe level
    il.arm()
    ramp_s = 0.0
    out = il.update(volts)
    while out.slew_limited and ramp_s < 3600.0:
        clock.advance_ns(cfg.period_ns)
        ramp_s += cfg.period_ns / 1e9
        out = il.update(volts)
    t = il.timing
    ideal_pulse_us = il.cal.volts_to_pulse_us(min(max(volts, cfg.min_volts), cfg.max_volts))
    result = {
        "device": "amp", "dry_run": True, "channel": args.channel, "port": name,
        "volts_requested": volts, "volts_applied": out.volts_applied, "clamped": out.clamped,
        "pulse_us": out.pulse_us, "pulse_ns": out.pulse_ns, "tbprd": out.tbprd, "cmpa": out.cmpa,
        "hspclkdiv": t.hspclkdiv, "clkdiv": t.clkdiv, "tbclk_hz": t.tbclk_hz, "period_us": cfg.period_us,
        "period_error_ns": t.period_error_ns, "quantisation_error_ns": t.counts_to_ns(out.cmpa) - ideal_pulse_us * 1000,
        "envelope_v": [cfg.min_volts, cfg.max_volts], "safe_volts": cfg.safe_volts, "slew_v_per_s": cfg.slew_v_per_s,
        "ramp_from_safe_ms": round(ramp_s * 1e3, 3),
    }
    note = f" (clamped to {cfg.min_volts:g}..{cfg.max_volts:g} V)" if out.clamped else ""
    emit(result, args, f"{name}: {volts:g} V{note} -> {out.volts_applied:.3f} V: pulse {out.pulse_us:.4f} us of "
                       f"{cfg.period_us:g} us; ePWM /{t.hspclkdiv}/{t.clkdiv} TBPRD {out.tbprd} CMPA {out.cmpa}; "
                       f"reached from the safe level in {ramp_s * 1e3:.0f} ms (dry run, nothing sent)")
    return 0
