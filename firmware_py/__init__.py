"""The firmware: scheduler, lifecycle, supervisor, models, tasks and robot profiles.

Nothing here knows whether the ports are real or simulated."""
