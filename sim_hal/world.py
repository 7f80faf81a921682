"""The simulated robot: ports backed by emulators, and the plant behind them.

``SimWorld`` owns the clock (virtual in lockstep, monotonic in real time), a
:class:`~hal.ports.Ports` the firmware opens as it would the real ones, and a
list of devices (emulators and plant models) stepped to each tick's time
*before* the firmware's tasks run: what the firmware writes in tick k is seen by
the plant in tick k+1, as on the real robot.
"""
from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from typing import Any, Protocol

import can

from hal.clock import MonotonicClock
from hal.ports import Ports
from firmware_py.config import RobotConfig
from sim_hal.can_bus import CanWire
from sim_hal.clock import VirtualClock
from sim_hal.faults import FaultInjector, FaultPorts
from sim_hal.plant_config import PlantConfig, load_plant_config
from sim_hal.ht_motor_emulator import HtMotorEmulator
from sim_hal import mfc_plant, servo_plant
from sim_hal import jy901_emulator, netft_emulator
from sim_hal.plant import tank

log = logging.getLogger(__name__)
_ids = itertools.count(1)


class SimDevice(Protocol):
    name: str

    def step(self, now_ns: int) -> None: ...

    def close(self) -> None: ...


class SimWorld:
    def __init__(self, config: RobotConfig, profile: str | None = None, realtime: bool = False,
                 can_interface: str = "virtual", can_channel: str | None = None) -> None:
        self.config = config
        self.profile = profile or config.robot.profile
        self.plant: PlantConfig = load_plant_config(config.plant)
        self.clock: VirtualClock | MonotonicClock = (
            MonotonicClock(spin_ns=config.scheduler.spin_us * 1000) if realtime else VirtualClock()
        )
        self.ports: Ports = FaultPorts(self.clock)  # hal Ports whose CAN ends take injected faults
        self.devices: list[SimDevice] = []
        # devices whose step raised: no longer stepped (hardware that died), closed with the rest
        self.failures: list[dict[str, Any]] = []
        self._dead: list[SimDevice] = []
        self.can_interface = can_interface
        self.can_channel = can_channel or f"caudal-sim-{next(_ids)}"
        self._channel_named = can_channel is not None  # named: shared by name (python-can) in real time
        self._can_wire: CanWire | None = None  # 'virtual' on the world's own channel (open_can)
        # True while the devices step: a frame sent then is a device's (a recorder's tap on the wire tells the
        # firmware's frames from the devices' by it)
        self.stepping = False
        self.faults = FaultInjector(self)  # the fault schedule (sim_hal.faults), stepped first
        self._closers: list[Callable[[], None]] = []
        self.tank: Any = None  # the tail in the water (sim_hal.plant.tank.HydroTail), when the fluid model is on
        self.netft: Any = None  # the F/T box of the thrust rig (sim_hal.netft_emulator), with [rig] enabled
        _ROBOTS[self.profile](self)

    # ---- building ------------------------------------------------------------
    def open_can(self) -> can.BusABC:
        """A new bus end on the world's CAN channel (firmware and emulators each get one).

        On 'virtual', in lockstep, or in real time on the world's own channel (no ``can_channel``
        given: only this world's ends are on it, all used on the scheduler's thread): an end of the
        world's :class:`~sim_hal.can_bus.CanWire`, stamped by the world's clock. No threads, so no
        locks or per-receiver deep copies: python-can's virtual bus costs a real-time motor task
        about 30 us a frame on a Pi-class CPU, a tenth of its budget for each frame sent. A channel
        the caller names in real time, or another interface: python-can's bus, which threads and
        other code opening that channel by name can share."""
        wire = self.can_wire()
        if wire is not None:
            return wire.open()
        return can.Bus(interface=self.can_interface, channel=self.can_channel)

    def can_wire(self) -> CanWire | None:
        """The world's :class:`~sim_hal.can_bus.CanWire` when its CAN is one (see :meth:`open_can`), else None."""
        if self.can_interface == "virtual" and (not self.clock.realtime or not self._channel_named):
            if self._can_wire is None:
                self._can_wire = CanWire(self.can_channel, self.clock)
            return self._can_wire
        return None

    def add_device(self, device: SimDevice) -> None:
        self.devices.append(device)

    def on_close(self, fn: Callable[[], None]) -> None:
        self._closers.append(fn)

    # ---- running -------------------------------------------------------------
    def step(self, tick: int, now_ns: int) -> None:
        failed: list[tuple[SimDevice, Exception]] = []
        self.stepping = True
        try:
            for d in self.devices:
                try:
                    d.step(now_ns)
                except Exception as exc:  # noqa: BLE001 - a simulated device that crashes dies; the firmware runs on
                    failed.append((d, exc))
        finally:  # a stop signal raised inside a device's step: what is sent after it is the firmware's
            self.stepping = False
        for d, exc in failed:
            self._died(d, now_ns, exc)

    def _died(self, d: SimDevice, now_ns: int, exc: Exception) -> None:
        """A device's step raised: it is taken out, as hardware that fails (the firmware sees it go
        silent and does what it does about that), and the failure is kept for the run summary."""
        self.devices.remove(d)
        self._dead.append(d)
        t0 = self.faults.t0_ns
        at_s = round((now_ns - (t0 if t0 is not None else now_ns)) / 1e9, 6)
        self.failures.append({"device": d.name, "at_s": at_s, "error": f"{type(exc).__name__}: {exc}"})
        log.error("simulated %s failed at %.3f s (%s: %s); it is no longer stepped", d.name, at_s,
                  type(exc).__name__, exc)
        log.debug("simulated %s failed", d.name, exc_info=exc)

    def device(self, name: str) -> SimDevice:
        for d in self.devices:
            if d.name == name:
                return d
        raise KeyError(f"no simulated device named {name!r}; have {[d.name for d in self.devices]}")

    def close(self) -> None:
        for d in reversed(self.devices + self._dead):
            try:
                d.close()
            except Exception as exc:  # noqa: BLE001 - close the rest
                log.warning("closing simulated %s failed: %s", d.name, exc)
        for fn in reversed(self._closers):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - one failing closer must not keep the others from closing
                log.warning("closing failed: %s", exc)


def _build_dolphin(world: SimWorld) -> None:
    """The dolphin's simulated hardware (each device issue adds its part here)."""
    world.ports.add("can", "motor", world.open_can)
    motor = HtMotorEmulator.for_world(world)
    world.add_device(motor)
    servo = servo_plant.install(world)  # PWM port 'servo' + the HS-7940TN plant
    jy901_emulator.install(world)  # world.tail (TailPlant) + two JY901s on serial 'imu_peduncle', 'imu_fluke'
    tail = world.tail
    servo.load = lambda angle_deg: tail.disc_load_deg(0, angle_deg)  # the tendons pull back on the discs
    motor.plant.load = lambda angle_deg: tail.disc_load_deg(1, angle_deg)
    tank.install(world)  # [plant.fluid] or [rig] enabled: world.tank, the passive joint from the water
    netft_emulator.install(world)  # [rig] enabled: the F/T box on UDP, datagram port [rig.ft] port


def _build_mfc_fish(world: SimWorld) -> None:
    """The MFC fish's simulated hardware."""
    mfc_plant.install(world)  # PWM amp1..amp4, ADC strain1/strain2 + amplifiers, bimorphs, gauges


_ROBOTS: dict[str, Callable[[SimWorld], None]] = {"dolphin": _build_dolphin, "mfc-fish": _build_mfc_fish}
