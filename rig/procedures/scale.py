"""Scale calibration on the host, from one capture of the tilt table's profile.

The firmware calibrates offsets only (MAV_CMD_PREFLIGHT_CALIBRATION). Scale and cross-axis
errors need known orientations and turns, which only the fixture knows: the host captures the
raw counts of a profile such as `six-position`, and fits with the core's own C (rig.analysis.core):
- accel: the mean counts of every static orientation against the true gravity direction
  (ins_cal_six_*): a 3x3 correction and the bias that goes with it;
- sample clock: how many samples the chip took over the fixture's known duration
  (sample_clock_ppm). The chip's clock is off by up to +-1 % and the firmware has no
  reference to see it against (in emulation its samples pace its time): a clock fast by e
  makes every position (1 + e)^2 too long. On a board a person sets the durations, so the
  firmware's sample count is measured against the host's clock instead, over the session
  (host_clock_ppm: the receive times of the records, their least-delayed ones);
- gyro: the bias-corrected counts integrated over every turn against the turn's true angle
  (ins_cal_turn_*), at the measured sample period: one column of the gain per sensor axis
  that was turned about, the gyro's own scale (the core integrates with the same period).
The result goes to the firmware in two RIG_CAL_SET messages (Q14 matrices, the clock in
both) and is kept in its EEPROM with MAV_CMD_PREFLIGHT_STORAGE.

Every session starts from the unit's EEPROM: the emulator's is a power cycle, a board is
rebooted first (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN), which also puts back the capture's rate and
stillness threshold, which are not stored. A person who does not turn the table as prompted
(no turn seen, or a hold in another orientation than the fixture's) is FixtureNotPerformed.
"""

import ctypes as C
from dataclasses import dataclass

import numpy as np

from rig import FixtureNotPerformed, RigError, analysis
from rig.analysis import core
from rig.analysis.calibration import sensitivities
from rig.mavlink import dialect
from rig.mavlink.messages import FIRMWARE_COMPONENT, FIRMWARE_SYSTEM, param_set, store_command
from rig.model import motion
from rig.model.mpu6050 import ACCEL_LSB_PER_G, ACCEL_RANGE_G, INTERNAL_RATE_HZ
from rig.procedures import observed
from rig.procedures.session import (
    BOOT_S,
    PARAM_AT_S,
    PARAM_SPACING_S,
    check_boot,
    fresh_session,
    still_profile,
    with_still_lead,
)
from rig.targets.base import Plan, Target, params_of, samples_of

FIXTURE = "six-position"  # the tilt table's calibration profile
CAPTURE_RATE_HZ = 250  # the firmware keeps up with a record per sample here (not at 1 kHz)
Q14 = 16384  # RIG_CAL_SET matrices: 16384 is 1
Q14_MAX = Q14 + Q14 // 4  # the firmware refuses entries beyond +-1.25
SETTLE_S = 0.5  # of every hold, skipped: the DLPF and the table settle
HOLD_MIN_S = 1.0  # a hold shorter than this (after settling) gives no orientation
TURN_MARGIN_S = 0.2  # integrated on both sides of a turn: the DLPF delays the signal
AXIS_PURITY = 0.999  # a turn counts for a sensor axis when it is about that axis alone
CLOCK_PPM_MAX = 50_000  # a clock measured 5 % off is a broken measurement, not a unit
CLOCK_BIN_S = 1.0  # host clock: the least-delayed record of every second of the session
CLOCK_UNCERTAINTY_MAX_PPM = 100.0  # beyond this the host's measurement is not used (0 ppm)
CLOCK_SPAN_MIN_S = 20.0  # nor over a shorter session
CAPTURE_STILL_ACC_MG = 100.0  # the stillness threshold of the capture (ZUPT_ACC_MG, default 10):
# before the scale fit a face reads up to 2 x 3 % scale + 2 % cross-axis off 1 g, which the
# firmware's stillness detector (free acceleration under the threshold) would take for a move;
# the gyro's threshold still sees every turn
POSE_TOLERANCE_DEG = 15.0  # a hold's accel direction this far from the fixture's: not that pose
SET_AT_S = (0.35, 0.6)  # RIG_CAL_SET accel, gyro: a core restart each, one frame at a time
STORE_AT_S = 0.85
APPLY_S = 2.0  # the EEPROM save takes ~0.7 s


@dataclass
class Hold:
    """A static orientation: stimulus samples [start, stop) and the true specific force in
    sensor axes, in g."""

    start: int
    stop: int
    g_true: np.ndarray


@dataclass
class Turn:
    """A rotation between two holds: integrated over stimulus samples [start, stop), about
    sensor `axis` by `angle_rad`; the gyro bias comes from the holds on either side."""

    start: int
    stop: int
    axis: int
    angle_rad: float
    before: Hold
    after: Hold


@dataclass
class ScaleFit:
    """What the fit gives: matrices (row-major 3x3) as the firmware will hold them (Q14),
    the accel residual in counts, how well the static means fit, and the sample clock the
    gyro fit used (ppm: the chip samples at nominal * (1 + clock_ppm 1e-6))."""

    acc_matrix: np.ndarray
    acc_residual: np.ndarray
    gyro_matrix: np.ndarray
    gyro_axes: list
    fit_residual_mg: list
    clock_ppm: float
    clock: dict | None = None
    """How the clock was measured (ClockMeasurement.as_dict)."""

    def as_dict(self) -> dict:
        return {"acc_matrix": self.acc_matrix.ravel().tolist(),
                "acc_residual": self.acc_residual.tolist(),
                "gyro_matrix": self.gyro_matrix.ravel().tolist(),
                "gyro_axes": list(self.gyro_axes),
                "fit_residual_mg": list(self.fit_residual_mg),
                "clock_ppm": self.clock_ppm, "clock": self.clock}


@dataclass
class ClockMeasurement:
    """The sample clock as measured: ppm (0 when not measured), against what (`source`: the
    fixture's duration on the emulator, the host's clock on a board), its standard uncertainty
    (ppm, None where it is the count's resolution), the span measured over (s), and
    `uncalibrated`: why the clock was left at nominal, or None."""

    ppm: float
    source: str
    uncertainty_ppm: float | None
    span_s: float
    uncalibrated: str | None = None

    def as_dict(self) -> dict:
        return {"ppm": self.ppm, "source": self.source, "uncertainty_ppm": self.uncertainty_ppm,
                "span_s": self.span_s, "uncalibrated": self.uncalibrated}


def clock_ppm_from(samples: float, span_s: float,
                   rate_hz: float = INTERNAL_RATE_HZ) -> float:
    """A sample clock's error, ppm: `samples` taken at a nominal `rate_hz` over `span_s`
    seconds of the reference time base. The arithmetic of every measurement of it: the
    emulator's (sample_clock_ppm) and a bench's, which would count the firmware's sample
    numbers over the host clock's span of a long hold."""
    if span_s <= 0:
        raise RigError(f"sample clock: a span of {span_s:g} s measures nothing")
    ppm = (samples / (span_s * rate_hz) - 1.0) * 1e6
    if not abs(ppm) <= CLOCK_PPM_MAX:
        raise RigError(f"sample clock: {samples:g} samples in {span_s:g} s is {ppm:+.0f} ppm "
                       f"of {rate_hz:g} Hz, beyond +-{CLOCK_PPM_MAX} ppm: not a plausible unit")
    return ppm


def sample_clock_ppm(capture, profile: motion.Profile) -> float:
    """The unit's sample clock over a session of the fixture's profile, against the fixture's
    time base. On the emulator the stimulus is physical time: the chip took len(truth) samples
    over the profile's duration (its clock sets how many, rig.model.imu "Sample clock"). Resolution:
    one sample over the span (50 s of the tilt table: 20 ppm)."""
    return clock_ppm_from(len(capture.truth), profile.duration)


def host_clock_ppm(counts: np.ndarray, received_s: np.ndarray,
                   rate_hz: float) -> tuple[float, float, float]:
    """A board's sample clock against the host's monotonic clock: (ppm, standard uncertainty
    in ppm, span in s) from the firmware's sample count of each record and the host time it
    was read at. A record reaches the host some latency after its sample (the UART, the USB
    bridge's packets, the host's scheduling: milliseconds, varying), never before: in every
    CLOCK_BIN_S of the session the least-delayed record (smallest receive time less nominal
    sample time) lies closest to the sample instants; a line through those gives the ratio of
    the clocks."""
    ok = np.isfinite(received_s)
    x = np.asarray(counts, dtype=float)[ok] / rate_hz  # nominal firmware seconds
    y = np.asarray(received_s, dtype=float)[ok]
    if x.size < 2 or x[-1] - x[0] <= 0:
        raise RigError("sample clock: the session has no span of records to measure over")
    x, y = x - x[0], y - y[0]
    bins = np.floor(x / CLOCK_BIN_S).astype(np.int64)
    late = y - x
    order = np.lexsort((late, bins))
    first = order[np.concatenate([[True], np.diff(bins[order]) != 0])]
    bx, by = x[first], y[first]
    span = float(bx[-1] - bx[0]) if bx.size else 0.0
    if bx.size < 3 or span <= 0:
        raise RigError("sample clock: the session is too short to measure over")
    slope, offset = np.polyfit(bx, by, 1)
    resid = by - (offset + slope * bx)
    sigma = float(np.std(resid, ddof=2))  # bx.size >= 3
    slope_se = sigma / float(np.sqrt(np.sum((bx - bx.mean()) ** 2)))
    # firmware seconds per host second is 1 + ppm: the host's seconds per firmware second is
    # the slope
    ppm = clock_ppm_from(1.0, float(slope), 1.0)
    return ppm, slope_se * 1e6, span


def measure_clock(capture, profile: motion.Profile, rate_hz: int) -> ClockMeasurement:
    """The sample clock of a session of the fixture's profile: against the fixture's duration
    (the emulator), or against the host's clock where the records have receive times (a
    board: a person sets the durations). A host measurement less certain than
    CLOCK_UNCERTAINTY_MAX_PPM, or over less than CLOCK_SPAN_MIN_S, leaves the clock nominal
    and says why."""
    if capture.received_s is None:
        return ClockMeasurement(sample_clock_ppm(capture, profile), "fixture duration", None,
                                profile.duration)
    counts = np.array([r.sample for r in capture.of_type("RIG_SAMPLE")], dtype=np.int64)
    try:
        ppm, uncertainty, span = host_clock_ppm(counts, capture.received_s, rate_hz)
    except RigError as e:
        return ClockMeasurement(0.0, "host clock", None, 0.0, f"not measured: {e}")
    why = None
    if span < CLOCK_SPAN_MIN_S:
        why = f"the session's {span:.1f} s is shorter than the {CLOCK_SPAN_MIN_S:g} s it needs"
    elif not uncertainty <= CLOCK_UNCERTAINTY_MAX_PPM:
        why = (f"the host's receive times give +-{uncertainty:.0f} ppm, more than "
               f"+-{CLOCK_UNCERTAINTY_MAX_PPM:g} (a link of varying latency)")
    if why is not None:
        return ClockMeasurement(0.0, "host clock", uncertainty, span,
                                f"left at nominal ({ppm:+.0f} ppm measured): {why}")
    return ClockMeasurement(ppm, "host clock", uncertainty, span)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of every run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def poses(truth: motion.Truth) -> tuple[list[Hold], list[Turn]]:
    """The fixture's static orientations and the turns between them, from the truth: a hold
    is a still run (closed-form profiles are exactly still), a turn the move between two
    holds that rotates about one sensor axis only, without translation."""
    still = (np.linalg.norm(truth.rate, axis=1) == 0) & (np.linalg.norm(truth.vel, axis=1) == 0)
    settle, shortest = int(SETTLE_S * INTERNAL_RATE_HZ), int(HOLD_MIN_S * INTERNAL_RATE_HZ)
    margin = int(TURN_MARGIN_S * INTERNAL_RATE_HZ)
    runs = [(a, b) for a, b in _runs(still) if b - (a + settle) >= shortest]
    holds = [Hold(a + settle, b, truth.specific_force[a + settle:b].mean(axis=0)
                  / motion.STANDARD_GRAVITY) for a, b in runs]
    turns = []
    for (_, moved_from), (moved_to, _), before, after in zip(runs, runs[1:], holds, holds[1:],
                                                              strict=False):
        # the body rate integrated over the physical sample instants: about a sensor axis
        # this is the rotation vector, whatever the angle
        span = slice(moved_from - 1, moved_to + 1)
        rotvec = np.trapezoid(truth.rate[span], truth.t[span], axis=0)
        angle = float(np.linalg.norm(rotvec))
        axis = int(np.argmax(np.abs(rotvec)))
        translated = np.linalg.norm(truth.vel[moved_from:moved_to], axis=1).max() > 0
        if angle > np.radians(10) and abs(rotvec[axis]) >= AXIS_PURITY * angle \
                and not translated:
            turns.append(Turn(moved_from - margin, moved_to + margin, axis,
                              float(np.sign(rotvec[axis]) * angle), before, after))
    return holds, turns


def quantise(matrix: np.ndarray) -> np.ndarray:
    """A correction matrix in the firmware's Q14 (int16), refused when implausible."""
    q = np.rint(np.asarray(matrix, dtype=float).ravel() * Q14)
    if not np.all(np.isfinite(q)) or np.abs(q).max() > Q14_MAX:
        raise RigError(f"scale fit: a matrix entry of {np.abs(matrix).max():.3f} is beyond the "
                       f"firmware's +-{Q14_MAX / Q14:g}: not a plausible unit (was it moved?)")
    return q.astype(np.int16)


def dequantise(q) -> np.ndarray:
    return (np.asarray(q, dtype=float) / Q14).reshape(3, 3)


def _window(stim: np.ndarray, start: int, stop: int) -> np.ndarray:
    """Records computed from stimulus samples [start, stop)."""
    return (stim >= start) & (stim < stop)


def fit_capture(capture, plan: Plan, rate_hz: int = CAPTURE_RATE_HZ) -> ScaleFit:
    """The fit from a session that ran the fixture's profile (capture_plan)."""
    s = samples_of(capture)
    clock = measure_clock(capture, plan.profile, rate_hz)
    result = fit(capture.truth, capture.sample_stim, s["acc"], s["gyro"], rate_hz,
                 clock_ppm=clock.ppm)
    result.clock = clock.as_dict()
    return result


def fit(truth: motion.Truth, stim: np.ndarray, acc: np.ndarray, gyro: np.ndarray,
        rate_hz: int = CAPTURE_RATE_HZ, acc_fs_g: int = 2, gyro_fs_dps: int = 250,
        clock_ppm: float = 0.0) -> ScaleFit:
    """Fit accel and gyro corrections from the raw counts of the fixture's profile (after the
    offset registers; at the ranges of the offset calibration), one row per record, each
    computed from stimulus sample stim[i] of the truth; the gyro at the sample period of the
    measured clock_ppm."""
    lib = core.shared().lib
    holds, turns = poses(truth)
    result = core.CalResult()
    lib.ins_cal_result_default(C.byref(result))
    result.acc_fs_g, result.gyro_fs_dps = acc_fs_g, gyro_fs_dps
    result.clock_ppm = clock_ppm
    six = core.CalSix()
    lib.ins_cal_six_init(C.byref(six))
    means = []
    for n, h in enumerate(holds, 1):
        sel = _window(stim, h.start, h.stop)
        if not sel.any():
            raise RigError(f"scale fit: no samples in the hold at {h.start / 1000:.1f} s")
        means.append(acc[sel].mean(axis=0))
        _check_pose(n, means[-1], h.g_true)
        lib.ins_cal_six_add(C.byref(six), core.f3(*means[-1]), core.f3(*h.g_true))
    if lib.ins_cal_six_solve(C.byref(six), C.byref(result)) != 0:
        raise RigError(f"scale fit: the fixture's {len(holds)} static orientations do not span "
                       "3-D (the six-position profile gives six)")
    acc_matrix = dequantise(quantise(np.array(result.acc_matrix)))
    acc_residual = np.array(result.acc_residual, dtype=float)
    lsb = ACCEL_LSB_PER_G[ACCEL_RANGE_G.index(acc_fs_g)]
    fitted = (acc_matrix @ (np.array(means) + acc_residual).T).T / lsb
    fit_mg = (np.linalg.norm(fitted - [h.g_true for h in holds], axis=1) * 1000).tolist()
    gyro_matrix, axes = _gyro_fit(lib, stim, gyro, turns, result, rate_hz)
    return ScaleFit(acc_matrix, acc_residual, gyro_matrix, axes, fit_mg, result.clock_ppm)


def _check_pose(n: int, mean: np.ndarray, g_true: np.ndarray) -> None:
    """The n-th hold's accel reads the fixture's orientation (within POSE_TOLERANCE_DEG, far
    beyond any unit's scale and cross-axis errors): else the table was not turned as told."""
    cos = np.dot(mean, g_true) / (np.linalg.norm(mean) * np.linalg.norm(g_true) or 1.0)
    off = float(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    if not off <= POSE_TOLERANCE_DEG:
        def face(v):
            i = int(np.argmax(np.abs(v)))
            return ("+" if v[i] > 0 else "-") + "xyz"[i]
        raise FixtureNotPerformed(
            f"the unit was not turned as prompted: at its {_ordinal(n)} rest its accelerometer "
            f"read the board's {face(mean)} axis up, {off:.0f}° from the fixture's pose (the "
            f"board's {face(g_true)} axis up)")


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def _gyro_fit(lib, stim: np.ndarray, gyro: np.ndarray, turns: list[Turn], result,
              rate_hz: int):
    """Gyro correction from the turns: per sensor axis, every turn about it integrated (bias
    from the holds either side) against their total true angle. Axes never turned about keep
    the identity column."""
    turn = core.CalTurn()
    lib.ins_cal_turn_init(C.byref(turn))
    axes = sorted({t.axis for t in turns})
    raw = core.Raw()
    for axis in axes:
        lib.ins_cal_turn_begin(C.byref(turn))
        total = 0.0
        for t in (t for t in turns if t.axis == axis):
            bias = np.mean([gyro[_window(stim, h.start, h.stop)].mean(axis=0)
                            for h in (t.before, t.after)], axis=0)
            result.gyro_residual[:] = (-bias).tolist()
            sel = _window(stim, t.start, t.stop)
            _check_contiguous(stim[sel], rate_hz, t)
            for g in gyro[sel]:
                raw.gyro[:] = g.tolist()
                lib.ins_cal_turn_feed(C.byref(turn), C.byref(raw), C.byref(result))
            total += t.angle_rad
        if lib.ins_cal_turn_end(C.byref(turn), axis, total, rate_hz, C.byref(result)) != 0:
            raise RigError("scale fit: the gyro gain from the turns is singular")
    return dequantise(quantise(np.array(result.gyro_matrix))), axes


def _check_contiguous(stim: np.ndarray, rate_hz: int, t: Turn) -> None:
    """Every sample of a turn must be there: a lost one is a lost slice of the angle."""
    step = INTERNAL_RATE_HZ // rate_hz
    expected = (t.stop - t.start) // step
    if stim.size < expected - 1 or (stim.size > 1 and np.diff(stim).max() > step + 1):
        raise RigError(f"scale fit: samples missing during the turn at {t.start / 1000:.1f} s "
                       "(overruns or a lossy link): its angle cannot be integrated")


# ---- sessions ----------------------------------------------------------------------------

def capture_plan(fixture: motion.Profile, still_acc_mg: float | None = None,
                 target=None) -> Plan:
    """The fixture's profile at the capture rate (and the stillness threshold still_acc_mg, by
    default the firmware's); nothing is stored (neither is kept). On a target whose probes read
    every sample (rig.procedures.observed), the records thinned as in service."""
    params = {"RATE_HZ": CAPTURE_RATE_HZ}
    if still_acc_mg is not None:
        params["ZUPT_ACC_MG"] = still_acc_mg
    if target is not None:
        params = observed.thinned(target, params)
    setup_s = BOOT_S + PARAM_AT_S + PARAM_SPACING_S * len(params)
    return Plan(with_still_lead(fixture, setup_s),
                [(int((PARAM_AT_S + PARAM_SPACING_S * i) * INTERNAL_RATE_HZ),
                  param_set(name, value))
                 for i, (name, value) in enumerate(params.items())])


def cal_set_message(sensor: int, matrix: np.ndarray, residual, clock_ppm: float):
    return dialect.module().MAVLink_rig_cal_set_message(
        FIRMWARE_SYSTEM, FIRMWARE_COMPONENT, sensor,
        quantise(matrix).tolist(), [float(v) for v in residual], float(clock_ppm))


def apply_plan(result: ScaleFit, gyro_residual, template: motion.Profile) -> Plan:
    """Send both corrections, then store them, on the fixture at its starting pose."""
    messages = [cal_set_message(0, result.acc_matrix, result.acc_residual, result.clock_ppm),
                cal_set_message(1, result.gyro_matrix, gyro_residual, result.clock_ppm)]
    plan = [(int(at * INTERNAL_RATE_HZ), m) for at, m in zip(SET_AT_S, messages, strict=True)]
    plan.append((int(STORE_AT_S * INTERNAL_RATE_HZ), store_command()))
    return Plan(still_profile(APPLY_S, template), plan)


def check_applied(capture, plan: Plan) -> None:
    """The firmware echoed both RIG_CAL_SETs as sent and acknowledged the EEPROM save."""
    check_boot(capture)
    check_echoed(capture, [m for _, m in plan.messages if m.get_type() == "RIG_CAL_SET"])
    mav = dialect.module()
    if not any(a.command == mav.MAV_CMD_PREFLIGHT_STORAGE and a.result == mav.MAV_RESULT_ACCEPTED
               for a in capture.of_type("COMMAND_ACK")):
        raise RigError("the firmware did not acknowledge saving the scale calibration")


def check_echoed(capture, sent: list) -> None:
    """The firmware echoed each RIG_CAL_SET as sent."""
    echoes = {e.sensor: e for e in capture.of_type("RIG_CAL_SET")}
    for m in sent:
        e = echoes.get(m.sensor)
        if e is None or list(e.matrix) != list(m.matrix) or \
                not np.array_equal(np.float32(e.residual), np.float32(m.residual)) or \
                np.float32(e.clock_ppm) != np.float32(m.clock_ppm):
            raise RigError(f"the firmware did not confirm RIG_CAL_SET for sensor {m.sensor} "
                           "(refused: calibrating, or a matrix entry out of range)")


def calibrate(target: Target, unit, gyro_residual,
              fixture: str | motion.Profile = FIXTURE) -> ScaleFit:
    """Scale-calibrate an offset-calibrated unit on the fixture: capture, fit, apply, store.
    gyro_residual: the offset calibration's (the gyro fit does not move it)."""
    profile = fixture if isinstance(fixture, motion.Profile) else motion.load(fixture)
    plan = capture_plan(profile, CAPTURE_STILL_ACC_MG, target)
    capture = fresh_session(target, plan, unit, rate_hz=CAPTURE_RATE_HZ,
                            **observed.instrument(target))
    check_boot(capture)
    result = fit_capture(capture, plan)
    apply = apply_plan(result, gyro_residual, profile)
    check_applied(fresh_session(target, apply, unit), apply)
    return result


def verify(target: Target, unit, fixture: str | motion.Profile = FIXTURE) -> dict:
    """Run the fixture again on the (power-cycled) unit and measure, per static orientation,
    the calibrated acceleration's error (mg) and the tilt error (deg) against the truth."""
    profile = fixture if isinstance(fixture, motion.Profile) else motion.load(fixture)
    plan = capture_plan(profile, target=target)
    capture = fresh_session(target, plan, unit, rate_hz=CAPTURE_RATE_HZ,
                            **observed.instrument(target))
    check_boot(capture)
    s = samples_of(capture)
    lsb, _ = sensitivities(params_of(capture))
    up = s["up"] / analysis.UP_ONE
    truth_up = capture.truth.up()
    accel_mg, tilt_deg = [], []
    for h in poses(capture.truth)[0]:
        sel = _window(capture.sample_stim, h.start, h.stop)
        accel_mg.append(float(np.linalg.norm(s["acc_f"][sel].mean(axis=0) / lsb - h.g_true)
                              * 1000))
        tilt_deg.append(float(analysis.tilt_error_deg(up[sel],
                                                      truth_up[capture.sample_stim[sel]]).mean()))
    boot = capture.of_type("RIG_BOOT_INFO")[0]
    return {"loaded": boot.eeprom_state == 0, "verify_accel_mg": accel_mg,
            "verify_tilt_deg": tilt_deg}


def deviations(result: ScaleFit) -> dict:
    """How far each correction is from identity: |diagonal - 1| (scale) and the off-diagonal
    terms (cross-axis), and the sample clock from nominal, for the plausibility limits."""
    off = ~np.eye(3, dtype=bool)
    return {"acc_scale_dev": np.abs(np.diag(result.acc_matrix) - 1).tolist(),
            "acc_cross": np.abs(result.acc_matrix[off]).tolist(),
            "gyro_scale_dev": np.abs(np.diag(result.gyro_matrix) - 1).tolist(),
            "gyro_cross": np.abs(result.gyro_matrix[off]).tolist(),
            # null (not judged) where the clock was left at nominal unmeasured
            "clock_dev_ppm": None if (result.clock or {}).get("uncalibrated")
            else abs(result.clock_ppm)}
