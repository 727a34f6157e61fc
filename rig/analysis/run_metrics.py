"""A run's records joined with its truth (`Run`, by the stimulus index each record's target
assigned it), and the metrics JSON computed from them (contract in docs/usage.md)."""

from dataclasses import dataclass

import numpy as np

from rig.analysis import (
    DISPLACEMENT_KEYS,
    UP_ONE,
    angle,
    displacement,
    duty_from_sleep,
    latency,
    level_from_sensor,
    noise,
    roll_pitch_from_up,
    windows,
)
from rig.mavlink import dialect
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.targets.base import CYCLES_PER_SAMPLE, Capture, params_of, samples_of


@dataclass
class Run:
    """Telemetry aligned with truth by sample index (one row per RIG_SAMPLE), SI units."""

    t: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray
    acc_f: np.ndarray
    vel: np.ndarray
    pos: np.ndarray
    up: np.ndarray
    """Estimated gravity direction in sensor axes, unit vectors."""
    roll: np.ndarray
    pitch: np.ndarray
    compute_cycles: np.ndarray
    latency_cycles: np.ndarray
    flags: np.ndarray
    truth_pos: np.ndarray
    truth_vel: np.ndarray
    truth_roll: np.ndarray
    truth_pitch: np.ndarray
    truth_up: np.ndarray
    moving: np.ndarray
    rotating: np.ndarray


def truth_in_level_frame(nav: np.ndarray, quat_at_alignment: np.ndarray) -> np.ndarray:
    """Navigation-frame vectors (N, 3) in the firmware's level frame (docs/profiles.md,
    "Frames"): z up, heading from the sensor's x at alignment projected on the horizontal. No
    magnetometer, so the firmware cannot know the fixture's heading: truth goes to its frame."""
    sensor = motion.quat_rotate(motion.quat_conjugate(quat_at_alignment), nav)
    up = motion.quat_rotate(motion.quat_conjugate(quat_at_alignment), np.array([0.0, 0.0, 1.0]))
    return sensor @ level_from_sensor(up).T


def align(capture: Capture, start: int, rate_hz: int) -> Run | None:
    """Telemetry from stimulus sample `start` on, aligned with truth by sample index."""
    s = samples_of(capture)
    stim = capture.sample_stim
    truth = capture.truth
    sel = (stim >= start) & (stim < len(truth))
    if not sel.any():
        return None
    k = stim[sel]
    rate = truth.rate[k]
    speed = np.linalg.norm(truth.vel[k], axis=1)
    rotating = np.linalg.norm(rate, axis=1) > 1e-9
    up = s["up"][sel] / UP_ONE
    roll, pitch = roll_pitch_from_up(up)
    return Run(
        t=(k - start) / INTERNAL_RATE_HZ,
        acc=s["acc"][sel], gyro=s["gyro"][sel], acc_f=s["acc_f"][sel],
        vel=s["vel"][sel] * 1e-4, pos=s["pos"][sel] * 1e-6,
        up=up, roll=roll, pitch=pitch,
        compute_cycles=s["compute_cycles"][sel], latency_cycles=s["latency_cycles"][sel],
        flags=s["flags"][sel],
        truth_pos=truth_in_level_frame(truth.pos[k] - truth.pos[k[0]], truth.quat[k[0]]),
        truth_vel=truth.vel[k],
        truth_roll=truth.rpy[k, 0], truth_pitch=truth.rpy[k, 1], truth_up=truth.up()[k],
        moving=(speed > 1e-9) | rotating, rotating=rotating)


NO_OUTPUT_LATENCY = {"output_p50_us": None, "output_p99_us": None}
"""A described firmware's output latency (rig.procedures.foreign); ours is measured per
sample instead (p99_us, from its data-ready to its record)."""


def metrics_of(capture: Capture, run: Run | None, profile: motion.Profile, rate_hz: int,
               cal: dict | None, run_start: int = 0, *, seed: int, imu: str, rig: str,
               filter: str) -> dict:
    """The metrics JSON (contract in docs/usage.md): every key present, null where it does not
    apply."""
    # what the stimulus held: the chip's own clock (ppm) sets how many samples the profile took
    n_expected = -(-(len(capture.truth) - run_start) * rate_hz // INTERNAL_RATE_HZ)
    received = 0 if run is None else len(run.t)
    # records due: one per TLM_DIV samples the firmware processed (an overrun is a sample it
    # did not process, counted apart); probes read every sample processed
    every = 1 if capture.samples is not None else max(1, int(params_of(capture).get("TLM_DIV", 1)))
    overrun = dialect.module().RIG_SAMPLE_OVERRUN
    # over the profile only: setting parameters restarts the core (overruns)
    overruns = 0 if run is None else int(((run.flags & overrun) != 0).sum())
    due = max(0, n_expected - overruns) // every
    timing = capture.of_type("RIG_TIMING")
    metrics = {
        "profile": profile.name, "seed": seed, "rig": rig, "rate_hz": rate_hz,
        "filter": filter, "imu": imu,
        "samples": {"sent": n_expected, "due": due, "record_every": every,
                    "instrument": "uart" if capture.samples is None else "probes",
                    "received": received, "lost": max(0, due - received),
                    "overruns": overruns},
        "calibration": cal or {"converged": None, "iterations": None, "still_s": None,
                               "residual_accel_mg": None, "residual_gyro_dps": None},
        "latency": dict.fromkeys(("compute_cycles_p50", "compute_cycles_p99",
                                  "compute_cycles_max", "p99_us", "cpu_duty")) | NO_OUTPUT_LATENCY,
        "displacement": dict.fromkeys(DISPLACEMENT_KEYS),
        "angle": dict.fromkeys(("tilt_err_still_deg", "tilt_err_peak_deg",
                                "tilt_err_steady_deg")),
        "noise": {"accel_lsb_sigma": None, "gyro_lsb_sigma": None},
        "link": capture.link,
        "sim": {"sim_s": capture.sim_s, "wall_s": capture.wall_s,
                "rtf": capture.sim_s / capture.wall_s if capture.wall_s else None},
    }
    if run is None:
        return metrics
    duty = None
    ev = capture.events
    if ev is not None and ev.int_cycles.size:
        # over the profile: the data-ready edges from its first to its last sample
        k = ev.int_cycles // CYCLES_PER_SAMPLE
        sel = (k >= run_start) & (k < len(capture.truth))
        duty = duty_from_sleep(ev.int_cycles[sel], ev.int_sleep[sel])
    elif timing:
        duty = timing[-1].duty_permille / 1000
    metrics["latency"] = latency(run.compute_cycles, run.latency_cycles,
                                 duty=duty) | NO_OUTPUT_LATENCY
    w = windows(run.moving)
    metrics["noise"] = noise(run.acc, run.gyro, w.still)
    translating = np.linalg.norm(run.truth_vel, axis=1) > 1e-9
    if translating.any():
        # a bench knows the rail's travel between its stops, not the board's heading on the
        # carriage: there the lengths are compared (docs/profiles.md, "Frames")
        metrics["displacement"] = displacement(
            run.pos, run.truth_pos, w, rate_hz, direction_known=not capture.truth_at_rest_only,
            moving=run.moving)
    if run.rotating.any() or not w.has_motion:
        metrics["angle"] = angle(run.up, run.truth_up, w, run.rotating, rate_hz)
        if capture.truth_at_rest_only:  # the peak is during the turn, where no truth is
            metrics["angle"]["tilt_err_peak_deg"] = None
    return metrics
