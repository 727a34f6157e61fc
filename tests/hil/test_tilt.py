"""90 degree tilts about y (pitch) and x (roll): peak and steady tilt error, on units calibrated
for offsets and scale (runner.calibrated_unit)."""

import pytest


@pytest.mark.parametrize("profile", ["tilt", "tilt-roll"])
def test_tilt_error(run_profile, within_limits, seed, profile):
    """And every sample estimated in time (limits: samples), as on the rail."""
    metrics = run_profile(profile, seed=seed).metrics
    within_limits(metrics, "angle", "samples")
