"""JY901 IMU (WitMotion standard protocol): codec, streaming parser, commands, driver."""
