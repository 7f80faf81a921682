"""caudal jog motor: the HT-S-6025 over any python-can interface.

Go to an angle (--to), move by one (--by), run at a speed (--speed), stop
(--stop), set the origin, read the status, clear faults; with no action on a
terminal, the interactive mode (keys to jog, a live status line). Angles take
units: 90deg, -30deg, 1.2rad, 0.25rev (a bare number is degrees). Limits are
[motor]'s; --min-angle, --max-angle and --max-speed can only narrow them.
--stop comes first: it opens the bus and sends motor off, before anything else.
"""
from __future__ import annotations

import argparse
import sys
import threading
from dataclasses import dataclass, replace
from typing import Any

from tools.jog import EXIT_UNREACHABLE, JogError, emit
from tools.jog.canbus import BusOpenError, BusSpec, open_bus
from tools.jog.common import allow_negative_values, angle_arg, speed_arg

HELP = "the HT-S-6025 on CAN: --to/--by an angle, --speed, --stop, --status, --clear-faults, --set-origin; keys on a terminal"
ACTIONS = ("stop", "status", "to", "by", "speed", "clear_faults", "set_origin", "interactive")


def add_arguments(p: argparse.ArgumentParser) -> None:
    allow_negative_values(p)
    bus = p.add_argument_group("bus (default: [hal.can.motor] and [motor] of the configuration)")
    bus.add_argument("--interface", help="python-can interface: socketcan, virtual, slcan, pcan... (default socketcan)")
    bus.add_argument("--channel", help="channel: can0, vcan0, /dev/ttyACM0... (default can0)")
    bus.add_argument("--bitrate", type=int, help="bit/s, for adapters that set it (SocketCAN: ip link sets it)")
    bus.add_argument("--id", type=int, metavar="N", help="motor id 0..15 (default [motor] motor_id)")
    bus.add_argument("--sim", action="store_true", help="an emulated motor inside this process (virtual bus): try without hardware")
    act = p.add_argument_group("action (one; none on a terminal = interactive)").add_mutually_exclusive_group()
    act.add_argument("--stop", action="store_true", help="motor off (free-wheel) and exit: works before anything else")
    act.add_argument("--status", action="store_true", help="read the position and the status, print them")
    act.add_argument("--to", type=angle_arg, metavar="ANGLE", help="go to this output angle (90deg, 1.2rad, 0.25rev)")
    act.add_argument("--by", type=angle_arg, metavar="ANGLE", help="move by this angle from where the motor is")
    act.add_argument("--speed", type=speed_arg, metavar="SPEED", help="run at this output speed (60rpm, 1rps, 360dps)")
    act.add_argument("--clear-faults", action="store_true", help="clear the motor's latched fault, show the status")
    act.add_argument("--set-origin", action="store_true", help="make the present position 0 (turns the motor off; asks first)")
    act.add_argument("--interactive", action="store_true", help="keys to jog with a live status line (needs a terminal)")
    mv = p.add_argument_group("motion")
    mv.add_argument("--wait", action="store_true", help="with --to/--by: exit 0 once the motor reports the target, 1 on timeout or fault")
    mv.add_argument("--timeout", type=float, metavar="S", help="with --wait: give up after S seconds (default: from the distance and speed)")
    mv.add_argument("--tolerance", type=angle_arg, default=0.5, metavar="ANGLE", help="with --wait: close enough (default 0.5deg)")
    mv.add_argument("--release", action="store_true", help="with --wait: motor off once reached (default: it holds the target)")
    mv.add_argument("--for", dest="duration", type=float, metavar="S", help="with --speed: run this long, then stop (default: until Ctrl-C)")
    lim = p.add_argument_group("limits (can only be narrowed)")
    lim.add_argument("--min-angle", type=angle_arg, metavar="ANGLE", help="lowest angle (default [motor] min_angle_deg)")
    lim.add_argument("--max-angle", type=angle_arg, metavar="ANGLE", help="highest angle (default [motor] max_angle_deg)")
    lim.add_argument("--max-speed", type=speed_arg, metavar="SPEED", help="speed limit, also of position moves (default [motor] max_speed_rpm)")
    p.add_argument("--guardian", choices=("auto", "on", "off"), default="auto",
                   help="a second process that stops the motor if this one dies (auto: on for socketcan)")
    p.add_argument("--yes", action="store_true", help="answer yes to confirmations (set origin)")
    p.add_argument("--config", metavar="FILE", default=None, help="TOML configuration (default: the built-in defaults)")
    p.add_argument("--json", action="store_true", help="print the final state as exactly one JSON object on stdout")


@dataclass(frozen=True, slots=True)
class Setup:
    spec: BusSpec
    motor_id: int
    config: Any  # RobotConfig, or None when it could not be read (only for --stop)


def _bus_defaults(args: argparse.Namespace, *, strict: bool) -> Setup:
    """The bus and id from the options, the rest from the configuration."""
    config = None
    try:
        from firmware_py.config import load_config
        config = load_config(args.config)
    except Exception as exc:  # noqa: BLE001 - --stop must not depend on the configuration being readable
        if strict:
            raise
        print(f"caudal jog motor: configuration not read ({exc}); using the defaults", file=sys.stderr)
    port = config.hal.can.get("motor") if config is not None else None
    spec = BusSpec(args.interface or (port.interface if port else "socketcan"),
                   args.channel or (port.channel if port else "can0"),
                   args.bitrate or (port.bitrate if port else 1_000_000))
    motor_id = args.id if args.id is not None else (config.motor.motor_id if config is not None else 1)
    if not 0 <= motor_id <= 15:
        raise JogError(f"--id {motor_id}: the HT protocol has motor ids 0..15")
    return Setup(spec, motor_id, config)


class SimMotor:
    """``--sim``: the emulated motor on a private virtual channel, served by a thread."""

    def __init__(self, motor_id: int) -> None:
        import can

        from sim_hal.ht_motor_emulator import HtMotorEmulator
        from sim_hal.ht_motor_plant import MotorPlantConfig
        self.channel = f"caudal-jog-sim-{id(self):x}"
        self.emulator = HtMotorEmulator(can.Bus(interface="virtual", channel=self.channel),
                                        MotorPlantConfig(motor_id=motor_id))
        self._done = threading.Event()
        self._thread = threading.Thread(target=self.emulator.serve, args=(self._done.is_set,), daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=2.0)
        self.emulator.close()


def main(args: argparse.Namespace) -> int:
    if args.stop and not args.sim:
        from tools.jog.motor_actions import stop_now
        return stop_now(args, _bus_defaults(args, strict=False))
    setup = _bus_defaults(args, strict=True)
    sim = SimMotor(setup.motor_id) if args.sim else None
    spec = BusSpec("virtual", sim.channel) if sim else setup.spec
    try:
        try:
            bus = open_bus(spec)
        except BusOpenError as exc:
            raise JogError(str(exc), EXIT_UNREACHABLE) from exc
        try:
            return _run(args, setup, spec, bus)
        finally:
            bus.shutdown()
    finally:
        if sim is not None:
            sim.close()


def _run(args: argparse.Namespace, setup: Setup, spec: BusSpec, bus: Any) -> int:
    from drivers.htmotor.driver import HtMotor
    from tools.jog import motor_actions as acts
    from tools.jog.common import narrow_max, narrow_range

    cfg = setup.config.motor
    lo, hi = narrow_range("--min-angle", "--max-angle", args.min_angle, args.max_angle, cfg.min_angle_deg,
                          cfg.max_angle_deg, "motor", "deg")
    vmax = narrow_max("--max-speed", args.max_speed, cfg.max_speed_rpm, "[motor] max_speed_rpm", "rpm")
    mcfg = replace(cfg, motor_id=setup.motor_id, min_angle_deg=lo, max_angle_deg=hi, max_speed_rpm=vmax)
    motor = HtMotor(bus, mcfg)
    action = next((a for a in ACTIONS if getattr(args, a) is not None and getattr(args, a) is not False), None)
    if action is None:
        action = "interactive" if sys.stdin.isatty() and sys.stdout.isatty() and not args.json else "status"
    if action in ("stop", "status", "clear_faults", "set_origin"):
        result = getattr(acts, action)(args, motor, spec)
    else:
        result = acts.with_motion(args, motor, spec, action)
    if result is not None:
        emit(result, args, acts.human(result))
    return 0
