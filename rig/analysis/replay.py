"""Replay a run's raw counts through the host build of the estimation core.

The firmware's estimation core is portable C, also built for the host (build/host/
libinscore.so). Feeding it the counts the emulated firmware read (RIG_SAMPLE acc, gyro) runs
another configuration on exactly the same stimulus. This is how the thesis's own pipeline (the
`seed` configuration: float, its filters, slow-pass drift removal, no ZUPT) is measured beside
ours: at about 40,000 cycles a sample it cannot run at 1 kHz on the Uno, and it does not fit
in the Uno's flash beside the default pipeline, so the AVR image leaves it out (INS_NO_SEED).
"""

import numpy as np

from rig import analysis
from rig.analysis.core import shared


def pipeline_outputs(run, calibration: dict | None, *, seed: bool, filter: str | None = None,
                     rate_hz: int = 1000) -> dict:
    """The core's outputs for the run's counts: pos_m (N, 3) and up (N, 3) per record."""
    core = shared()
    fields = {"rate_hz": rate_hz}
    if filter is not None:
        fields["filter"] = filter
    cfg = core.config(seed=seed, **fields)
    offsets = (calibration or {}).get("offsets")
    if offsets:  # the registers are in the counts already; the software residual is not
        cfg.cal.acc_residual[:] = offsets["acc_residual"]
        cfg.cal.gyro_residual[:] = offsets["gyro_residual"]
    scale = (calibration or {}).get("scale")
    # the tilt table's fit (rig.procedures.scale), with the accel residual and the sample clock that
    # go with it
    if scale:
        cfg.cal.acc_matrix[:] = scale["acc_matrix"]
        cfg.cal.gyro_matrix[:] = scale["gyro_matrix"]
        cfg.cal.acc_residual[:] = scale["acc_residual"]
        cfg.cal.clock_ppm = scale["clock_ppm"]
    return core.pipeline(cfg).run(run.acc, run.gyro)


def displacement(run, calibration: dict | None, rate_hz: int = 1000, **config) -> dict:
    """The metrics JSON's `displacement` block for this configuration on the run's counts."""
    out = pipeline_outputs(run, calibration, rate_hz=rate_hz, **config)
    return analysis.displacement(out["pos_m"], run.truth_pos, analysis.windows(run.moving),
                                 rate_hz, moving=run.moving)


def angle(run, calibration: dict | None, rate_hz: int = 1000, **config) -> dict:
    """The metrics JSON's `angle` block for this configuration on the run's counts."""
    out = pipeline_outputs(run, calibration, rate_hz=rate_hz, **config)
    return analysis.angle(np.asarray(out["up"]), run.truth_up, analysis.windows(run.moving),
                          run.rotating, rate_hz)
