"""rig: a hardware-in-the-loop test rig for MPU6050 inertial firmware on an Arduino Uno."""

__version__ = "0.1.0"


class RigError(Exception):
    """An error a user can act on: its message names the thing and the fix."""
