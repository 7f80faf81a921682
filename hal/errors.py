"""Typed HAL errors; each message says what the user must do."""
from __future__ import annotations


class HalError(Exception):
    """Base of every HAL error."""


class PortUnavailableError(HalError):
    """A configured port does not exist or cannot be opened.

    ``port`` is the profile's name for it (``imu_peduncle``), ``fix`` what to do.
    """

    def __init__(self, port: str, problem: str, fix: str) -> None:
        self.port = port
        self.problem = problem
        self.fix = fix
        super().__init__(f"port '{port}': {problem}. {fix}")


class PortConfigError(HalError):
    """A port is asked for that the configuration does not define."""


class PortWriteError(HalError):
    """A write to an output port failed (the output state is unknown)."""
