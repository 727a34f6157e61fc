"""A person at the bench moves the Uno on the fixtures, prompted on the terminal:
`pytest -m physical --rig=serial:/dev/ttyACM0 --rig-mode physical`. The estimate is compared
with the fixtures' known stops, with the suite's limits; the metrics that need the truth
during the motion are null (rig.targets.physical). Skipped unless --rig-mode physical."""

import pytest

pytestmark = pytest.mark.physical


def test_rail_end_stop_and_hold(run_profile, within_limits):
    metrics = run_profile("rail").metrics
    assert metrics["displacement"]["truth_m"] == pytest.approx(1.2, abs=1e-6)
    within_limits(metrics, "displacement")


@pytest.mark.parametrize("profile", ["tilt", "tilt-roll"])
def test_tilt_table_stop(run_profile, within_limits, profile):
    metrics = run_profile(profile).metrics
    assert metrics["angle"]["tilt_err_peak_deg"] is None  # no truth during the turn
    within_limits(metrics, "angle")
