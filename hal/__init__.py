"""The ports the firmware needs, and their Linux implementations.

CAN is python-can's :class:`can.BusABC` and serial is pyserial's
:class:`serial.SerialBase` themselves; this package adds only what they lack:
a clock, PWM outputs, analog inputs, and a :class:`~hal.ports.Ports` registry
that hands a profile its named ports whichever hardware backs them.
"""
from hal.clock import Clock
from hal.errors import HalError, PortConfigError, PortUnavailableError
from hal.pwm import PwmOutput
from hal.adc import AnalogInput
from hal.ports import Ports

__all__ = [
    "AnalogInput",
    "Clock",
    "HalError",
    "PortConfigError",
    "PortUnavailableError",
    "Ports",
    "PwmOutput",
]
