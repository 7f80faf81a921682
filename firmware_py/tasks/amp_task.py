"""The MFC fish's amplifier task: four AMD2012 channels, every pulse through the interlock.

Each activation takes the voltages requested in ``mfc.drive`` and hands each to
its channel's :class:`~drivers.interlock.AmpInterlock`, the last step before the
port write. The channels are armed only while the firmware is active and the
drive command is fresh; otherwise (not active, stopping, a stale or malformed
command, an error in this task) they are disarmed: they ramp to the safe level
at the slew limit and hold it. The interlock update runs whatever happened
before it in this task, so no exception here can stop a ramp. A channel whose
port refuses a write latches a fault: every channel is disarmed and a safe
stop is requested. Publishes ``amp.output``.

:meth:`AmpTask.reconfigure` takes a new ``[amplifier]`` while running (MAVLink PARAM_SET):
the envelope may only be narrowed inside the start-up one (itself inside the MFC limits
-500...+1500 V), the slew limit and the stale-command time only lowered. Each channel's
interlock clamps requests to the new envelope at once and ramps an output outside it in
at the slew limit (:meth:`~drivers.interlock.AmpInterlock.retune`). The calibration, the
period, the ePWM clock and the safe level are fixed while running.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from drivers.amd2012 import AmplifierConfig
from drivers.interlock import AmpChannelOutput, AmpInterlock
from firmware_py.context import BuildContext
from firmware_py.tasks.actuator import ActuatorTask
from firmware_py.tasks.live_reconfigure import Kind, live_kinds, take_section

log = logging.getLogger(__name__)

CHANNELS = ("amp1", "amp2", "amp3", "amp4")
#: what [amplifier] may change while running (see firmware_py.tasks.live_reconfigure)
LIVE: dict[str, Kind] = live_kinds(AmplifierConfig)  # the fields' "live" metadata
FIXED_WHY = "the calibration, PWM period, ePWM clock and safe level are set at start-up"


@dataclass(frozen=True, slots=True)
class AmpOutput:
    """``amp.output``: what each channel is putting out, and the clamp counts so far."""

    channels: tuple[AmpChannelOutput, ...]
    clamped_counts: tuple[int, ...]
    slew_limited_counts: tuple[int, ...]
    armed: bool
    all_at_safe_level: bool


class AmpTask(ActuatorTask):
    name = "amplifier"

    def __init__(self, ctx: BuildContext, cfg: AmplifierConfig, channels: tuple[str, ...] = CHANNELS,
                 source: str = "mfc.drive") -> None:
        super().__init__(ctx, source)
        self.startup = self.cfg = cfg
        self.reconfigured = 0
        self.interlocks = [AmpInterlock(ch, ctx.ports.pwm(ch), cfg, ctx.ports.clock) for ch in channels]
        self._safe_requests: tuple[None, ...] = (None,) * len(channels)  # every channel to its safe level
        sup = ctx.supervisor
        self._stale = sup.condition("amp-command-stale", "hold", self.name)
        self._invalid = sup.condition("amp-command-invalid", "hold", self.name)
        self._channel_fault = [sup.condition(f"amp-fault:{ch}", "safe-stop", self.name) for ch in channels]
        self.stale_commands = 0
        self.bad_commands = 0
        self.task_errors = 0

    # ---- the task --------------------------------------------------------------
    def run(self, now_ns: int) -> None:
        ils = self.interlocks
        try:
            requests = self._requests(now_ns)
        except Exception as exc:  # noqa: BLE001 - whatever failed, the channels below still ramp to safe
            self.task_errors += 1
            self._disarm_all(f"task error: {exc}")
            self.ctx.supervisor.report("amp-task-error", f"{type(exc).__name__}: {exc}", "safe-stop", source=self.name)
            requests = self._safe_requests
        outs = tuple([il.update(r) for il, r in zip(ils, requests)])
        for o, fault in zip(outs, self._channel_fault):
            if o.fault is not None:
                self._disarm_all(f"{o.channel} fault")
            fault.update(o.fault is not None, o.fault or "")
        try:
            self.ctx.topics.publish("amp.output", AmpOutput(
                outs, tuple([il.counts["clamped"] for il in ils]), tuple([il.counts["slew_limited"] for il in ils]),
                any(il.armed for il in ils), all(o.at_safe_level for o in outs)), now_ns)
        except Exception as exc:  # noqa: BLE001 - publishing is not worth a channel
            self.task_errors += 1
            log.warning("amp.output not published: %s", exc)

    def _requests(self, now_ns: int) -> tuple[float | None, ...]:
        n = len(self.interlocks)
        if self.stopping:
            self._disarm_all("not active")
            return self._safe_requests
        value, age_ms = self.setpoint(now_ns)
        if age_ms > self.cfg.stale_command_ms:
            if self._stale.update(True, f"no fresh '{self.topic}' for {age_ms:.0f} ms (limit "
                                  f"{self.cfg.stale_command_ms:g} ms): amplifiers to the safe level"):
                self.stale_commands += 1
                self._disarm_all("stale command")
            return self._safe_requests
        volts = getattr(value, "volts", None)
        if not isinstance(volts, tuple) or len(volts) != n:
            self.bad_commands += 1
            self._disarm_all("malformed command")
            self._invalid.update(True, f"'{self.topic}'.volts = {volts!r}, expected {n} numbers")
            return self._safe_requests
        self._stale.update(False)
        self._invalid.update(False)
        for il in self.interlocks:
            if not il.armed:
                il.arm()  # refused while the channel has a latched fault
        return volts

    def reconfigure(self, value: AmplifierConfig) -> None:
        """Take a new ``[amplifier]``. Raises LiveChangeRefused (nothing changed) for a fixed field,
        an envelope wider or a slew limit higher than at start-up."""
        def apply(changed: dict[str, Any]) -> None:
            for il in self.interlocks:  # one configuration for all: if the first takes it, all do
                il.retune(value)  # AmplifierConfigError (a ValueError) refuses it
        take_section(self, "amplifier", value, LIVE, apply, FIXED_WHY, "refused by the interlock")

    # ---- Armable ------------------------------------------------------------------
    def arm(self) -> bool:
        """Arming asks first: refused while a channel has a latched fault. The channels arm at the next
        activation that has a fresh command (while the firmware is active)."""
        latched = [il.channel for il in self.interlocks if il.fault is not None]
        if latched:
            log.warning("amplifiers: arm refused: latched fault on %s", ", ".join(latched))
        return not latched

    def disarm(self, reason: str) -> None:
        """Every channel to the safe level now (ramped at the slew limit)."""
        self._disarm_all(reason)

    def envelope(self) -> tuple[float, float, float]:
        """(min_volts, max_volts, slew_v_per_s) the interlocks enforce now (for a loop that must stay inside)."""
        lo, hi = self.interlocks[0].envelope_volts
        return lo, hi, self.cfg.slew_v_per_s

    def _disarm_all(self, reason: str) -> None:
        for il in self.interlocks:
            il.disarm(reason)

    # ---- Actuator ----------------------------------------------------------------
    def begin_safe_stop(self, reason: str) -> None:
        log.info("amplifiers: safe stop (%s): ramping to %.0f V", reason, self.cfg.safe_volts)
        super().begin_safe_stop(reason)
        self._disarm_all(reason)

    def is_safe(self) -> bool:
        return all(il.at_safe_level and not il.armed for il in self.interlocks)

    def final_state(self) -> dict[str, Any]:
        chans = {}
        for il in self.interlocks:
            written = il.pulse_ns is not None
            chans[il.channel] = {"volts_applied": round(il.volts_applied, 3) if written else None,
                                 "pulse_us": il.pulse_ns / 1e3 if il.pulse_ns is not None else None,
                                 "cmpa": il.cmpa, "armed": il.armed, "at_safe_level": il.at_safe_level, "fault": il.fault}
        return {"safe": self.is_safe(), "safe_volts": self.cfg.safe_volts, "channels": chans}

    # ---- Reporter ----------------------------------------------------------------
    def counters(self) -> dict[str, int]:
        total: dict[str, int] = {}
        for il in self.interlocks:
            for k, v in il.counts.items():
                total[k] = total.get(k, 0) + v
        total.update(stale_commands=self.stale_commands, bad_commands=self.bad_commands, task_errors=self.task_errors,
                     reconfigured=self.reconfigured)
        return total
