"""Procedures that bring a target to a result: a profile's run, calibrated units, the tilt-table
scale calibration and the production acceptance check."""
