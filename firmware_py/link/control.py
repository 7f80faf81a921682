"""What the ground station can change: arming, and the swing.

Arming is the firmware lifecycle plus every part that has ``arm()`` and
``disarm(reason)`` (the amplifiers' HV interlock). Disarm: ``active ->
stopping``; the actuators, which only move while the lifecycle is active,
drive their safe state; once every actuator reports safe, ``stopping ->
inactive``. Arm: ``inactive -> active`` and each armable part's ``arm()``.

The swing is steered through the public ``set_command`` of the task that
makes it (the CPG task on the dolphin, the drive-signal task on the MFC
fish), found in the profile's parts when it is first needed. Either keyword
arguments (``amp_deg=..., dir_deg=...`` or ``a1=..., a2=...``) or one command
dataclass (the task's ``command``, with those fields replaced) are accepted.
"""
from __future__ import annotations

import dataclasses
import inspect
import logging
import math
from typing import Any

from firmware_py.lifecycle import Lifecycle, State
from firmware_py.profiles.common import Parts
from firmware_py.supervisor import Supervisor

log = logging.getLogger(__name__)

ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
Result = tuple[int, str]


def part_objects(parts: Parts) -> list[Any]:
    """Every object of the profile: named objects, actuators, reporters and task-table rows."""
    seen: dict[int, Any] = {}
    rows = [getattr(t.run, "__self__", None) for t in parts.tasks]
    for obj in [*parts.objects.values(), *parts.actuators, *parts.reporters, *rows]:
        if obj is not None and id(obj) not in seen:
            seen[id(obj)] = obj
    return list(seen.values())


class Arming:
    def __init__(self, lifecycle: Lifecycle, supervisor: Supervisor, parts: Parts, exclude: Any = None) -> None:
        self.lifecycle = lifecycle
        self.supervisor = supervisor
        self.parts = parts
        self.exclude = exclude
        self.disarming = False
        self.counts = {"arms": 0, "disarms": 0, "arm_refused": 0}

    @property
    def armed(self) -> bool:
        return self.lifecycle.state is State.ACTIVE

    def _armables(self) -> list[Any]:
        return [o for o in part_objects(self.parts) if o is not self.exclude
                and callable(getattr(o, "arm", None)) and callable(getattr(o, "disarm", None))]

    def arm(self) -> Result:
        st = self.lifecycle.state
        if self.supervisor.stop_request is not None or st is State.FINALIZED:
            return self._refuse(DENIED, "arm refused: the firmware is stopping")
        if st is State.STOPPING:
            if self.disarming:
                return self._refuse(TEMPORARILY_REJECTED, "arm refused: disarm still in progress")
            return self._refuse(DENIED, "arm refused: safe stop in progress")
        if st is State.UNCONFIGURED:
            return self._refuse(DENIED, "arm refused: the firmware is not configured")
        blocking = [n for n in self.supervisor.active_names() if self._action(n) in ("safe-stop", "hold")]
        if blocking:
            return self._refuse(FAILED, "arm refused: active fault " + ", ".join(blocking))
        if st is State.INACTIVE:
            self.lifecycle.activate()
        for part in self._armables():
            if part.arm() is False:
                return self._refuse(FAILED, f"arm refused by {getattr(part, 'name', type(part).__name__)}")
        self.counts["arms"] += 1
        return ACCEPTED, "armed"

    def _action(self, fault: str) -> str:
        for f in reversed(self.supervisor.faults):
            if f.name == fault:
                return f.action
        return "log"

    def _refuse(self, code: int, text: str) -> Result:
        self.counts["arm_refused"] += 1
        log.warning("%s", text)
        return code, text

    def disarm(self, reason: str) -> Result:
        for part in self._armables():
            part.disarm(reason)
        if self.lifecycle.state is State.ACTIVE:
            self.lifecycle.begin_stop()
            self.disarming = True
            self.counts["disarms"] += 1
            self.poll()
        return ACCEPTED, "disarmed" if not self.disarming else "disarming"

    def poll(self) -> None:
        """Finish a disarm once every actuator is safe."""
        if not self.disarming:
            return
        if self.lifecycle.state is not State.STOPPING:
            self.disarming = False
            return
        if all(_safe(a) for a in self.parts.actuators):
            self.lifecycle.stopped()
            self.disarming = False
            log.info("disarmed: every actuator is safe")


def _safe(a: Any) -> bool:
    try:
        return bool(a.is_safe())
    except Exception:  # noqa: BLE001 - an actuator that cannot tell is not safe
        return False


class Steering:
    """MANUAL_CONTROL and start/pause -> the swing task's ``set_command``."""

    def __init__(self, parts: Parts, amp_max_deg: float, deadband: float) -> None:
        self.parts = parts
        self.amp_max_deg = amp_max_deg
        self.deadband = deadband
        self.paused = False
        self.last: dict[str, float] | None = None  # the last swing asked for
        self.counts = {"manual_applied": 0, "manual_refused": 0}

    def target(self) -> Any:
        found = [o for o in part_objects(self.parts) if callable(getattr(o, "set_command", None))]
        found.sort(key=lambda o: 0 if _names(o) & {"amp_deg", "dir_deg", "a1", "a2"} else 1)
        return found[0] if found else None

    def swing(self, x: float, y: float) -> dict[str, float] | None:
        """Stick (x forward, y right, each -1..1) -> the fields to change, for the target found."""
        t = self.target()
        if t is None:
            return None
        mag = min(1.0, math.hypot(x, y))
        mag = 0.0 if mag < self.deadband else mag
        names = _names(t)
        if {"amp_deg", "dir_deg"} <= names:
            out = {"amp_deg": mag * self.amp_max_deg}
            if mag > 0:
                out["dir_deg"] = math.degrees(math.atan2(x, y)) % 360.0
            return out
        if {"a1", "a2"} <= names:  # bimorph I follows y, bimorph II follows x
            return {"a1": 0.0 if mag == 0 else max(-1.0, min(1.0, y)), "a2": 0.0 if mag == 0 else max(-1.0, min(1.0, x))}
        return None

    def manual(self, x: float, y: float) -> Result:
        change = self.swing(x, y)
        if change is None:
            self.counts["manual_refused"] += 1
            return UNSUPPORTED, "no swing task takes direction/amplitude in this profile"
        if not self.paused:
            try:
                apply_command(self.target(), change)
            except ValueError as exc:  # the swing task refused it (its own limits); nothing changed
                self.counts["manual_refused"] += 1
                return DENIED, str(exc)
        self.last = change
        self.counts["manual_applied"] += 1
        return ACCEPTED, "swing set"

    def pause(self) -> Result:
        t = self.target()
        if t is None:
            return UNSUPPORTED, "no swing task in this profile"
        zero = {k: 0.0 for k in ("amp_deg", "a1", "a2") if k in _names(t)}
        if not zero:
            return UNSUPPORTED, "the swing task takes no amplitude"
        if not self.paused:
            self.last = self.last or _current(t, zero)
        try:
            apply_command(t, zero)
        except ValueError as exc:
            return DENIED, str(exc)
        self.paused = True
        return ACCEPTED, "swing paused"

    def keep_paused(self, changed: dict[str, Any]) -> None:
        """While paused, a swing amplitude set another way (``changed`` fields of a PARAM_SET) is kept
        for resume, not swung."""
        t = self.target() if self.paused else None
        if t is None:
            return
        zero = {k: 0.0 for k in ("amp_deg", "a1", "a2") if k in _names(t)}
        picked = {k: float(v) for k, v in changed.items() if k in zero}
        if picked:
            self.last = {**(self.last or {}), **picked}
            apply_command(t, zero)

    def resume(self) -> Result:
        t = self.target()
        if t is None:
            return UNSUPPORTED, "no swing task in this profile"
        if self.paused and self.last:
            try:
                apply_command(t, self.last)
            except ValueError as exc:
                return DENIED, str(exc)
        self.paused = False
        return ACCEPTED, "swing running"


def _names(target: Any) -> set[str]:
    """The field names ``set_command`` takes: keywords, or the fields of the task's command."""
    try:
        params = inspect.signature(target.set_command).parameters
    except (TypeError, ValueError):
        return set()
    kw = {n for n, p in params.items() if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    cur = getattr(target, "command", None)
    if dataclasses.is_dataclass(cur) and len(params) == 1:
        return {f.name for f in dataclasses.fields(cur)}
    return kw


def _current(target: Any, like: dict[str, float]) -> dict[str, float]:
    cur = getattr(target, "command", None)
    return {k: float(getattr(cur, k)) for k in like if isinstance(getattr(cur, k, None), (int, float))}


def apply_command(target: Any, change: dict[str, float]) -> None:
    cur = getattr(target, "command", None)
    params = inspect.signature(target.set_command).parameters
    if dataclasses.is_dataclass(cur) and len(params) == 1 and not set(change) <= set(params):
        target.set_command(dataclasses.replace(cur, **change))  # type: ignore[type-var]
    else:
        target.set_command(**change)
