"""An analog input through the Linux IIO sysfs interface."""
from __future__ import annotations

from pathlib import Path

from hal.adc import AnalogInput
from hal.config import AdcPortConfig
from hal.errors import HalError, PortUnavailableError


class IioAdc(AnalogInput):
    """``iio:deviceN/in_voltageM_raw`` times ``in_voltage[M]_scale`` (mV per LSB) + offset."""

    def __init__(self, name: str, cfg: AdcPortConfig) -> None:
        self.name = name
        dev = Path(cfg.sysfs_root) / f"iio:device{cfg.device}"
        self._raw = dev / f"in_voltage{cfg.channel}_raw"
        if not self._raw.exists():
            raise PortUnavailableError(
                name, f"{self._raw} does not exist",
                f"load the ADC's driver (ls {cfg.sysfs_root}) or set hal.adc.{name}.device/channel",
            )
        scale_file = next((p for p in (dev / f"in_voltage{cfg.channel}_scale", dev / "in_voltage_scale") if p.exists()), None)
        offset_file = dev / f"in_voltage{cfg.channel}_offset"
        self._scale_mv = float(scale_file.read_text()) if scale_file else 1.0
        self._offset = float(offset_file.read_text()) if offset_file.exists() else 0.0

    def read_volts(self) -> float:
        try:
            raw = int(self._raw.read_text())
        except (OSError, ValueError) as exc:
            raise HalError(f"ADC '{self.name}': reading {self._raw} failed ({exc})") from exc
        return (raw + self._offset) * self._scale_mv / 1000.0
