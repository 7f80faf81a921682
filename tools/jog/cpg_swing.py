"""The dolphin's swing from the jog tool: the firmware's CPG and IK tasks driving the motor and the servo.

:class:`Swing` runs the real :class:`~firmware_py.tasks.cpg_task.CpgTask` and
:class:`~firmware_py.tasks.ik_task.IkTask` (the seed's IK mapping and the
[ik] ranges) on the wall clock: each :meth:`Swing.step` advances the CPG by
the time that really passed, applies the rate-limited command, sends gamma2
to the motor as a position (within the motor's limits) and gamma1 to the
servo (one pulse per frame), and records what the motor reported, so the
swing it made can be measured against the set-points.
"""
from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

from drivers.servo_hs7940 import ServoConfig, ServoEncoder
from firmware_py.supervisor import Supervisor
from firmware_py.tasks.cpg_task import CpgTask
from firmware_py.tasks.ik_task import IkTask
from firmware_py.topics import Topics
from tools.jog.cpg_steer import CommandSlew
from tools.jog.motor_link import MotorLink


class ServoOut:
    """gamma1 to the servo: on its PWM port, or only encoded (``port`` None: dry run, or no servo)."""

    def __init__(self, cfg: ServoConfig, port: Any | None, mode: str) -> None:
        self.cfg = cfg
        self.port = port
        self.mode = mode
        self.enc = ServoEncoder(cfg)
        self.angle_deg = 0.0
        self.pulse_us: float | None = None
        self._next_s = 0.0

    def write(self, angle_deg: float, now_s: float, force: bool = False) -> None:
        if self.mode == "none" or (now_s < self._next_s and not force):
            return
        self._next_s = now_s + self.cfg.frame_period_ms / 1e3
        pulse = self.enc.encode(angle_deg)
        self.angle_deg, self.pulse_us = pulse.angle_deg_applied, pulse.pulse_us
        if self.port is not None:
            if self.port.period_ns != self.cfg.frame_period_ns:
                self.port.set_period_ns(self.cfg.frame_period_ns)
            self.port.write_pulse_ns(pulse.pulse_ns)
            if not self.port.enabled:
                self.port.enable(True)

    def to_neutral(self) -> None:
        """Ramp to 0 deg at [servo] stop_rate_deg_per_s (the firmware's safe stop); the neutral pulse stays on."""
        if self.mode == "none":
            return
        frame_s = self.cfg.frame_period_ms / 1e3
        step = self.cfg.stop_rate_deg_per_s * frame_s
        a = self.angle_deg
        while True:
            a = 0.0 if abs(a) <= step else a - math.copysign(step, a)
            self.write(a, time.monotonic(), force=True)
            if a == 0.0:
                return
            time.sleep(frame_s)


class Swing:
    def __init__(self, config: Any, cpg_config: Any, link: MotorLink, servo: ServoOut, slew: CommandSlew) -> None:
        self.topics = Topics()
        self.cpg = CpgTask(self.topics, cpg_config)
        self.ik = IkTask(self.topics, Supervisor(), config.kinematics.params(), config.ik)
        self.link = link
        self.servo = servo
        self.slew = slew
        self.motor_clamps = 0
        self.steps = 0
        self.t0 = self._last = time.monotonic()
        # (t, gamma2 set-point, motor angle reported, gamma1 set-point)
        self.samples: deque[tuple[float, float, float | None, float]] = deque(maxlen=20_000)

    def step(self) -> None:
        now = time.monotonic()
        now_ns = round(now * 1e9)
        cmd = self.slew.step(now - self._last)
        self._last = now
        if cmd is not None:
            self.cpg.set_command(cmd)
        self.cpg.run(now_ns)
        self.ik.run(now_ns)
        sp = self.ik.last
        if sp is not None:
            lo, hi = self.link.cfg.min_angle_deg, self.link.cfg.max_angle_deg
            g2 = min(max(sp.gamma2_deg, lo), hi)
            self.motor_clamps += g2 != sp.gamma2_deg
            self.link.aim(g2, check_faults=False)
        self.link.tick()
        if sp is not None:
            self.servo.write(sp.gamma1_deg, now)
            self.samples.append((now, sp.gamma2_deg, self.link.state.angle_deg, sp.gamma1_deg))
        self.steps += 1

    @property
    def resting(self) -> bool:
        """The swing has died away (after the amplitude was brought to 0)."""
        out = self.topics.value("cpg.output")
        return (self.slew.settled and not self.cpg.cpg.in_transition and out is not None
                and abs(out.xi1_deg) < 0.5 and abs(out.xi2_deg) < 0.5)

    def measure(self, until_s: float) -> dict[str, Any]:
        """Half peak-to-peak of the set-points and of the motor over the last two cycles before ``until_s``."""
        f = self.slew.applied.freq_hz
        since = until_s - 2.0 / f
        win = [s for s in self.samples if since <= s[0] <= until_s]
        motor = [s[2] for s in win if s[2] is not None]

        def half_p2p(xs: list[float]) -> float | None:
            return round((max(xs) - min(xs)) / 2.0, 3) if xs else None
        return {"window_s": round(until_s - since, 3), "samples": len(win),
                "gamma2_setpoint_amp_deg": half_p2p([s[1] for s in win]), "motor_amp_deg": half_p2p(motor),
                "motor_mean_deg": round(sum(motor) / len(motor), 3) if motor else None,
                "gamma1_setpoint_amp_deg": half_p2p([s[3] for s in win])}
