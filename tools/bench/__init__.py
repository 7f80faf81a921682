"""``caudal bench``: the control loop measured against the physical limits (SPEC §8).

One run measures the real-time loop against C ``cyclictest`` (:mod:`.rtloop`,
:mod:`.cyclic`), the firmware's per-tick CPU time and the lockstep speed of both
profiles (:mod:`.lockstep`), the JY901 parser, the CAN driver and emulator, the
telemetry link and the firmware process's memory (:mod:`.process`), checks the
figures against the goals (:mod:`.goals`) and prints them (:mod:`.report`).
:func:`tools.bench.suite.run_suite` is the entry point; ``tools.cmd_bench`` the
command line.
"""
