"""``[imu]``: the two JY901s of the dolphin (end of the caudal peduncle, fluke)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from drivers.jy901.config import Jy901Config
from firmware_py.supervisor import Action

_ACTIONS = ("log", "degrade", "hold", "safe-stop")


@dataclass(frozen=True, slots=True)
class ImuConfig:
    peduncle_port: str = field(default="imu_peduncle", metadata={"doc": "serial port name of the IMU at the end of the caudal peduncle"})
    fluke_port: str = field(default="imu_fluke", metadata={"doc": "serial port name of the fluke's IMU"})
    fluke_enabled: bool = field(default=True, metadata={"doc": "false: no fluke IMU (beta and the attack angle are not computed)"})
    stale_timeout_ms: float = field(default=100.0, metadata={
        "min": 5.0, "max": 60000.0, "unit": "ms", "doc": "no orientation frame for this long is a fault (imu-stale:NAME)"})
    startup_grace_ms: float = field(default=1000.0, metadata={
        "min": 0.0, "max": 60000.0, "unit": "ms", "doc": "time after start for the device to be found and configured"})
    fault_action: Action = field(default="degrade", metadata={
        "choices": _ACTIONS, "doc": "what a stale or missing IMU does: degrade = the attack angle is reported invalid "
                                    "and the control chain keeps running; safe-stop stops the robot"})
    orientation: Literal["angles", "quaternion"] = field(default="angles", metadata={
        "doc": "which frames give the orientation: Euler angles (0x53) or the quaternion (0x59)"})
    peduncle_rest_rpy_deg: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata={
        "min": -180.0, "max": 180.0, "unit": "deg", "doc": "roll, pitch, yaw the peduncle IMU reads with the tail straight"})
    fluke_rest_rpy_deg: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0), metadata={
        "min": -180.0, "max": 180.0, "unit": "deg", "doc": "roll, pitch, yaw the fluke IMU reads with the tail straight"})
    rest_capture_frames: int = field(default=0, metadata={
        "min": 0, "max": 10000, "doc": "0: use the *_rest_rpy_deg; N: the mean of the first N orientations is the rest pose "
                                      "(start with the tail straight and still)"})
    plane_min_theta_deg: float = field(default=2.0, metadata={
        "min": 0.0, "max": 45.0, "unit": "deg", "doc": "below this bend the bending plane is held (phi is undefined at 0)"})
    initial_plane_deg: float = field(default=0.0, metadata={
        "min": -90.0, "max": 90.0, "unit": "deg", "doc": "bending plane before the tail first bends (0 = yaw, 90 = pitch)"})
    device: Jy901Config = field(default_factory=Jy901Config)

    def __post_init__(self) -> None:
        if self.peduncle_port == self.fluke_port and self.fluke_enabled:
            raise ValueError(f"imu.peduncle_port and imu.fluke_port are both {self.peduncle_port!r}: give each IMU its own port")
        if self.device.apply and self.orientation not in self.device.content:
            raise ValueError(f"imu.orientation = {self.orientation!r} but imu.device.content does not output it: "
                             f"add {self.orientation!r} to imu.device.content")
