"""Metrics of a run: telemetry aligned with truth by sample index, judged against limits.

Every function takes plain numpy arrays so that the same analysis serves the emulator and a
bench run. Windows (still before motion, move, hold after it) come from the truth itself.
"""

from dataclasses import dataclass

import numpy as np

G0 = 9.80665


@dataclass(frozen=True)
class Windows:
    """Index ranges into the aligned arrays: [start, stop)."""

    still: slice  # before the first motion
    move: slice  # first to last moving sample
    hold: slice  # after the last motion

    @property
    def has_motion(self) -> bool:
        return self.move.stop > self.move.start


def windows(moving: np.ndarray) -> Windows:
    """Split a run at its first and last moving sample."""
    idx = np.flatnonzero(moving)
    n = len(moving)
    if idx.size == 0:
        return Windows(slice(0, n), slice(n, n), slice(n, n))
    return Windows(slice(0, idx[0]), slice(idx[0], idx[-1] + 1), slice(idx[-1] + 1, n))


UP_ONE = 16384
"""RIG_SAMPLE.up is a unit vector in Q14."""


def roll_pitch_from_up(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (rad) of 'up' vectors in sensor axes, the firmware's convention
    (firmware/core/ins.h): up = (-sin(pitch) cos(roll), sin(roll), cos(pitch) cos(roll)), so
    pitch = atan2(-x, z) through +-180 degrees and roll = atan2(y, hypot(x, z)) through +-90;
    a flat sensor reads +1 g on z."""
    x, y, z = up[..., 0], up[..., 1], up[..., 2]
    return np.arctan2(y, np.hypot(x, z)), np.arctan2(-x, z)


def tilt_error_deg(up_est: np.ndarray, up_true: np.ndarray) -> np.ndarray:
    """Angle between estimated and true gravity directions, per sample (no Euler singularity)."""
    a = up_est / np.linalg.norm(up_est, axis=-1, keepdims=True)
    b = up_true / np.linalg.norm(up_true, axis=-1, keepdims=True)
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def percentile(values: np.ndarray, q: float) -> float | None:
    """Nearest-rank percentile of integer-valued data (a value that occurred), None if empty."""
    if values.size == 0:
        return None
    v = np.sort(values)
    rank = int(np.ceil(q / 100.0 * v.size)) - 1
    return float(v[max(rank, 0)])


def latency(compute_cycles: np.ndarray, latency_cycles: np.ndarray, f_cpu: float = 16e6,
            duty: float | None = None) -> dict:
    """Per-sample compute and latency statistics (the metrics JSON's `latency` block)."""
    p99 = percentile(latency_cycles, 99)
    return {
        "compute_cycles_p50": percentile(compute_cycles, 50),
        "compute_cycles_p99": percentile(compute_cycles, 99),
        "compute_cycles_max": float(compute_cycles.max()) if compute_cycles.size else None,
        "p99_us": None if p99 is None else p99 / f_cpu * 1e6,
        "cpu_duty": duty,
    }


def duty_from_sleep(cycles: np.ndarray, slept: np.ndarray) -> float | None:
    """CPU duty between the first and last of these instants, from the cycles the AVR slept
    by each (the emulator counts them): everything awake counts, interrupts included."""
    if cycles.size < 2 or cycles[-1] <= cycles[0]:
        return None
    return float(1.0 - (slept[-1] - slept[0]) / (cycles[-1] - cycles[0]))


def noise(acc: np.ndarray, gyro: np.ndarray, still: slice) -> dict:
    """Raw-count standard deviation per axis over the still window."""
    if still.stop - still.start < 10:
        return {"accel_lsb_sigma": None, "gyro_lsb_sigma": None}
    return {
        "accel_lsb_sigma": np.std(acc[still].astype(float), axis=0).tolist(),
        "gyro_lsb_sigma": np.std(gyro[still].astype(float), axis=0).tolist(),
    }


LEVEL_NEAR_VERTICAL = 0.25
"""With both |up_y| and |up_z| under this (the sensor's x within ~15-21 degrees of vertical)
the firmware leaves a move in sensor axes: the projection of x has little direction left
(firmware/core/ins.c, level_move)."""


def level_from_sensor(up: np.ndarray) -> np.ndarray:
    """The 3x3 rotation from sensor axes into the firmware's level frame, given the up
    direction (unit specific force at rest) in sensor axes: z up, x the sensor's x projected
    on the horizontal, y = z x x. It is R = Ry(pitch) Rx(roll) of Z-Y-X Euler angles with yaw
    0, as firmware/core/ins.c levels a move (level_move); the identity, as there, with the
    sensor's x near vertical (LEVEL_NEAR_VERTICAL)."""
    gx, gy, gz = np.asarray(up, dtype=float) / np.linalg.norm(up)
    if abs(gy) < LEVEL_NEAR_VERTICAL and abs(gz) < LEVEL_NEAR_VERTICAL:
        return np.eye(3)
    h = np.hypot(gy, gz)
    c, s = gz / h, gy / h
    roll = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    pitch = np.array([[h, 0.0, -gx], [0.0, 1.0, 0.0], [gx, 0.0, h]])
    return pitch @ roll


DISPLACEMENT_KEYS = ("truth_m", "estimate_m", "error_m", "error_pct", "hold_drift_m",
                     "compared", "move_error_pct")
"""The keys of `displacement`'s answer, every one present (null where it does not apply)."""


def displacement(pos_est: np.ndarray, pos_true: np.ndarray, w: Windows, rate_hz: float,
                 settle_s: float = 0.5, direction_known: bool = True,
                 moving: np.ndarray | None = None) -> dict:
    """Rail metrics: the move's displacement `settle_s` after it ended, and drift after that.

    The estimate is read a little after the stop because drift control (stillness detection,
    zero-velocity update, velocity-drift removal) acts only once the unit is still again.
    Both positions are in the firmware's level frame (`level_from_sensor`); the error is the
    length of the difference vector, so a wrong direction counts as much as a wrong length.
    Without `direction_known` (a bench, where the board's heading on the carriage is not
    known) the error is the difference of the lengths, and `compared` says so.
    `move_error_pct` is the worst of the moves (`moves` of `moving`; without it the whole
    motion is one move) judged on their own, each read `settle_s` after its stop.
    """
    keys = DISPLACEMENT_KEYS
    settle = int(round(settle_s * rate_hz))
    if not w.has_motion or w.hold.stop - w.hold.start <= settle:
        return dict.fromkeys(keys)

    def error(start, end):
        d_true = pos_true[end] - pos_true[start]
        d_est = pos_est[end] - pos_est[start]
        truth_m, estimate_m = float(np.linalg.norm(d_true)), float(np.linalg.norm(d_est))
        if direction_known:
            return truth_m, estimate_m, float(np.linalg.norm(d_est - d_true))
        return truth_m, estimate_m, abs(estimate_m - truth_m)

    # each move on its own, read `settle_s` after its stop: an out-and-back run ends where it
    # began, and a push with a pause is two moves
    move_pct = [100.0 * e / t for t, _, e in
                (error(m.start, m.stop - 1 + settle) for m in
                 (moves(moving, settle) if moving is not None else [w.move]))
                if t >= MOVE_MIN_M]
    out = dict.fromkeys(keys)
    out["move_error_pct"] = max(move_pct) if move_pct else None
    end = w.hold.start + settle
    truth_m, estimate_m, error_m = error(w.move.start, end)
    drift = np.linalg.norm(pos_est[end:w.hold.stop] - pos_est[end], axis=1)
    out.update(hold_drift_m=float(drift.max()),
               compared="vector" if direction_known else "length")
    if truth_m >= 1e-3:
        out.update(truth_m=truth_m, estimate_m=estimate_m, error_m=error_m,
                   error_pct=100.0 * error_m / truth_m)
    return out


MOVE_MIN_M = 0.1
"""Moves shorter than this are not judged on their own (`move_error_pct`): 1 % of them is
below what the accelerometer's white noise leaves after a second's move (N T^1.5 / sqrt(3),
~2 mm; docs/profiles.md)."""


def moves(moving: np.ndarray, settle: int) -> list[slice]:
    """The moves of a run: runs of moving samples apart by more than `settle` samples of rest
    (a shorter rest is no stop the firmware could settle in and be read at)."""
    idx = np.flatnonzero(moving)
    if idx.size == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > settle + 1)
    starts = np.concatenate([[idx[0]], idx[cut + 1]])
    stops = np.concatenate([idx[cut], [idx[-1]]]) + 1
    return [slice(int(a), int(b)) for a, b in zip(starts, stops, strict=True)]


def angle(up_est: np.ndarray, up_true: np.ndarray, w: Windows, rotating: np.ndarray,
          rate_hz: float, steady_skip_s: float = 1.0) -> dict:
    """Tilt metrics: mean error while still, peak during rotation, mean in the steady hold."""
    err = tilt_error_deg(up_est, up_true)
    out = {"tilt_err_still_deg": None, "tilt_err_peak_deg": None, "tilt_err_steady_deg": None}
    if w.still.stop - w.still.start > 0:
        out["tilt_err_still_deg"] = float(err[w.still].mean())
    if rotating.any():
        out["tilt_err_peak_deg"] = float(err[rotating].max())
        skip = int(round(steady_skip_s * rate_hz))
        steady = err[w.hold.start + skip:w.hold.stop]
        if steady.size:
            out["tilt_err_steady_deg"] = float(steady.mean())
    return out
