"""The metrics JSON's `calibration` block: what the firmware's calibration reported, and the
residuals re-measured against truth over a still window."""


import numpy as np

from rig.mavlink import dialect
from rig.model import motion
from rig.model.mpu6050 import (
    ACCEL_LSB_PER_G,
    ACCEL_RANGE_G,
    GYRO_LSB_PER_DPS,
    GYRO_RANGE_DPS,
    INTERNAL_RATE_HZ,
)
from rig.targets.base import Capture, params_of, samples_of


def sensitivities(params: dict) -> tuple[float, float]:
    """Counts per g and per deg/s at the ranges the firmware reported (defaults: 2 g, 250)."""
    acc_fs, gyro_fs = int(params.get("ACC_FS", 2)), int(params.get("GYR_FS", 250))
    acc = ACCEL_LSB_PER_G[ACCEL_RANGE_G.index(acc_fs)] if acc_fs in ACCEL_RANGE_G \
        else ACCEL_LSB_PER_G[0]
    gyro = GYRO_LSB_PER_DPS[GYRO_RANGE_DPS.index(gyro_fs)] if gyro_fs in GYRO_RANGE_DPS \
        else GYRO_LSB_PER_DPS[0]
    return acc, gyro


def residuals(capture: Capture, sel: np.ndarray, params: dict, gyro_residual) -> dict:
    """Mean calibrated error per axis over the selected records, against the truth at rest:
    accel from the calibrated filtered output, gyro from the counts plus the software
    residual calibration reported."""
    s = samples_of(capture)
    stim = capture.sample_stim[sel]
    acc_lsb, gyro_lsb = sensitivities(params)
    expected_g = capture.truth.specific_force[stim] / motion.STANDARD_GRAVITY
    acc_mg = (s["acc_f"][sel] / acc_lsb - expected_g).mean(axis=0) * 1000
    gyro_dps = ((s["gyro"][sel] + np.asarray(gyro_residual)) / gyro_lsb).mean(axis=0) \
        - np.degrees(capture.truth.rate[stim]).mean(axis=0)
    return {"residual_accel_mg": acc_mg.tolist(), "residual_gyro_dps": gyro_dps.tolist()}


def calibration_metrics(capture: Capture, verify_from_s: float,
                        verify_to_s: float | None = None) -> dict:
    """The metrics JSON's `calibration` block from a calibration session: the last status,
    and the residuals re-measured from `verify_from_s` on (up to `verify_to_s`)."""
    status = capture.of_type("RIG_CAL_STATUS")
    block = {"converged": False, "iterations": None, "still_s": None,
             "residual_accel_mg": None, "residual_gyro_dps": None}
    if not status:
        return block
    last = status[-1]
    rate_hz = params_of(capture).get("RATE_HZ", INTERNAL_RATE_HZ)   # the samples are its
    block.update(converged=bool(last.state == dialect.module().RIG_CAL_CONVERGED),
                 iterations=int(last.iteration), still_s=last.samples / rate_hz,
                 state=int(last.state),
                 offsets={"acc_offset": list(last.acc_offset),
                          "gyro_offset": list(last.gyro_offset),
                          "acc_residual": list(last.acc_residual),
                          "gyro_residual": list(last.gyro_residual)})
    stim = capture.sample_stim
    sel = stim >= int(verify_from_s * INTERNAL_RATE_HZ)
    if verify_to_s is not None:
        sel &= stim < int(verify_to_s * INTERNAL_RATE_HZ)
    if block["converged"] and sel.sum() >= 100:
        block.update(residuals(capture, sel, params_of(capture), last.gyro_residual))
    return block


def booted_calibration(capture: Capture, cached: dict, start: int) -> dict:
    """The calibration block of a run on a cached unit, from what the firmware did at this
    boot: it loaded its EEPROM record (RIG_BOOT_INFO.eeprom_state), which holds the values the
    unit's record describes (checked when the entry was taken from the cache). The
    procedure's own figures (iterations, still time) are the unit's calibration's; the
    residuals are re-measured in this run, over its still lead before the first motion."""
    boots = capture.of_type("RIG_BOOT_INFO")
    state = boots[0].eeprom_state if boots else None
    block = {**cached, "loaded": state == 0, "eeprom_state": EEPROM_STATES.get(state, state),
             "residual_accel_mg": None, "residual_gyro_dps": None}
    block["converged"] = bool(cached["converged"]) and state == 0
    stim = capture.sample_stim
    truth = capture.truth
    moving = np.flatnonzero((np.linalg.norm(truth.vel[start:], axis=1) > 1e-9)
                            | (np.linalg.norm(truth.rate[start:], axis=1) > 1e-9))
    lead_end = start + (moving[0] if moving.size else len(capture.truth) - start)
    sel = (stim >= start + int(RESIDUAL_SETTLE_S * INTERNAL_RATE_HZ)) & (stim < lead_end)
    if block["converged"] and sel.sum() >= RESIDUAL_MIN_S * INTERNAL_RATE_HZ:
        block.update(residuals(capture, sel, params_of(capture),
                               cached["offsets"]["gyro_residual"]))
    return block


RESIDUAL_SETTLE_S = 0.1  # a parameter set before the run restarts the core: its filters settle
RESIDUAL_MIN_S = 1.0  # a shorter still lead measures too little (0.4 mg over 1 s at 1 kHz)
EEPROM_STATES = {0: "loaded", 1: "no record", 2: "corrupt record ignored",
                 3: "old layout ignored"}
"""RIG_BOOT_INFO.eeprom_state."""
