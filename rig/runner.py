"""Strategies: bring a unit to a state (booted, calibrated) and run a profile on it.

`run_profile` is what `rig run` and the pytest fixture `run_profile` call. On the emulator a
unit is first calibrated the way one coming off the line would be (offsets and residuals, then
scale and cross-axis on the tilt table, kept in its EEPROM), once per firmware, preset and seed;
the EEPROM image is cached in build/sim/units.
"""

import fcntl
import json
import os
import shutil
import sys
import tempfile
import zlib
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rig import FixtureNotPerformed, RigError, analysis, dialect, motion, paths, store
from rig.mpu6050 import ACCEL_LSB_PER_G, ACCEL_RANGE_G, GYRO_LSB_PER_DPS, GYRO_RANGE_DPS
from rig.sim import faults
from rig.target import CYCLES_PER_SAMPLE, INTERNAL_RATE_HZ, Capture, Plan, Unit

BOOT_S = 0.3  # firmware boot and sensor bring-up before the host talks to it
CAL_S = 5.0  # still time given to calibration (the default procedure needs at most 3 s of data)
VERIFY_S = 15.0  # still time after calibration over which residuals are re-measured. What it
# measures scatters by ~0.17 mg per accel axis from unit to unit (the calibration's mean of 3 s
# at the datasheet's 400 ug/rtHz) against the 0.5 mg limit; the window's own mean adds
# 0.4/sqrt(2T) mg on top. Of typical units 1-100, 7 failed at 5 s (0.13 mg), 1 at 15 s (0.07
# mg: unit 67, whose calibration is 0.58 mg off in any window); longer gains little, as the
# bias's own wander (instability) then outweighs it.
PARAM_AT_S = 0.35  # the first PARAM_SET: the firmware is up and sampling by then
PARAM_SPACING_S = 0.25  # between PARAM_SETs: a core parameter restarts the core, and its RX
# ring holds about one frame meanwhile
BENCH_VERIFY_S = 5.0  # a board's injected calibration re-measured over this (15 s is the
# emulator's; a bench run already waits ~10 s for the calibration at 500 Hz)
FIRMWARE_SYSTEM, FIRMWARE_COMPONENT = 1, 1
FILTERS = {"none": 0, "kalman": 1, "noise": 2, "sma": 3}
RATES = (100, 200, 250, 500, 1000)
SERVICE_TLM_DIV = 255  # a record every 255 samples: the firmware's load in service
UNITS = paths.BUILD / "sim" / "units"


@dataclass
class RunOptions:
    """One `rig run`: what to run and how."""

    profile: str | motion.Profile
    seed: int = 1
    imu: str = "typical"
    rate_hz: int | None = None
    filter: str | None = None
    params: dict = field(default_factory=dict)
    faults: list = field(default_factory=list)
    calibrate: bool = True
    tlog: Path | None = None
    firmware: Path | None = None
    instrument: str | None = None
    """How an emulated run learns each sample's outputs: "probes" (the default: read from the
    firmware's memory while it runs as in service, TLM_DIV 255) or "uart" (its RIG_SAMPLE
    records, one a sample: the instrument a board has, the link's own test, and the default
    of a run with faults, judged on the firmware's reports, and of another firmware). A board
    has only "uart"."""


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


@dataclass
class RunResult:
    metrics: dict
    run: Run | None
    capture: Capture
    error: str | None


# ---- messages the host sends ------------------------------------------------------------

def _mav():
    return dialect.module()


def param_set(name: str, value: float):
    m = _mav()
    return m.MAVLink_param_set_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT, name.encode(),
                                       float(value), m.MAV_PARAM_TYPE_REAL32)


def command(cmd: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    return _mav().MAVLink_command_long_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT, cmd, 0, *p)


def calibrate_command():
    # MAVLink: param1 = 1 gyro calibration, param5 = 1 accelerometer calibration
    return command(_mav().MAV_CMD_PREFLIGHT_CALIBRATION, 1, 0, 0, 0, 1)


def store_command():
    # MAV_CMD_PREFLIGHT_STORAGE param1 = 1: write parameters (and calibration) to EEPROM
    return command(_mav().MAV_CMD_PREFLIGHT_STORAGE, 1)


def firmware_params(options: RunOptions) -> dict:
    """The firmware parameters a run sets: --rate, --filter and every --param."""
    params = {}
    if options.rate_hz is not None:
        if options.rate_hz not in RATES:
            raise RigError(f"--rate {options.rate_hz}: the firmware samples at "
                           f"{', '.join(map(str, RATES))} Hz")
        params["RATE_HZ"] = options.rate_hz
    if options.filter is not None:
        if options.filter not in FILTERS:
            raise RigError(f"--filter {options.filter!r}: choose one of {', '.join(FILTERS)}")
        params["FILTER"] = FILTERS[options.filter]
    rate = options.params.get("RATE_HZ")
    if rate is not None and rate not in RATES:
        raise RigError(f"--param RATE_HZ={rate:g}: the firmware samples at "
                       f"{', '.join(map(str, RATES))} Hz")
    for name, value in options.params.items():
        if name in params and params[name] != value:
            option = "--rate" if name == "RATE_HZ" else "--filter"
            raise RigError(f"{option} and --param {name}={value:g} disagree: give one of them")
    params.update(options.params)
    return params


def filter_name(params: dict) -> str:
    """The noise filter a run's parameters chose, by name: "default" if they left it."""
    value = params.get("FILTER")
    return "default" if value is None else next(
        (name for name, v in FILTERS.items() if v == value), f"{value:g}")


def still_profile(seconds: float, template: motion.Profile | None = None) -> motion.Profile:
    """A still fixture for `seconds`, at the template's attitude (flat by default)."""
    data = {"name": "still-fixture", "segments": [{"type": "still", "duration": seconds}]}
    if template is not None:
        roll, pitch, yaw = np.degrees(motion.euler_from_quat(template.attitude))
        data["attitude"] = {"roll": float(roll), "pitch": float(pitch), "yaw": float(yaw)}
    return motion.from_dict(data, source="<still fixture>")


def prefixed(profile: motion.Profile, seconds: float) -> motion.Profile:
    """The profile with `seconds` of still before it (boot time of the session)."""
    return _with_segments(profile, [motion.Segment(kind="still", duration=seconds),
                                    *profile.segments])


def kept_still(profile: motion.Profile, seconds: float) -> motion.Profile:
    """The profile, kept still at its end until it lasts `seconds` (unchanged if it does)."""
    short = seconds - profile.duration
    if short <= 0:
        return profile
    return _with_segments(profile, [*profile.segments,
                                    motion.Segment(kind="still", duration=short)])


def _with_segments(profile: motion.Profile, segments: list) -> motion.Profile:
    return motion.Profile(profile.name, segments, description=profile.description,
                          gravity=profile.gravity,
                          temperature=float(profile.evaluate([0.0]).temperature[0]),
                          attitude=profile.attitude, mount=profile.mount)


# ---- sessions -----------------------------------------------------------------------------

def samples_of(capture: Capture) -> dict:
    """RIG_SAMPLE fields as arrays, one row per record (or per sample the probes read)."""
    if capture.samples is not None:
        return capture.samples
    recs = capture.of_type("RIG_SAMPLE")
    names = ("sample", "acc", "gyro", "acc_f", "vel", "pos", "up",
             "compute_cycles", "latency_cycles", "flags")
    return {n: np.array([getattr(r, n) for r in recs]) for n in names}


def _during_stimulus(capture: Capture, name: str) -> list:
    """Messages of a type the firmware sent while the stimulus ran. Once it ends the chip
    stops sampling and the firmware rightly reports that in the drain; that is not the run's
    fault. The harness's `tx` events place every frame in simulated time."""
    if capture.events is None:
        return capture.of_type(name)
    end = len(capture.truth) * CYCLES_PER_SAMPLE
    cycles = faults.message_cycles(capture.messages, capture.events.tx)
    return [m for m, c in zip(capture.messages, cycles, strict=True)
            if m.get_type() == name and c <= end]


def check_boot(capture: Capture, faulted: bool = False) -> None:
    """Fail with the reason when the firmware did not come up. faulted: a fault run, whose
    session errors and fault reports become the run's error (rig.sim.faults.judge) instead."""
    if capture.error and not faulted:
        raise (FixtureNotPerformed if capture.not_performed else RigError)(capture.error)
    boots = capture.of_type("RIG_BOOT_INFO")
    if not boots and not capture.link["frames"]:
        raise RigError(f"the link is silent: no MAVLink frame arrived from the firmware "
                       f"({capture.link['bytes_received']} bytes received); check the port, "
                       "its baud rate and the cable")
    if not boots:
        raise RigError("the firmware sent no RIG_BOOT_INFO: it did not boot, or it is not the "
                       "rig firmware (flash it with `rig flash`)")
    if boots[0].dialect_hash != dialect.dialect_hash():
        raise RigError(f"the firmware speaks another dialect (hash {boots[0].dialect_hash:#x}, "
                       f"host {dialect.dialect_hash():#x}): rebuild and flash it")
    for text in [] if faulted else _during_stimulus(capture, "STATUSTEXT"):
        if text.severity <= _mav().MAV_SEVERITY_ERROR:
            raise RigError(f"the firmware reported: {text.text}")


def check_params(capture: Capture, params: dict) -> None:
    """Every parameter the run set took effect, or the run fails naming it and the reason the
    firmware gave (the reply to a refused PARAM_SET carries the unchanged value)."""
    values = {m.param_id: m.param_value for m in capture.of_type("PARAM_VALUE")}
    texts = [t.text for t in capture.of_type("STATUSTEXT")]
    for name, value in params.items():
        why = next((t for t in texts if name in t), None)
        if name not in values:
            raise RigError(f"--param {name}: the firmware did not accept it"
                           + (f" ({why})" if why else " (no reply)")
                           + "; `rig run --param` takes the names the firmware lists")
        if not np.isclose(values[name], value, rtol=1e-6, atol=1e-9):
            raise RigError(f"--param {name}={value:g}: refused, the firmware kept "
                           f"{values[name]:g}" + (f" ({why})" if why else ""))


def calibration_plan(extra_still_s: float = VERIFY_S, store: bool = True,
                     cal_s: float = CAL_S) -> Plan:
    profile = still_profile(BOOT_S + cal_s + extra_still_s)
    messages = [(int(BOOT_S * INTERNAL_RATE_HZ), calibrate_command())]
    if store:
        messages.append((int((BOOT_S + cal_s) * INTERNAL_RATE_HZ), store_command()))
    return Plan(profile, messages)


def params_of(capture: Capture) -> dict:
    """The firmware's parameters as it reported them (PARAM_VALUE), by name."""
    return {m.param_id: m.param_value for m in capture.of_type("PARAM_VALUE")}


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
    block.update(converged=bool(last.state == _mav().RIG_CAL_CONVERGED),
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


def _unit_key(preset: str, seed: int) -> str:
    """What a cached unit depends on: the firmware build, the preset and seed, the calibration's
    windows, and the scale procedure (its fixture profile and the host code that fits it and
    measures the clock)."""
    from rig import scale
    fw = paths.FIRMWARE_HASH.read_text().strip() if paths.FIRMWARE_HASH.exists() else "dev"
    procedure = zlib.crc32(Path(scale.__file__).read_bytes()
                           + (paths.PROFILES / f"{scale.FIXTURE}.toml").read_bytes()
                           + f"{CAL_S} {VERIFY_S}".encode())
    return f"{fw}-{procedure:08x}-{Path(preset).stem}-{seed}"


def calibrated_unit(target, preset: str, seed: int) -> tuple[Unit, dict]:
    """An emulated unit of this preset and seed that went through calibration as one off the
    line would: offsets on the still fixture, then scale on the tilt table (rig.scale), both
    kept in its EEPROM; with what that calibration measured. Cached per firmware build: an
    entry is its EEPROM image and a JSON record, written together (temporary files renamed)
    under a lock, so that two runs on one new unit calibrate it once. An entry that does not
    verify (unreadable, or its EEPROM record not the one the JSON describes) is calibrated
    again, and the run says so."""
    UNITS.mkdir(parents=True, exist_ok=True)
    stem = UNITS / _unit_key(preset, seed)
    eeprom, record = stem.with_suffix(".eeprom"), stem.with_suffix(".json")
    with open(stem.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        why = _cache_fault(eeprom, record)
        if why is not None:
            if why != "absent":
                print(f"rig: the cached {preset} unit (seed {seed}) did not verify ({why}): "
                      "calibrating it again", file=sys.stderr)
            _calibrate_unit(target, preset, seed, eeprom, record)
        return Unit(preset=preset, seed=seed, eeprom=eeprom), json.loads(record.read_text())


def _cache_fault(eeprom: Path, record: Path) -> str | None:
    """Why a unit cache entry cannot be used ("absent" when it was never made), or None."""
    if not (eeprom.exists() and record.exists()):
        return "absent"
    try:
        cal = json.loads(record.read_text())
        return store.disagreement(store.calibration(eeprom), cal["offsets"], cal["scale"])
    except RigError as e:
        return f"EEPROM image: {e}"
    except (OSError, ValueError, KeyError, TypeError) as e:
        return f"its record {record.name} is unreadable: {e}"


def _calibrate_unit(target, preset: str, seed: int, eeprom: Path, record: Path) -> None:
    from rig import scale
    with tempfile.TemporaryDirectory(prefix="rig-unit-", dir=UNITS) as tmp:
        work = Path(tmp) / "eeprom.bin"
        capture = target.execute(calibration_plan(), Unit(preset, seed, work))
        check_boot(capture)
        cal = calibration_metrics(capture, BOOT_S + CAL_S)
        if not cal["converged"]:
            raise RigError(f"calibration of the emulated {preset} unit (seed {seed}) did "
                           f"not converge (state {cal.get('state')}); see "
                           f"`rig accept --seed {seed}`")
        fit = scale.calibrate(target, Unit(preset, seed, work),
                              cal["offsets"]["gyro_residual"])
        cal["scale"] = fit.as_dict()
        (Path(tmp) / "record.json").write_text(json.dumps(cal))
        # the JSON last: an entry is whole only once both are in place
        os.replace(work, eeprom)
        os.replace(Path(tmp) / "record.json", record)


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


def injected_calibration(target, options: RunOptions, rate_hz: int,
                         progress: bool = False) -> tuple[dict, list]:
    """Calibrate the unit a board is injected with, in the board's RAM and never its EEPROM
    (which holds the calibration of the board's own MPU6050, and which the firmware would
    otherwise apply to the injected counts): the offsets by injection, at the session's rate
    (the calibration counts samples: it takes 1000 / rate_hz times the emulator's still time);
    then the emulator's scale fit of the same unit, its accel residual moved by what the
    board's offset calibration found otherwise. Returns the calibration metrics and the
    two RIG_CAL_SET that finish it (with their sample indices), to open the next session,
    which follows without a reboot."""
    from rig import scale
    from rig.target import SimTarget
    _, emulated = calibrated_unit(SimTarget(options.firmware), options.imu, options.seed)
    cal_s = CAL_S * INTERNAL_RATE_HZ / rate_hz
    plan = calibration_plan(BENCH_VERIFY_S, store=False, cal_s=cal_s)
    plan = Plan(plan.profile, [(0, param_set("RATE_HZ", rate_hz)), *plan.messages])
    with _progress(progress, plan.profile.duration, "calibrating") as tick:
        capture = session(target, plan, Unit(options.imu, options.seed), rate_hz=rate_hz,
                          progress=tick)
    check_boot(capture)
    cal = calibration_metrics(capture, BOOT_S + cal_s)
    if not cal["converged"]:
        raise RigError(f"calibration of the injected {options.imu} unit (seed {options.seed}) "
                       f"on {target.name} did not converge (state {cal.get('state')})")
    board, fit = cal["offsets"], emulated["scale"]
    # Both offset calibrations brought raw + residual to the same still reading, each with its
    # own registers (the board's power-on ones are its own chip's): the fit's accel residual
    # then moves by the difference of their residuals. The fit leaves the gyro's as it was.
    acc_residual = np.array(fit["acc_residual"]) + np.array(board["acc_residual"]) \
        - np.array(emulated["offsets"]["acc_residual"])
    messages = [scale.cal_set_message(0, np.reshape(fit["acc_matrix"], (3, 3)), acc_residual,
                                      fit["clock_ppm"]),
                scale.cal_set_message(1, np.reshape(fit["gyro_matrix"], (3, 3)),
                                      board["gyro_residual"], fit["clock_ppm"])]
    cal["scale"] = fit
    return cal, [(int(at * INTERNAL_RATE_HZ), m)
                 for at, m in zip(scale.SET_AT_S, messages, strict=True)]


@contextmanager
def private_copy(unit: Unit):
    """The unit with a throw-away copy of its EEPROM, so a run never changes the cached one."""
    if unit.eeprom is None:
        yield unit
        return
    with tempfile.TemporaryDirectory(prefix="rig-run-") as tmp:
        copy = Path(tmp) / "eeprom.bin"
        shutil.copy(unit.eeprom, copy)
        yield Unit(unit.preset, unit.seed, copy, unit.who_am_i)


def session(target, plan: Plan, unit, **kwargs) -> Capture:
    """One session from the unit's EEPROM: the emulator's is a power cycle; a board is
    rebooted first, so that nothing an earlier session set (parameters, a calibration not
    stored) stays into this one."""
    if not target.emulated:
        target.reboot()
    return target.execute(plan, unit, **kwargs)


@dataclass
class Prepared:
    """A run's options checked against what its target can do, before anything is opened."""

    options: RunOptions
    profile: motion.Profile
    params: dict
    rate_hz: int
    instrument: str
    setup_s: float
    faults: list
    fault_records: list


def prepare(options: RunOptions, *, name: str, emulated: bool, max_rate_hz: int) -> Prepared:
    """Check a run before any port or emulator is opened: the profile, the parameters, the
    rate the target takes, the faults (emulator only). RigError names what cannot work."""
    profile = options.profile if isinstance(options.profile, motion.Profile) \
        else motion.load(options.profile)
    if options.faults and not emulated:
        raise RigError(f"--fault {options.faults[0]}: faults are injected by the emulator; "
                       "run with --rig sim")
    if options.rate_hz is None and "RATE_HZ" not in options.params and max_rate_hz < 1000:
        options = replace(options, rate_hz=max_rate_hz)  # the firmware's own is 1000
    # The emulator reads our firmware's memory; a faulted run is judged on what the firmware
    # reports over its link (the records' flags, the frames lost), and another firmware's
    # variables are not ours to name: their records are their instrument.
    ours = options.firmware is None or Path(options.firmware).resolve() == \
        paths.FIRMWARE_ELF.resolve()
    instrument = options.instrument or (
        "probes" if emulated and ours and not options.faults else "uart")
    if instrument not in ("probes", "uart"):
        raise RigError(f"--instrument {instrument}: choose probes (the emulator reads the "
                       "firmware's memory) or uart (its RIG_SAMPLE records)")
    if instrument == "probes" and not emulated:
        raise RigError(f"--instrument probes: {name} is a board, whose memory only the "
                       "emulator can read; use --instrument uart (its default)")
    params = firmware_params(options)
    if instrument == "probes":
        # the firmware as in service: the probes read every sample, the link thins its records
        params = {"TLM_DIV": SERVICE_TLM_DIV, **params}
    rate = int(params.get("RATE_HZ", 1000))
    if rate > max_rate_hz:
        raise RigError(f"--rate {rate}: {name} takes injected samples at up to "
                       f"{max_rate_hz} Hz (a RIG_INJECT and a record each sample are "
                       "more than the firmware has time for at 1 kHz); give --rate "
                       f"{max_rate_hz}, or let the board read its own sensor (physical "
                       "mode, `pytest --rig-mode physical`)")
    setup_s = BOOT_S + (PARAM_AT_S + PARAM_SPACING_S * len(params) if params else 0.0)
    # a bad spec fails here, before any session
    records = faults.parse_all(options.faults, offset_s=setup_s, duration_s=profile.duration)
    return Prepared(options, profile, params, rate, instrument, setup_s,
                    [faults.parse(spec) for spec in options.faults], records)


def run_profile(target, options: RunOptions, progress: bool = False) -> RunResult:
    """Run a profile on a (calibrated) unit and compute its metrics."""
    ready = prepare(options, name=target.name, emulated=target.emulated,
                    max_rate_hz=target.max_rate_hz)
    options, profile, params, rate = ready.options, ready.profile, ready.params, ready.rate_hz
    observe = {"instrument": ready.instrument} if target.emulated else {}
    setup_s, injected, fault_records = ready.setup_s, ready.faults, ready.fault_records
    from rig import scale
    cal, cal_set, cached = None, [], None
    if options.calibrate and target.emulated:
        unit, cached = calibrated_unit(target, options.imu, options.seed)
    else:
        unit = Unit(preset=options.imu, seed=options.seed)
        if options.calibrate and target.mode == "inject":  # a board: its own is physical
            cal, cal_set = injected_calibration(target, options, rate, progress)
    start = int(round(setup_s * INTERNAL_RATE_HZ))
    plan = Plan(prefixed(profile, setup_s),
                [(int((PARAM_AT_S + PARAM_SPACING_S * i) * INTERNAL_RATE_HZ), param_set(k, v))
                 for i, (k, v) in enumerate(params.items())]
                + cal_set,
                fault_records)
    total_s = profile.duration + setup_s
    with private_copy(unit) as session_unit, _progress(progress, total_s) as tick:
        if cal_set:  # the calibration's session left the board as this one starts from
            capture = target.execute(plan, session_unit, rate_hz=rate, tlog=options.tlog,
                                     progress=tick)
            scale.check_echoed(capture, [m for _, m in cal_set])
        else:
            capture = session(target, plan, session_unit, rate_hz=rate, tlog=options.tlog,
                              progress=tick, **observe)
    check_boot(capture, faulted=bool(injected))
    check_params(capture, params)
    problems = []
    if cached is not None:
        cal = booted_calibration(capture, cached, start)
        if not cal["loaded"] and not injected:
            problems.append(f"the calibrated {options.imu} unit (seed {options.seed}) booted "
                            f"without its calibration (EEPROM: {cal['eeprom_state']}): the "
                            "run measured an uncalibrated unit")
    run = align(capture, start, rate)
    metrics = metrics_of(capture, run, profile, options, target, rate, cal, start)
    metrics["faults"] = []
    if injected:
        # A faulted run ends with an error naming each fault (a tolerable link fault only
        # reports its losses, in `link`); the session's own error, e.g. a restart, follows.
        metrics["faults"] = faults.summary(capture, injected, setup_s)
        problems.insert(0, faults.judge(capture, injected, setup_s))
    if all(f.kind.group == "link" for f in injected):  # other faults stop the records anyway
        problems.append(incomplete(run, metrics["samples"], rate, setup_s))
    problems.append(capture.error)
    error = "; ".join(e for e in problems if e) or None
    return RunResult(metrics=metrics, run=run, capture=capture, error=error)


SILENCE_RECORDS = 3  # record periods without a record that make a link silent, and never
SILENCE_S = 0.5  # less than this: a loaded host may hold a few frames back for a moment


def incomplete(run: Run | None, samples: dict, rate_hz: int, setup_s: float) -> str | None:
    """Why a run did not measure what it claims, or None: no record of the profile arrived, a
    silence in the records (at the end: the link stopped), or records lost beyond what a run
    tolerates. Counted against what the firmware should have sent (`samples.due`), never only
    between records that arrived."""
    due, received = samples["due"], samples["received"]
    if due == 0:
        return (f"the profile lasted {samples['sent']} samples at {rate_hz} Hz, too short "
                "for a record: nothing was measured")
    if run is None or not received:
        return f"no sample record of the profile arrived (0 of {due}): the link is silent"
    period_s = samples["record_every"] / rate_hz
    allowed = max(SILENCE_S, SILENCE_RECORDS * period_s)
    profile_s = samples["sent"] / rate_hz
    edges = np.concatenate([[0.0], run.t, [profile_s]])
    gaps = np.diff(edges)
    at = int(np.argmax(gaps))
    if gaps[at] > allowed:
        where = (f"went silent {edges[at]:.3f} s into the profile (setup {setup_s:g} s before "
                 f"it) and stayed so to its end ({profile_s:.3f} s)" if at == len(gaps) - 1
                 else f"was silent from {edges[at]:.3f} s to {edges[at + 1]:.3f} s of the "
                 "profile")
        return f"the link {where}: {received} of {due} sample records received"
    if samples["lost"] > faults.LINK_TOLERANCE * due:
        return (f"{samples['lost']} of {due} sample records lost "
                f"({samples['lost'] / due:.1%}), beyond the {faults.LINK_TOLERANCE:.0%} a run "
                "tolerates")
    return None


@contextmanager
def _progress(enabled: bool, total_s: float, what: str = "simulated"):
    """A progress bar in the stimulus's seconds when the output is a terminal."""
    if not enabled:
        yield None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    with Progress(TextColumn(what), BarColumn(),
                  TextColumn("{task.completed:.1f}/{task.total:.1f} s"),
                  TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task("run", total=total_s)
        last = [0.0]

        def tick(sim_s: float):
            if sim_s - last[0] >= 0.1:
                last[0] = sim_s
                bar.update(task, completed=sim_s)
        yield tick


def truth_in_level_frame(nav: np.ndarray, quat_at_alignment: np.ndarray) -> np.ndarray:
    """Navigation-frame vectors (N, 3) in the firmware's level frame (docs/profiles.md,
    "Frames"): z up, heading from the sensor's x at alignment projected on the horizontal. No
    magnetometer, so the firmware cannot know the fixture's heading: truth goes to its frame."""
    sensor = motion.quat_rotate(motion.quat_conjugate(quat_at_alignment), nav)
    up = motion.quat_rotate(motion.quat_conjugate(quat_at_alignment), np.array([0.0, 0.0, 1.0]))
    return sensor @ analysis.level_from_sensor(up).T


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
    up = s["up"][sel] / analysis.UP_ONE
    roll, pitch = analysis.roll_pitch_from_up(up)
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


def metrics_of(capture: Capture, run: Run | None, profile: motion.Profile,
               options: RunOptions, target, rate_hz: int, cal: dict | None,
               run_start: int = 0) -> dict:
    """The metrics JSON (contract in docs/usage.md): every key present, null where it does not
    apply."""
    # what the stimulus held: the chip's own clock (ppm) sets how many samples the profile took
    n_expected = -(-(len(capture.truth) - run_start) * rate_hz // INTERNAL_RATE_HZ)
    received = 0 if run is None else len(run.t)
    # records due: one per TLM_DIV samples the firmware processed (an overrun is a sample it
    # did not process, counted apart); probes read every sample processed
    every = 1 if capture.samples is not None else max(1, int(params_of(capture).get("TLM_DIV", 1)))
    overruns = 0 if run is None else int(((run.flags & _mav().RIG_SAMPLE_OVERRUN) != 0).sum())
    due = max(0, n_expected - overruns) // every
    overrun_flag = _mav().RIG_SAMPLE_OVERRUN
    timing = capture.of_type("RIG_TIMING")
    metrics = {
        "profile": profile.name, "seed": options.seed, "rig": target.name, "rate_hz": rate_hz,
        "filter": filter_name(params_of(capture)), "imu": options.imu,
        "samples": {"sent": n_expected, "due": due, "record_every": every,
                    "instrument": "uart" if capture.samples is None else "probes",
                    "received": received, "lost": max(0, due - received),
                    # over the profile only: setting parameters restarts the core (overruns)
                    "overruns": 0 if run is None
                    else int(((run.flags & overrun_flag) != 0).sum())},
        "calibration": cal or {"converged": None, "iterations": None, "still_s": None,
                               "residual_accel_mg": None, "residual_gyro_dps": None},
        "latency": dict.fromkeys(("compute_cycles_p50", "compute_cycles_p99",
                                  "compute_cycles_max", "p99_us", "cpu_duty")),
        "displacement": dict.fromkeys(("truth_m", "estimate_m", "error_m", "error_pct",
                                       "hold_drift_m", "compared", "move_error_pct")),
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
        duty = analysis.duty_from_sleep(ev.int_cycles[sel], ev.int_sleep[sel])
    elif timing:
        duty = timing[-1].duty_permille / 1000
    metrics["latency"] = analysis.latency(run.compute_cycles, run.latency_cycles, duty=duty)
    w = analysis.windows(run.moving)
    metrics["noise"] = analysis.noise(run.acc, run.gyro, w.still)
    translating = np.linalg.norm(run.truth_vel, axis=1) > 1e-9
    if translating.any():
        # a bench knows the rail's travel between its stops, not the board's heading on the
        # carriage: there the lengths are compared (docs/profiles.md, "Frames")
        metrics["displacement"] = analysis.displacement(
            run.pos, run.truth_pos, w, rate_hz, direction_known=not capture.truth_at_rest_only,
            moving=run.moving)
    if run.rotating.any() or not w.has_motion:
        metrics["angle"] = analysis.angle(run.up, run.truth_up, w, run.rotating, rate_hz)
        if capture.truth_at_rest_only:  # the peak is during the turn, where no truth is
            metrics["angle"]["tilt_err_peak_deg"] = None
    return metrics
