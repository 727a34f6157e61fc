"""A profile's run: `run_profile` is what `rig run` and the pytest fixture `run_profile` call.

On the emulator a unit is first calibrated the way one coming off the line would be
(rig.procedures.units); the run's options are checked before any port or emulator is opened,
the session runs, and its records become the metrics JSON."""

from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rig import RigError, paths
from rig.analysis.calibration import booted_calibration, calibration_metrics
from rig.analysis.run_metrics import Run, align, metrics_of
from rig.mavlink.messages import param_set
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.procedures import scale
from rig.procedures.session import (
    BENCH_VERIFY_S,
    BOOT_S,
    CAL_S,
    FILTERS,
    PARAM_AT_S,
    PARAM_SPACING_S,
    RATES,
    SERVICE_TLM_DIV,
    calibration_plan,
    check_boot,
    check_params,
    fresh_session,
    with_still_lead,
)
from rig.procedures.units import calibrated_unit, private_copy
from rig.sim import faults
from rig.targets.base import (
    Capture,
    Plan,
    Target,
    Unit,
    params_of,
)
from rig.targets.sim import SimTarget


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
class RunResult:
    metrics: dict
    run: Run | None
    capture: Capture
    error: str | None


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


def injected_calibration(target: Target, options: RunOptions, rate_hz: int,
                         progress: bool = False) -> tuple[dict, list]:
    """Calibrate the unit a board is injected with, in the board's RAM and never its EEPROM
    (which holds the calibration of the board's own MPU6050, and which the firmware would
    otherwise apply to the injected counts): the offsets by injection, at the session's rate
    (the calibration counts samples: it takes 1000 / rate_hz times the emulator's still time);
    then the emulator's scale fit of the same unit, its accel residual moved by what the
    board's offset calibration found otherwise. Returns the calibration metrics and the
    two RIG_CAL_SET that finish it (with their sample indices), to open the next session,
    which follows without a reboot."""
    _, emulated = calibrated_unit(SimTarget(options.firmware), options.imu, options.seed)
    cal_s = CAL_S * INTERNAL_RATE_HZ / rate_hz
    plan = calibration_plan(BENCH_VERIFY_S, store=False, cal_s=cal_s)
    plan = Plan(plan.profile, [(0, param_set("RATE_HZ", rate_hz)), *plan.messages])
    with _progress(progress, plan.profile.duration, "calibrating") as tick:
        capture = fresh_session(target, plan, Unit(options.imu, options.seed), rate_hz=rate_hz,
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


def run_profile(target: Target, options: RunOptions, progress: bool = False) -> RunResult:
    """Run a profile on a (calibrated) unit and compute its metrics."""
    ready = prepare(options, name=target.name, emulated=target.emulated,
                    max_rate_hz=target.max_rate_hz)
    options, profile, params, rate = ready.options, ready.profile, ready.params, ready.rate_hz
    observe = {"instrument": ready.instrument} if target.emulated else {}
    setup_s, injected, fault_records = ready.setup_s, ready.faults, ready.fault_records
    cal, cal_set, cached = None, [], None
    if options.calibrate and target.emulated:
        unit, cached = calibrated_unit(target, options.imu, options.seed)
    else:
        unit = Unit(preset=options.imu, seed=options.seed)
        if options.calibrate and target.mode == "inject":  # a board: its own is physical
            cal, cal_set = injected_calibration(target, options, rate, progress)
    start = int(round(setup_s * INTERNAL_RATE_HZ))
    plan = Plan(with_still_lead(profile, setup_s),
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
            capture = fresh_session(target, plan, session_unit, rate_hz=rate, tlog=options.tlog,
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
    metrics = metrics_of(capture, run, profile, rate, cal, start, seed=options.seed,
                         imu=options.imu, rig=target.name,
                         filter=filter_name(params_of(capture)))
    metrics["faults"] = []
    if injected:
        # A faulted run ends with an error naming each fault (a tolerable link fault only
        # reports its losses, in `link`); the session's own error, e.g. a restart, follows.
        metrics["faults"] = faults.summary(capture, injected, setup_s)
        problems.insert(0, faults.run_error(capture, injected, setup_s))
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




