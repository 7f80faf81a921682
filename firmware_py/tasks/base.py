"""What every task and actuator offers the firmware.

A task is any object whose ``run(now_ns)`` does one activation; a profile
puts it in the task table with a :class:`~firmware_py.scheduler.TaskSpec`.
An *actuator* task also implements :class:`Actuator`: it refuses to move
unless the lifecycle is active, and knows how to bring its hardware to a safe
state (motor off, amplifiers ramped to their safe level) while the scheduler
keeps ticking during the safe stop.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Actuator(Protocol):
    name: str

    def begin_safe_stop(self, reason: str) -> None:
        """Start driving the hardware to its safe state (called once)."""
        ...

    def is_safe(self) -> bool:
        """True once the hardware is in its safe state."""
        ...

    def final_state(self) -> dict[str, Any]:
        """The actuator's state for the run summary (must say whether it is safe/off)."""
        ...


@runtime_checkable
class Reporter(Protocol):
    """A part that adds counters to the run summary (``summary()['counters'][name]``)."""

    name: str

    def counters(self) -> dict[str, Any]: ...
