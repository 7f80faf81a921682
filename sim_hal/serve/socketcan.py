"""Is a SocketCAN channel there? (for ``caudal sim``'s callers and the tests that need vcan0)."""
from __future__ import annotations

import can


def socketcan_up(channel: str = "vcan0") -> bool:
    """True when a SocketCAN socket can be bound to ``channel`` (the kernel has CAN and the link exists)."""
    try:
        bus = can.Bus(interface="socketcan", channel=channel)
    except (OSError, can.CanError, ImportError):
        return False
    bus.shutdown()
    return True
