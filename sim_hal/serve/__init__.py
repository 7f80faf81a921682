"""The simulated hardware as its own process (``caudal sim``): CAN on a shared channel,
serial lines on ptys, PWM and ADC as a fake sysfs tree, and the configuration the
firmware needs to reach them."""
from sim_hal.serve.server import DEFAULT_DIR, ServeOptions, SimServeError, SimServer

__all__ = ["DEFAULT_DIR", "ServeOptions", "SimServeError", "SimServer"]
