"""Fault injection for the simulated robot.

A fault is scheduled by a spec, ``NAME@START[+DURATION][:PARAMS]`` (see
:mod:`sim_hal.faults.spec`), on the world's :class:`FaultInjector`
(``world.faults``), from tests or from ``caudal run --fault``. The injections
act on the simulated hardware only — serial cables, the firmware's CAN bus end,
PWM and ADC ports, the clock, device emulators — never on the firmware's own
code: what the firmware does about them is the firmware's business, described
in ``docs/faults.md``.
"""
from sim_hal.faults.canbus import FaultBus, FaultPorts
from sim_hal.faults.catalog import all_kinds, kind, register
from sim_hal.faults.injector import FaultInjector
from sim_hal.faults.kinds import FaultEnv, FaultKind, Injection, Param
from sim_hal.faults.spec import GRAMMAR, FaultSpec, FaultSpecError, parse_spec

__all__ = ["GRAMMAR", "FaultBus", "FaultEnv", "FaultInjector", "FaultKind", "FaultPorts", "FaultSpec",
           "FaultSpecError", "Injection", "Param", "all_kinds", "kind", "parse_spec", "register"]
