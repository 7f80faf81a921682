"""Real ports on a Linux companion computer."""
from hal.linux.ports import open_linux_ports

__all__ = ["open_linux_ports"]
