"""What the driver writes to a JY901 at start-up (the ``[imu.device]`` table)."""
from __future__ import annotations

from dataclasses import dataclass, field

from drivers.jy901 import protocol as p


@dataclass(frozen=True, slots=True)
class Jy901Config:
    apply: bool = field(default=True, metadata={
        "doc": "write rate, baud and content to the device at start-up and verify them by reading back; "
               "false leaves the device as it is and only listens"})
    rate_hz: float = field(default=200.0, metadata={
        "choices": p.RATES_HZ, "unit": "Hz", "doc": "output rate (RRATE); 125 Hz exists on some units only"})
    baud: int = field(default=115200, metadata={
        "choices": p.BAUDS, "unit": "bit/s", "doc": "UART bit rate the device is switched to (BAUD)"})
    content: tuple[str, ...] = field(default=("accel", "rate", "angles"), metadata={
        "doc": "frames the device outputs (RSW): any of " + ", ".join(p.CONTENT_NAMES)})
    save: bool = field(default=True, metadata={
        "doc": "save the settings in the device's flash once verified (they survive a power cycle)"})
    verify_timeout_ms: float = field(default=300.0, metadata={
        "min": 20.0, "max": 5000.0, "unit": "ms", "doc": "wait this long for the read-back reply before retrying"})
    retries: int = field(default=3, metadata={
        "min": 1, "max": 20, "doc": "configuration attempts (per baud rate probed) before giving up"})
    baud_switch_ms: float = field(default=30.0, metadata={
        "min": 5.0, "max": 1000.0, "unit": "ms",
        "doc": "after writing BAUD, wait this long (the command must leave at the old rate) before the host switches"})
    probe_bauds: tuple[int, ...] = field(default=(9600, 115200, 921600, 230400, 460800, 57600, 38400, 19200, 4800), metadata={
        "doc": "bit rates tried in turn when the device does not answer at the port's; [] = no probing"})

    def __post_init__(self) -> None:
        if not self.content:
            raise ValueError("imu.device.content is empty: the device would send nothing; "
                             "list at least 'angles' or 'quaternion'")
        for name in self.content:
            if name not in p.CONTENT_BITS:
                raise ValueError(f"imu.device.content: unknown output {name!r}; choose from {', '.join(p.CONTENT_NAMES)}")
        if len(set(self.content)) != len(self.content):
            raise ValueError(f"imu.device.content lists an output twice: {list(self.content)}")
        for b in self.probe_bauds:
            if b not in p.BAUDS:
                raise ValueError(f"imu.device.probe_bauds: {b} is not a JY901 baud rate; use "
                                 + ", ".join(str(x) for x in p.BAUDS))
        need = self.bytes_per_s
        have = self.baud / p.BITS_PER_BYTE
        if need > have:
            raise ValueError(
                f"imu.device: {len(self.content)} frames x {self.rate_hz:g} Hz = {need:.0f} bytes/s does not fit "
                f"{self.baud} baud ({have:.0f} bytes/s); raise imu.device.baud, lower rate_hz or drop outputs")

    @property
    def rsw(self) -> int:
        return p.rsw_from_content(self.content)

    @property
    def rrate(self) -> int:
        return p.rate_code(self.rate_hz)

    @property
    def baud_code(self) -> int:
        return p.baud_code(self.baud)

    @property
    def bytes_per_s(self) -> float:
        return len(self.content) * self.rate_hz * p.FRAME_LEN
