"""Pure models of the robots (no I/O): tail kinematics, the CPG, drive signals."""
