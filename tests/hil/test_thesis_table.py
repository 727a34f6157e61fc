"""The thesis's filter comparison (its Table 3.3) on the same rail stimulus, beside ours.

The thesis reports 0.416 m (Kalman), 0.367 m (noise filter) and 0.025 m (SMA) of error on a
1.2 m push, the SMA figure only right after the move. Its pipeline (the core's `seed`
configuration) runs on the host build of the same C core, fed the counts the emulated firmware
read: see rig.analysis.replay for why it is not on the Uno."""

from types import SimpleNamespace

import numpy as np
import pytest

from rig.analysis import replay
from rig.procedures.run import RunOptions, run_profile

# The firmware's rate: the replay needs every sample's counts, and it sends a record for each.
RATE_HZ = 1000


@pytest.fixture(scope="module")
def rail(request):
    from rig.targets.sim import SimTarget
    return run_profile(SimTarget(), RunOptions("rail", seed=1, rate_hz=RATE_HZ,
                                                             instrument="uart"))


def test_host_core_replays_the_firmware(rail):
    # Same counts in, same estimates out: the portable core on the host and on the Uno, from
    # the firmware's last core restart (the RATE_HZ parameter, answered after it) on. The
    # restart stalls the loop ~0.2 s; the sample or two it leaves behind are processed without
    # records (the samples come first), so the host starts on a core that has not seen them,
    # and one in the phase of the calibration's cross-axis rows (one row a sample): counts
    # apart in the filtered acceleration, half a millimetre after the 1.2 m push. Along
    # gravity (z) the still blocks also correct the accel offsets, from blocks whose first
    # samples the host did not see: a fraction of a count apart, so z rounds one count off on
    # about a tenth of the samples, and more than that rarely.
    msgs = rail.capture.messages
    restart = max(i for i, m in enumerate(msgs) if m.get_type() == "PARAM_VALUE")
    recs = [m for m in msgs[restart:] if m.get_type() == "RIG_SAMPLE"]
    assert np.all(np.diff([m.sample for m in recs]) == 1)  # every sample's counts since
    counts = SimpleNamespace(acc=np.array([m.acc for m in recs]),
                             gyro=np.array([m.gyro for m in recs]))
    out = replay.pipeline_outputs(counts, rail.metrics["calibration"], seed=False,
                                  rate_hz=RATE_HZ)
    apart = np.abs(out["acc_f"][3:] - [m.acc_f for m in recs[3:]])
    assert apart[:, :2].max() <= 2 and apart[:, 2].max() <= 3
    assert np.mean(apart[:, 2] > 1) < 0.01
    np.testing.assert_allclose(out["pos_m"][-1], np.array(recs[-1].pos) * 1e-6, atol=5e-4)


def test_default_pipeline_beats_every_thesis_filter(rail, record_property):
    ours = rail.metrics["displacement"]
    for name in ("kalman", "noise", "sma"):
        theirs = replay.displacement(rail.run, rail.metrics["calibration"], seed=True,
                                     filter=name, rate_hz=RATE_HZ)
        record_property(f"table.seed.{name}.error_m", theirs["error_m"])
        record_property(f"table.seed.{name}.hold_drift_m", theirs["hold_drift_m"])
        assert ours["error_m"] < theirs["error_m"], (name, ours, theirs)
        assert ours["hold_drift_m"] < theirs["hold_drift_m"], (name, ours, theirs)
