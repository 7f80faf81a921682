"""caudal jog: move one actuator by hand (the servo, an amplifier channel)."""
from __future__ import annotations

import argparse
import importlib
import sys

from firmware_py.config import ConfigError
from tools.jog import DEVICES, JogError

HELP = "move one actuator by hand (servo angle, amplifier voltage); --dry-run prints what would be sent"
DESCRIPTION = """\
Jog one actuator. With --dry-run nothing is touched: the command goes through
the same encoders (and, for an amplifier, the same interlock) as in the
firmware, and what would reach the hardware is printed: the pulse, and for the
F28069 ePWM the prescalers, TBPRD and CMPA."""
EPILOG = """\
examples:
  caudal jog servo --angle-deg 30 --dry-run --json
  caudal jog amp --channel 2 --volts 1200 --dry-run
  caudal jog amp --channel 1 --volts 2000 --dry-run --json    (clamped to the envelope)"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="device", metavar="DEVICE", required=True)
    for name, module in DEVICES.items():
        mod = importlib.import_module(module)
        sp = sub.add_parser(name, help=mod.HELP, description=(mod.__doc__ or mod.HELP).strip())
        mod.add_arguments(sp)
        sp.set_defaults(jog_main=mod.main)


def main(args: argparse.Namespace) -> int:
    try:
        return int(args.jog_main(args) or 0)
    except (JogError, ConfigError) as exc:
        print(f"caudal jog {args.device}: {exc}", file=sys.stderr)
        return 2
