"""``caudal doctor``: check that every port a configuration names exists and answers.

Each check returns :class:`Check` values: what was looked at, ``ok`` / ``warn`` /
``fail``, what was found, and for anything not ok what to do about it. Nothing
here moves an actuator: PWM channels are read, never written; the only frame
sent is the motor's read-only status request (``--listen-only`` leaves that out).
"""
from tools.doctor.report import Check, Status

__all__ = ["Check", "Status"]
