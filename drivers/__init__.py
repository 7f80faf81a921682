"""Device codecs (pure bytes <-> values) and drivers on top of the HAL ports."""
