"""The analog input port."""
from __future__ import annotations

from abc import ABC, abstractmethod


class AnalogInput(ABC):
    """One analog input channel, read in volts."""

    name: str = "adc"

    @abstractmethod
    def read_volts(self) -> float:
        """The latest conversion, volts. Raises HalError when the read fails."""

    def close(self) -> None:
        """Release the channel."""
