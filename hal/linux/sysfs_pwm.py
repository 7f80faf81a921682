"""A PWM channel through the Linux sysfs interface (/sys/class/pwm)."""
from __future__ import annotations

import logging
import time
from pathlib import Path

from hal.config import PwmPortConfig
from hal.errors import PortUnavailableError, PortWriteError
from hal.pwm import PwmOutput, check_pulse

log = logging.getLogger(__name__)


class SysfsPwm(PwmOutput):
    """``pwmchipN/pwmM``: exports the channel if needed; writes period, duty_cycle, enable."""

    def __init__(self, name: str, cfg: PwmPortConfig, export_wait_s: float = 1.0) -> None:
        self.name = name
        chip = Path(cfg.sysfs_root) / f"pwmchip{cfg.chip}"
        if not chip.is_dir():
            raise PortUnavailableError(
                name, f"{chip} does not exist",
                "enable the PWM overlay (Raspberry Pi: dtoverlay=pwm-2chan in /boot/firmware/config.txt) "
                f"or set hal.pwm.{name}.chip",
            )
        self._dir = chip / f"pwm{cfg.channel}"
        if not self._dir.is_dir():
            try:
                (chip / "export").write_text(str(cfg.channel))
            except OSError as exc:
                raise PortUnavailableError(
                    name, f"cannot export channel {cfg.channel} of {chip} ({exc})",
                    "run as root or add a udev rule giving your group write access to /sys/class/pwm",
                ) from exc
            deadline = time.monotonic() + export_wait_s
            while not (self._dir / "period").exists() and time.monotonic() < deadline:
                time.sleep(0.01)  # udev sets permissions after export
        self._period_ns = self._read_int("period")
        self._pulse_ns = self._read_int("duty_cycle")
        self._enabled = self._read_int("enable") == 1

    def _read_int(self, attr: str) -> int:
        try:
            return int((self._dir / attr).read_text().strip() or 0)
        except (OSError, ValueError):
            return 0

    def _write(self, attr: str, value: int) -> None:
        try:
            (self._dir / attr).write_text(str(value))
        except OSError as exc:
            raise PortWriteError(f"PWM '{self.name}': writing {attr}={value} failed ({exc})") from exc

    @property
    def period_ns(self) -> int:
        return self._period_ns

    @property
    def pulse_ns(self) -> int:
        return self._pulse_ns

    @property
    def enabled(self) -> bool:
        return self._enabled

    def set_period_ns(self, period_ns: int) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns must be > 0, got {period_ns}")
        if self._pulse_ns > period_ns:  # the kernel refuses duty > period
            self._write("duty_cycle", 0)
            self._pulse_ns = 0
        self._write("period", period_ns)
        self._period_ns = period_ns

    def write_pulse_ns(self, pulse_ns: int) -> None:
        check_pulse(pulse_ns, self._period_ns)
        if pulse_ns != self._pulse_ns:
            self._write("duty_cycle", pulse_ns)
            self._pulse_ns = pulse_ns

    def enable(self, on: bool = True) -> None:
        self._write("enable", 1 if on else 0)
        self._enabled = on
