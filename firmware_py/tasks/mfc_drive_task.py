"""The MFC fish's drive-signal task: X1, X2 (eqs. 3-4) -> four channel voltages.

Each activation advances :class:`~firmware_py.models.mfc_drive.DriveGenerator`
by the time since the last one and publishes ``mfc.drive``: X1, X2, the
parameters in effect and the commanded voltage of each amplifier channel
(complementary pairs: amp1/amp2 follow X1, amp3/amp4 follow X2). These are
*requests*: the amplifier task passes each through the interlock, which alone
decides what reaches the amplifier. While the firmware is not active the
signals are zero (the amplifier task holds the safe level anyway).

:meth:`MfcDriveTask.set_command` is the entry point for a ground station (the
MAVLink link): keyword-only, ``None`` leaves a parameter as it is.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

from firmware_py.config.mfc import MfcConfig
from firmware_py.lifecycle import Lifecycle
from firmware_py.models.mfc_drive import DriveCommand, DriveGenerator, DriveLimits, bimorph_volts
from firmware_py.topics import Topics

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class MfcDrive:
    """``mfc.drive``: the drive signals and the voltage requested of each channel."""

    x1: float
    x2: float
    a1: float
    a2: float
    f1_hz: float
    f2_hz: float
    omega_deg: float
    volts: tuple[float, float, float, float]  # amp1..amp4
    active: bool


class MfcDriveTask:
    name = "mfc_drive"

    def __init__(self, topics: Topics, lifecycle: Lifecycle, cfg: MfcConfig) -> None:
        self.topics = topics
        self.lifecycle = lifecycle
        self.cfg = cfg
        limits = DriveLimits(max_freq_hz=cfg.max_freq_hz, amp_rate_per_s=cfg.amp_rate_per_s,
                             freq_rate_hz_per_s=cfg.freq_rate_hz_per_s, phase_rate_deg_per_s=cfg.phase_rate_deg_per_s)
        self.generator = DriveGenerator(DriveCommand(cfg.a1, cfg.a2, cfg.f1_hz, cfg.f2_hz, cfg.omega_deg), limits)
        self._last_ns: int | None = None
        self.commands = 0

    def set_command(self, *, a1: float | None = None, a2: float | None = None, f1_hz: float | None = None,
                    f2_hz: float | None = None, omega_deg: float | None = None) -> DriveCommand:
        """Change the swimming command (clamped to the configured ranges; NaN raises MfcCommandError)."""
        cmd = self.generator.set_command(a1=a1, a2=a2, f1_hz=f1_hz, f2_hz=f2_hz, omega_deg=omega_deg)
        self.commands += 1
        log.info("mfc command: A1 %.3f A2 %.3f f1 %.3f Hz f2 %.3f Hz omega %.1f deg",
                 cmd.a1, cmd.a2, cmd.f1_hz, cmd.f2_hz, cmd.omega_deg)
        return cmd

    @property
    def command(self) -> DriveCommand:
        return self.generator.command

    def run(self, now_ns: int) -> None:
        dt_s = 0.0 if self._last_ns is None else max(0, now_ns - self._last_ns) / 1e9
        self._last_ns = now_ns
        active = self.lifecycle.active
        s = self.generator.step(dt_s)
        x1, x2 = (s.x1, s.x2) if active else (0.0, 0.0)
        volts = bimorph_volts(x1, x2, self.cfg.drive_min_volts, self.cfg.drive_max_volts)
        a = s.applied
        self.topics.publish("mfc.drive", MfcDrive(x1, x2, a.a1, a.a2, a.f1_hz, a.f2_hz, a.omega_deg, volts, active), now_ns)

    def counters(self) -> dict[str, int]:
        return {"commands": self.commands, "clamped": self.generator.clamped, "rejected": self.generator.rejected}
