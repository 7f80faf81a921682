"""``caudal jog DEVICE``: one module per device, each with ``HELP``, ``add_arguments`` and ``main``.

A device module adds its own options; :func:`common_arguments` gives the ones
every device shares. The full jog tool (the motor over CAN, an interactive
mode, moving real hardware) extends this table with more modules.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

# device -> module
DEVICES: dict[str, str] = {
    "servo": "tools.jog.servo",
    "amp": "tools.jog.amp",
}


class JogError(Exception):
    """A jog request that cannot be carried out; the message says what to change."""


def common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", default=None, help="TOML configuration (default: the built-in defaults)")
    p.add_argument("--dry-run", action="store_true", help="compute and print what would be sent; touch no hardware")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")


def finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise JogError(f"{name} must be a finite number, got {value}")
    return value


def require_dry_run(device: str, args: argparse.Namespace) -> None:
    if not args.dry_run:
        raise JogError(f"moving the real {device} is not available in this version of caudal jog; "
                       "add --dry-run to see what would be sent")


def emit(result: dict[str, Any], args: argparse.Namespace, human: str) -> None:
    if args.json:
        json.dump(result, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(human)
