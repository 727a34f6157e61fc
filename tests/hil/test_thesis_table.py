"""The thesis's filter comparison (its Table 3.3) on the same rail stimulus, beside ours.

The thesis reports 0.416 m (Kalman), 0.367 m (noise filter) and 0.025 m (SMA) of error on a
1.2 m push, the SMA figure only right after the move. Its pipeline (the core's `seed`
configuration) runs on the host build of the same C core, fed the counts the emulated firmware
read: see rig.replay for why it is not on the Uno."""

import numpy as np
import pytest

from rig import replay


@pytest.fixture(scope="module")
def rail(request):
    from rig import runner
    from rig.target import SimTarget
    return runner.run_profile(SimTarget(), runner.RunOptions("rail", seed=1))


def test_host_core_replays_the_firmware_exactly(rail):
    # same counts in, same estimates out: the portable core on the host and on the Uno
    out = replay.pipeline_outputs(rail.run, rail.metrics["calibration"], seed=False)
    np.testing.assert_allclose(out["pos_m"][-1], rail.run.pos[-1], atol=2e-6)


def test_default_pipeline_beats_every_thesis_filter(rail, record_property):
    ours = rail.metrics["displacement"]
    for name in ("kalman", "noise", "sma"):
        theirs = replay.displacement(rail.run, rail.metrics["calibration"], seed=True,
                                     filter=name)
        record_property(f"table.seed.{name}.error_m", theirs["error_m"])
        record_property(f"table.seed.{name}.hold_drift_m", theirs["hold_drift_m"])
        assert ours["error_m"] < theirs["error_m"], (name, ours, theirs)
        assert ours["hold_drift_m"] < theirs["hold_drift_m"], (name, ours, theirs)
