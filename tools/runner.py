"""Assemble a firmware on the simulated or the real ports: shared by run, bench, replay...

Everything a session is built from is given to :func:`open_session` up front: the
configuration (with what the command line put in it), the faults to inject into the
simulated hardware, the run log to record. The firmware is built once from it.
"""
from __future__ import annotations

import gc
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hal.clock import MonotonicClock, enable_realtime, restore_scheduling
from hal.linux import open_linux_ports
from hal.service import ServiceManager
from firmware_py.config import RobotConfig
from firmware_py.context import BuildContext
from firmware_py.firmware import Extension, Firmware
from firmware_py.profiles import Parts
from sim_hal.faults import FaultSpec, FaultSpecError
from sim_hal.plant_config import load_plant_config
from sim_hal.world import SimWorld

if TYPE_CHECKING:
    from tools.runlog.attach import RunRecording
    from tools.runlog.live import Address, LiveView

log = logging.getLogger(__name__)


@dataclass
class Session:
    firmware: Firmware
    world: SimWorld | None
    hal: str
    realtime: bool
    realtime_setup: Any = None
    recording: RunRecording | None = None
    live: LiveView | None = None

    def close(self) -> None:
        gc.unfreeze()  # what open_session froze can be collected again
        try:
            if self.live is not None:
                self.live.close()
            if self.recording is not None:
                self.recording.close()  # the run's outcome into the manifest
            self.firmware.close()
            if self.recording is not None:
                self.recording.finish()  # frames sent while the firmware closed, then the files
        finally:
            self.firmware.ports.close()
            if self.world is not None:
                self.world.close()
            if self.realtime_setup is not None:  # the process goes on (a sweep's next point, a test): as it was
                restore_scheduling(self.realtime_setup)


def check_startable(config: RobotConfig, profile: str | None = None) -> None:
    """Everything ``caudal run`` checks before its first tick, without running or opening anything.

    The firmware is built as for a run (on the simulated HAL, whatever the configuration's
    ``[hal]`` names: its ports are the doctor's business) with the link's transport left
    closed, and closed again. What ``run`` would refuse, this refuses with the same
    :class:`ConfigError`; ``caudal config --check`` is this.
    """
    load_plant_config(config.plant)
    world = SimWorld(config, profile or config.robot.profile)
    try:
        Firmware(config, world.ports, profile, check_only=True).close()
    finally:
        world.ports.close()
        world.close()


def open_session(config: RobotConfig, hal: str = "sim", realtime: bool = False,
                 profile: str | None = None, can_interface: str = "virtual",
                 can_channel: str | None = None, faults: Sequence[str | FaultSpec] = (),
                 log_dir: str | Path | None = None, log_timing: bool = True,
                 live: Address | None = None, live_rate_hz: float | None = None,
                 extend: Extension | None = None, service: ServiceManager | None = None) -> Session:
    """Firmware for ``config`` on ``hal`` ('sim' or 'linux'), started (active).

    ``faults`` are scheduled on the simulated hardware before the firmware is built
    (:class:`~sim_hal.faults.FaultSpecError` for one it cannot take); ``log_dir`` records
    the run there (:class:`~tools.runlog.layout.RunLogError` when it cannot); ``live`` serves
    the topics over the Foxglove WebSocket protocol (:class:`~tools.runlog.live.LiveViewError`); ``extend``
    adds the caller's parts to the profile's before the scheduler is built (a test's task);
    ``service`` is told READY=1 when the active firmware starts ticking, and fed by its loop (systemd's watchdog).
    """
    profile = profile or config.robot.profile
    world = None
    if faults and hal != "sim":
        raise FaultSpecError("faults are injected into the simulated hardware; use them with hal 'sim'")
    if hal == "sim":
        world = SimWorld(config, profile, realtime=realtime, can_interface=can_interface, can_channel=can_channel)
        ports = world.ports
    elif hal == "linux":
        ports = open_linux_ports(config.hal, MonotonicClock(spin_ns=config.scheduler.spin_us * 1000))
        realtime = True
    else:
        raise ValueError(f"unknown hal {hal!r}: use 'sim' or 'linux'")
    try:
        if world is None:
            fw = Firmware(config, ports, profile, extend=extend, service=service)
        else:
            for f in faults:
                world.faults.add(f)
            rows = world.faults.task_rows(config.scheduler.base_tick_hz)

            def injected(ctx: BuildContext, parts: Parts) -> None:
                parts.tasks.extend(rows)  # an injected task (task-overrun) is in the table from the start
                if extend is not None:
                    extend(ctx, parts)

            fw = Firmware(config, ports, profile, extend=injected, service=service)
            world.faults.attach_firmware(fw)
    except Exception:
        ports.close()
        if world is not None:
            world.close()
        raise
    if world is not None:
        fw.scheduler.add_before_tick(world.step)
    setup = enable_realtime(config.scheduler.realtime_priority) if realtime else None
    fw.start()
    session = Session(fw, world, hal, realtime, setup)
    if log_dir is not None:
        from tools.runlog.attach import RunRecording

        try:
            session.recording = RunRecording(session, Path(log_dir), timing=log_timing)
        except Exception:
            session.close()
            raise
    if live is not None:
        from tools.runlog.live import RATE_HZ, LiveView

        try:
            session.live = LiveView(fw, live, rate_hz=RATE_HZ if live_rate_hz is None else live_rate_hz)
        except Exception:
            session.close()
            raise
    # everything built so far lives for the whole run: keep it out of the garbage collector's
    # scans (measured: 2-3 us less per lockstep tick); objects made later are collected as usual
    gc.freeze()
    return session
