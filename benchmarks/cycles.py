"""Firmware cycles per stage at 1 kHz on `rail`, and the default pipeline beside the thesis's.

The firmware image carries only the default pipeline (the thesis's does not fit beside it),
so there are two measurements, both exact simulated cycles:
- the firmware at 1 kHz: its own per-stage statistics (RIG_TIMING windows, Timer1 stamps),
  per-sample compute (RIG_SAMPLE) and CPU duty from the cycles the emulator saw it sleep,
  with a record per sample (--instrument uart) and in service (TLM_DIV=255: the duty
  budget's case, each sample read by the emulator's probes);
- the estimation core alone (benchmarks.core_avr), both pipelines on the counts of that run
  (seed configuration: PIPELINE 1, FILTER kalman): the stage table and the ratio.
"""

import numpy as np

from benchmarks import common, core_avr
from rig import analysis
from rig.model import imu, motion, mpu6050
from rig.procedures.run import RunOptions, RunResult, run_profile
from rig.targets.sim import SimTarget

FIRMWARE_STAGES = ("bus read", "filter", "fusion", "integration", "telemetry", "total")
PROFILE = "rail"
RATE_HZ = 1000
CPU_HZ = 16_000_000
SERVICE = {"TLM_DIV": 255}


def firmware(target) -> tuple[dict, RunResult]:
    res = run_profile(target, RunOptions(PROFILE, seed=1, rate_hz=RATE_HZ,
                                                       instrument="uart"))
    timing = res.capture.of_type("RIG_TIMING")
    if not timing:
        raise RuntimeError("the firmware sent no RIG_TIMING")
    windows = timing[1:] or timing  # the first window holds boot and set-up
    means = np.array([t.stage_mean for t in windows], dtype=float)
    maxes = np.array([t.stage_max for t in windows], dtype=float)
    lat = res.metrics["latency"]
    service = run_profile(target, RunOptions(PROFILE, seed=1, rate_hz=RATE_HZ,
                                                           params=SERVICE))
    return {
        "stage_mean": dict(zip(FIRMWARE_STAGES, means.mean(axis=0).tolist(), strict=True)),
        "stage_max": dict(zip(FIRMWARE_STAGES, maxes.max(axis=0).tolist(), strict=True)),
        "timing_windows": len(windows),
        **{k: lat[k] for k in ("compute_cycles_p50", "compute_cycles_p99",
                               "compute_cycles_max", "cpu_duty")},
        "cpu_duty_in_service": service.metrics["latency"]["cpu_duty"],
        "overruns": res.metrics["samples"]["overruns"],
        "samples_received": res.metrics["samples"]["received"],
        "samples_sent": res.metrics["samples"]["sent"],
    }, res


def _stats(values: np.ndarray) -> dict:
    return {"mean": float(values.mean()), "p50": analysis.percentile(values, 50),
            "p99": analysis.percentile(values, 99), "max": float(values.max())}


def core(acc, gyro, acc_residual, gyro_residual) -> dict:
    per = core_avr.cycles(acc, gyro, acc_residual, gyro_residual)
    out = {}
    for pipeline, stages in per.items():
        total = sum(stages[s] for s in ("filter", "fusion", "integration"))
        out[pipeline] = {**{s: _stats(v) for s, v in stages.items()},
                         "compute": _stats(total),
                         "rate_ceiling_hz": CPU_HZ / analysis.percentile(total, 99)}
    out["seed_over_default"] = {
        s: {k: out["seed"][s][k] / out["default"][s][k] for k in ("mean", "p99")}
        for s in (*core_avr.STAGES, "compute")}
    return out


def _host_counts():
    """Rail counts from the host quantiser (identical to the emulated chip's), uncalibrated:
    only for when the firmware is not built."""
    sensor = imu.Sensor("typical", 1)
    _, inputs = sensor.run(motion.load(PROFILE))
    raw = mpu6050.raw_counts(
        inputs, mpu6050.ChipSettings(accel_offsets=sensor.chip.accel_factory_offsets))
    return raw.accel, raw.gyro


def run() -> dict:
    out = {"profile": PROFILE, "rate_hz": RATE_HZ, "budget_cycles": CPU_HZ // RATE_HZ}
    if common.firmware_built():
        out["firmware"], res = firmware(SimTarget())
        offsets = res.metrics["calibration"].get("offsets") or {}
        counts = (res.run.acc, res.run.gyro, offsets.get("acc_residual", [0.0] * 3),
                  offsets.get("gyro_residual", [0.0] * 3))
        out["core_counts"] = "RIG_SAMPLE counts of the firmware run, its calibration residuals"
    else:
        out["firmware"] = None
        counts = (*_host_counts(), [0.0] * 3, [0.0] * 3)
        out["core_counts"] = "host-quantised rail counts, uncalibrated (firmware not built)"
    out["core"] = core(*counts)
    if out["firmware"]:
        # Same core sources in both: the difference is what the firmware adds inside the
        # stages it stamps (interrupts landing there, its own build's inlining).
        out["firmware_minus_core_compute_p50"] = (out["firmware"]["compute_cycles_p50"]
                                                  - out["core"]["default"]["compute"]["p50"])
    return out
