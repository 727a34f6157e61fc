"""The 1.2 m one-way rail push: displacement error at the end of the move, drift in the hold."""

import pytest


def test_rail_displacement_and_hold(run_profile, within_limits, seed):
    metrics = run_profile("rail", seed=seed).metrics
    assert metrics["displacement"]["truth_m"] == pytest.approx(1.2, abs=1e-6)
    within_limits(metrics, "displacement")
