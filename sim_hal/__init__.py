"""Simulated hardware behind the same ports as ``hal``: a virtual clock, CAN on
python-can's ``virtual`` bus (or SocketCAN ``vcan0``), serial lines as
in-memory pipes or real pseudo-terminals, recording PWM channels and simulated
ADCs, driven by plant models."""
