"""rig: a hardware-in-the-loop test rig for MPU6050 inertial firmware on an Arduino Uno."""

__version__ = "0.1.0"

SEED_MAX = 2**32 - 1
"""Seeds of emulated units run from 0 to this: 32 bits, which every JSON reader holds exactly."""


class RigError(Exception):
    """An error a user can act on: its message names the thing and the fix."""


class FixtureNotPerformed(RigError):
    """The fixture was not performed as prompted: a move the firmware never saw begin or end, or
    a pose its sensor does not read. On the tilt table's scale calibration this fails the unit's
    scale items (rig accept) rather than ending the check: a unit whose sensor does not see the
    turns cannot be told from one that was not turned."""
