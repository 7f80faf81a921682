"""Open a serial device (or any pyserial URL), non-blocking by default."""
from __future__ import annotations

import os

import serial

from hal.config import SerialPortConfig
from hal.errors import PortUnavailableError


def open_serial(name: str, cfg: SerialPortConfig) -> serial.SerialBase:
    try:
        if "://" in cfg.port:
            return serial.serial_for_url(cfg.port, baudrate=cfg.baud, timeout=cfg.timeout_s)
        return serial.Serial(cfg.port, baudrate=cfg.baud, timeout=cfg.timeout_s)
    except serial.SerialException as exc:
        if not os.path.exists(cfg.port):
            fix = f"plug the device in, or set hal.serial.{name}.port (ls /dev/serial/by-id/ lists what is there)"
        elif not os.access(cfg.port, os.R_OK | os.W_OK):
            fix = f"add your user to the 'dialout' group (sudo usermod -aG dialout $USER) or fix the permissions of {cfg.port}"
        else:
            fix = "check that no other program holds the port (fuser -v " + cfg.port + ")"
        raise PortUnavailableError(name, f"cannot open {cfg.port} at {cfg.baud} baud ({exc})", fix) from exc
