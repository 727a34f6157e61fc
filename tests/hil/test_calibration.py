"""Calibration converges on the still fixture, within the limits, and the acceptance check
passes the good units it calibrates."""

import pytest

from rig.model import motion
from rig.procedures import accept
from rig.targets.base import Unit

GOOD_UNITS = range(11, 31)  # typical chips beside the suite's seeds 1-10


# On a board the injected unit calibrates at 500 Hz, in twice the still time the limits give
# it (docs/usage.md, "At the bench: inject mode"); the board's own calibration is `rig accept`'s.
@pytest.mark.sim_only
def test_calibration_converges_on_still(run_profile, within_limits, seed):
    metrics = run_profile("still", seed=seed).metrics
    assert metrics["calibration"]["converged"] is True
    within_limits(metrics, "calibration")


@pytest.mark.sim_only
def test_accept_rejects_at_most_one_of_twenty_good_units(rig, tmp_path):
    # A typical chip calibrated from 3 s of still data keeps a residual bias that scatters by
    # ~0.17 mg per axis against the 0.5 mg limit; what the verification window adds to that is
    # the check's own error. With a 5 s window two of these twenty (7 of units 1-100) were
    # rejected on their residual; ~1 % of units is the calibration's own share.
    rejected = {}
    for seed in GOOD_UNITS:
        unit = Unit("typical", seed, eeprom=tmp_path / f"{seed}.eeprom")
        record = accept.accept(accept.AcceptUnit(rig, unit, motion.load("still"), f"u{seed}"))
        if not record["passed"]:
            rejected[seed] = (record["verdict"],
                              record["measured"]["calibration"]["residual_accel_mg"])
    assert len(rejected) <= 1, rejected
