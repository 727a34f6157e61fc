"""Accuracy beside reference filters on the same emulated stimulus and seeds, and the
default configuration beside the thesis's (the seed configuration) against the limits.

Per seed and profile, our firmware runs once on the emulator. Everything else gets the raw
counts that run read (same chip, same stimulus, same seed), corrected with the unit's
calibration residuals as the firmware corrects them: the thesis's float pipeline (the core's
seed configuration, PIPELINE 1 with FILTER kalman) on the host build of the same C core via
rig.analysis.replay, since the Uno image leaves it out, and the reference AHRS filters. All are
scored by rig.analysis on the same truth; the filter table gives means over the seeds.

Each unit is also calibrated twice on the still fixture, once by each procedure the firmware
has (CAL_MODE 0, ours; 1, the thesis's), in the same session plan. Then every figure of both
configurations is judged per seed against fixtures/limits.toml, as the HIL suite judges ours.
"""

import sys

import numpy as np

from benchmarks import common, reference
from rig import analysis
from rig.analysis import replay
from rig.analysis.calibration import calibration_metrics, sensitivities
from rig.limits import judge, load_limits
from rig.mavlink import dialect
from rig.mavlink.messages import calibrate_command, param_set
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.procedures.run import RunOptions, run_profile
from rig.procedures.session import (
    PARAM_AT_S,
    PARAM_SPACING_S,
    VERIFY_S,
    check_boot,
    check_params,
    still_profile,
)
from rig.targets.base import Plan, Unit, params_of, samples_of
from rig.targets.sim import SimTarget

# The firmware's rate, the HIL suite's --rig-rate default: every sample estimated and recorded.
RATE_HZ = 1000
TILT_PROFILES = ("tilt", "tilt-roll")
RAIL = "rail"
OURS, THESIS = "ours (default pipeline)", "thesis float pipeline (seed config, replayed)"
COLUMNS = [(p, k) for p in TILT_PROFILES
           for k in ("tilt_err_still_deg", "tilt_err_peak_deg", "tilt_err_steady_deg")] + \
          [(RAIL, "error_m"), (RAIL, "hold_drift_m")]


def _counts_to_si(res):
    """The default run's raw counts in g and °/s, plus the unit's residual correction."""
    run, cal = res.run, res.metrics["calibration"].get("offsets") or {}
    acc_lsb, gyro_lsb = sensitivities(params_of(res.capture))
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
    ours = run_profile(target, RunOptions(profile, seed=seed, rate_hz=RATE_HZ))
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


# The thesis's procedure averages 1000 samples after discarding 100, for up to 30 iterations
# (firmware/core/ins_cal.c): 33 s at 1 kHz. Both procedures get that still time.
CAL_S = 34.0
CAL_MODES = {OURS: 0, THESIS: 1}
SETTLE_S = 0.1  # after the procedure, before its residuals are measured: the filter settles


def calibration(target, seed: int, mode: int) -> dict:
    """The metrics' calibration block of a fresh unit calibrated with CAL_MODE `mode` (set at
    the first parameter slot, the command after it), with its residuals re-measured over
    VERIFY_S from just after the procedure ended: the unit's biases drift as it warms up, and a
    window at a fixed later time would judge that drift rather than the procedure."""
    command_s = PARAM_AT_S + PARAM_SPACING_S
    plan = Plan(still_profile(command_s + CAL_S + SETTLE_S + VERIFY_S),
                [(int(PARAM_AT_S * INTERNAL_RATE_HZ), param_set("CAL_MODE", mode)),
                 (int(command_s * INTERNAL_RATE_HZ), calibrate_command())])
    capture = target.execute(plan, Unit("typical", seed))
    check_boot(capture)
    check_params(capture, {"CAL_MODE": mode})
    calibrating = samples_of(capture)["flags"] & dialect.module().RIG_SAMPLE_CALIBRATING
    last = np.flatnonzero(calibrating)
    ended = last[-1] + 1 if last.size and last[-1] + 1 < len(calibrating) else len(calibrating) - 1
    start_s = capture.sample_stim[ended] / INTERNAL_RATE_HZ + SETTLE_S
    return calibration_metrics(capture, start_s, start_s + VERIFY_S)


def against_limits(per_seed: dict, cal: dict, limits: dict) -> dict:
    """Per configuration and limit: the worst seed's value (the one nearest to or furthest past
    its limit) and how many seeds are within; and how many units each calibration procedure
    brought to convergence."""
    out = {}
    for name in CAL_MODES:
        items = {}
        for seed in common.SEEDS:
            judged = [("", i) for i in judge({"calibration": cal[name][seed]}, limits)]
            judged += [("", i) for i in judge(
                {"displacement": per_seed[RAIL][seed][name]}, limits)]
            for profile in TILT_PROFILES:
                judged += [(profile + ".", i) for i in judge(
                    {"angle": per_seed[profile][seed][name]}, limits)]
            for prefix, i in judged:
                sign = -1 if i["bound"] == "max" else 1
                worst = i["limit"] + sign * i["margin"]
                e = items.setdefault(prefix + i["item"], {"limit": i["limit"], "worst": worst,
                                                          "margin": i["margin"], "within": 0,
                                                          "of": 0})
                if i["margin"] < e["margin"]:
                    e["worst"], e["margin"] = worst, i["margin"]
                e["within"] += i["passed"]
                e["of"] += 1
        out[name] = {"items": items,
                     "converged": sum(bool(cal[name][s]["converged"]) for s in common.SEEDS)}
    return out


def run() -> dict:
    common.need_firmware()
    target = SimTarget()
    per_seed = {p: {} for p in (*TILT_PROFILES, RAIL)}
    cal = {name: {} for name in CAL_MODES}
    for k, seed in enumerate(common.SEEDS):
        print(f"bench: accuracy: unit {k + 1} of {len(common.SEEDS)} (seed {seed})",
              file=sys.stderr, flush=True)
        for name, mode in CAL_MODES.items():
            cal[name][seed] = calibration(target, seed, mode)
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
            "per_seed": per_seed, "calibration": cal,
            "against_limits": against_limits(per_seed, cal, load_limits())}
