"""Calibration converges on the still fixture, within the limits."""


def test_calibration_converges_on_still(run_profile, within_limits, seed):
    metrics = run_profile("still", seed=seed).metrics
    assert metrics["calibration"]["converged"] is True
    within_limits(metrics, "calibration")
