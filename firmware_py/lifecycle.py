"""The firmware's lifecycle, after ros2_control's managed nodes.

``unconfigured -> inactive -> active -> stopping -> inactive -> finalized``.
Actuator commands are refused unless the state is ``active``; ``stopping``
is the safe stop in progress (actuators ramp to their safe state).
"""
from __future__ import annotations

import enum
import logging

log = logging.getLogger(__name__)


class State(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    STOPPING = "stopping"
    FINALIZED = "finalized"


class LifecycleError(Exception):
    """A transition that is not allowed from the current state."""


class NotActiveError(LifecycleError):
    """An actuator command while the firmware is not active."""


_ALLOWED: dict[State, set[State]] = {
    State.UNCONFIGURED: {State.INACTIVE, State.FINALIZED},
    State.INACTIVE: {State.ACTIVE, State.FINALIZED},
    State.ACTIVE: {State.STOPPING},
    State.STOPPING: {State.INACTIVE},
    State.FINALIZED: set(),
}


class Lifecycle:
    def __init__(self) -> None:
        self.state = State.UNCONFIGURED
        self.history: list[State] = [self.state]
        self.activations = 0  # how many times it went active: a safe stop latches until the next one

    def _go(self, to: State) -> None:
        if to not in _ALLOWED[self.state]:
            raise LifecycleError(f"cannot go from {self.state.value} to {to.value}")
        log.info("lifecycle: %s -> %s", self.state.value, to.value)
        self.state = to
        self.history.append(to)

    def configure(self) -> None:
        self._go(State.INACTIVE)

    def activate(self) -> None:
        self._go(State.ACTIVE)
        self.activations += 1

    def begin_stop(self) -> None:
        self._go(State.STOPPING)

    def stopped(self) -> None:
        self._go(State.INACTIVE)

    def finalize(self) -> None:
        self._go(State.FINALIZED)

    @property
    def active(self) -> bool:
        return self.state is State.ACTIVE

    def require_active(self, what: str) -> None:
        if self.state is not State.ACTIVE:
            raise NotActiveError(f"{what} refused: the firmware is {self.state.value}, not active")
