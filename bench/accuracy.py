"""Accuracy beside reference filters on the same emulated stimulus and seeds.

Per seed and profile, our firmware runs once on the emulator. Everything else gets the raw
counts that run read (same chip, same stimulus, same seed), corrected with the unit's
calibration residuals as the firmware corrects them: the thesis's float pipeline (the core's
seed configuration, PIPELINE 1 with FILTER kalman) on the host build of the same C core via
rig.replay, since the Uno image leaves it out, and the reference AHRS filters. All are scored
by rig.analysis on the same truth. Figures are means over the seeds.
"""

import numpy as np

from bench import common, reference
from rig import analysis, replay, runner
from rig.target import SimTarget

# The rate the HIL suite judges accuracy at (its --rig-rate default): the firmware does not
# keep up at 1 kHz yet, and a run that drops samples would measure the drops, not the filters.
RATE_HZ = 250
TILT_PROFILES = ("tilt", "tilt-roll")
RAIL = "rail"
OURS, THESIS = "ours (default pipeline)", "thesis float pipeline (seed config, replayed)"
COLUMNS = [(p, k) for p in TILT_PROFILES
           for k in ("tilt_err_still_deg", "tilt_err_peak_deg", "tilt_err_steady_deg")] + \
          [(RAIL, "error_m"), (RAIL, "hold_drift_m")]


def _counts_to_si(res):
    """The default run's raw counts in g and °/s, plus the unit's residual correction."""
    run, cal = res.run, res.metrics["calibration"].get("offsets") or {}
    acc_lsb, gyro_lsb = runner.sensitivities(runner.params_of(res.capture))
    acc = (run.acc + np.asarray(cal.get("acc_residual", [0, 0, 0]))) / acc_lsb
    gyro = (run.gyro + np.asarray(cal.get("gyro_residual", [0, 0, 0]))) / gyro_lsb
    return acc, gyro


def _score(profile, run, up, pos, rate):
    w = analysis.windows(run.moving)
    if profile == RAIL:
        return analysis.displacement(pos, run.truth_pos, w, rate)
    return analysis.angle(up, run.truth_up, w, run.rotating, rate)


def _firmware_scores(res):
    return res.metrics["displacement" if res.metrics["profile"] == RAIL else "angle"]


def one(target, profile: str, seed: int) -> dict:
    ours = runner.run_profile(target, runner.RunOptions(profile, seed=seed, rate_hz=RATE_HZ))
    rate = ours.metrics["rate_hz"]
    score = replay.displacement if profile == RAIL else replay.angle
    thesis = score(ours.run, ours.metrics["calibration"], rate_hz=rate, seed=True,
                   filter=common.SEED_FILTER)
    acc, gyro = _counts_to_si(ours)
    out = {OURS: _firmware_scores(ours), THESIS: thesis,
           "samples": {k: ours.metrics["samples"][k] for k in ("overruns", "lost")}}
    for name, fn in reference.FILTERS.items():
        up, lin = fn(acc, gyro, rate)
        out[name] = _score(profile, ours.run, up, reference.trapezoid(lin, rate), rate)
    return out


def run() -> dict:
    common.need_firmware()
    target = SimTarget()
    per_seed = {p: {} for p in (*TILT_PROFILES, RAIL)}
    for seed in common.SEEDS:
        for profile in per_seed:
            per_seed[profile][seed] = one(target, profile, seed)
    filters = [*reference.FILTERS, THESIS, OURS]
    table = {}
    for name in filters:
        row = {}
        for profile, key in COLUMNS:
            vals = [per_seed[profile][s][name][key] for s in common.SEEDS]
            row[f"{profile}.{key}"] = None if any(v is None for v in vals) \
                else float(np.mean(vals))
        table[name] = row
    lead = {}
    for profile, key in COLUMNS:
        col = f"{profile}.{key}"
        others = [table[n][col] for n in filters if n != OURS and table[n][col] is not None]
        lead[col] = table[OURS][col] is not None and all(table[OURS][col] < v for v in others)
    dropped = sum(r["samples"]["overruns"] + r["samples"]["lost"]
                  for p in per_seed.values() for r in p.values())
    return {"rate_hz": RATE_HZ, "samples_dropped": dropped,
            "seeds": list(common.SEEDS), "statistic": "mean over seeds", "filters": filters,
            "columns": [f"{p}.{k}" for p, k in COLUMNS], "table": table, "ours_leads": lead,
            "per_seed": per_seed}
