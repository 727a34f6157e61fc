"""The 1.2 m one-way rail push: displacement error at the end of the move, drift in the hold."""

import pytest

from rig.model import imu


def test_rail_displacement_and_hold(run_profile, within_limits, seed):
    """And every sample of the unit estimated in time at the firmware's rate: a late one is
    flagged and its record dropped (limits: samples)."""
    metrics = run_profile("rail", seed=seed).metrics
    assert metrics["displacement"]["truth_m"] == pytest.approx(1.2, abs=1e-6)
    within_limits(metrics, "displacement", "samples")


@pytest.mark.sim_only
@pytest.mark.parametrize("chip", [6, 7], ids=lambda s: f"seed{s}")
def test_rail_on_the_slowest_and_fastest_sample_clocks(run_profile, within_limits, chip):
    """Seeds 6 and 7 draw the slowest and the fastest chip clocks of seeds 1-10 (-4,614 and
    +4,723 ppm): integrated at the nominal period, that alone made the push 0.9 % short or
    long. The tilt table measures the clock and the firmware integrates at the true period."""
    metrics = run_profile("rail", seed=chip).metrics
    drawn = imu.Sensor(metrics["imu"], chip).chip.clock_ppm
    assert metrics["calibration"]["scale"]["clock_ppm"] == pytest.approx(drawn, abs=25)
    within_limits(metrics, "displacement")
