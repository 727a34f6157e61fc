"""`rig accept`: the calibration acceptance check of one unit, for the production line.

The unit sits on the still fixture: it is calibrated, then verified over a further still
window — residual bias per axis re-measured after calibration, noise density per axis against
the datasheet, die temperature — each item against fixtures/limits.toml with its margin. With
`store`, the calibration is saved to EEPROM and proven: the unit is power-cycled, must report
the record loaded, and its residuals are measured again.

On the tilt table (a fixture that turns, e.g. `six-position`) the offsets are calibrated at the
table's starting pose, then the table's static orientations and known turns give the scale
calibration (rig.scale), and the fixture is run once more to verify it: accel and tilt error
per orientation. Every session is a power cycle, so a tilt-table check keeps the calibration
in EEPROM from the offsets on.

The procedure is the same on the emulator and on a board; only the target differs. A board
(rig.bench.SerialTarget in physical mode) is accepted with its own sensor: the operator puts it
on the still fixture when prompted, the commands go out at the plan's sample counts of the
firmware's own clock, and `store` reboots it (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) where the
emulator is power-cycled. On the tilt table the operator is walked through every orientation
and turn (rig.bench.fixture_steps: "turn the table about its x hinge by 90° ..., until the
board's +y axis points up", the base's 90° turn about the vertical), every session starts from
a reboot, the RIG_CAL_SETs go out at a rest, each awaited by its echo, and the sample clock is
measured against the host's clock instead of the table's duration (rig.scale.measure_clock),
which a person sets. A table not turned as prompted (no turn seen, a rest in another pose)
fails `scale.calibrated` (or `scale.verified`, in the verification's run) with the reason.
"""

import math
import tempfile
import tomllib
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rig import FixtureNotPerformed, RigError, analysis, dialect, motion, paths, runner, scale
from rig.mpu6050 import dlpf_coefficient
from rig.target import INTERNAL_RATE_HZ, Capture, Plan, Unit, open_target

ACCEPT_SECTIONS = ("calibration", "noise", "temperature")
ACCEPT_STILL_S = runner.CAL_S + runner.VERIFY_S
"""Time on the still fixture (after boot): the calibration, then the verification window; a
shorter still fixture is kept still at its end for that long."""
ACCEPT_RATE_HZ = 1000
"""The firmware's default sample rate, which the plan's windows (the calibration's runner.CAL_S
counted in samples) and the limits are made for."""


def load_limits(path: Path = paths.LIMITS) -> dict:
    """The limits file: tables of `<metric>_min` / `<metric>_max` numbers (analysis.judge), and
    `real_fixtures.VARIATION` tables of such tables (a variation's own limits); anything else
    is named in one sentence here rather than failing in the middle of a run."""
    try:
        with open(path, "rb") as f:
            limits = tomllib.load(f)
    except FileNotFoundError:
        raise RigError(f"limits file {path} does not exist") from None
    except tomllib.TOMLDecodeError as e:
        raise RigError(f"limits file {path} is not valid TOML: {e}") from None
    def check(section: str, table) -> None:
        if not isinstance(table, dict):
            raise RigError(f"limits file {path}: section `{section}` must be a table")
        for key, value in table.items():
            if not key.endswith(("_min", "_max")):
                raise RigError(f"limits file {path}: `{section}.{key}` must end in _min or _max")
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise RigError(f"limits file {path}: `{section}.{key}` must be a number, got "
                               f"{value!r}")

    for section, table in limits.items():
        if section == "real_fixtures" and isinstance(table, dict):
            for variation, sections in table.items():
                if not isinstance(sections, dict):
                    raise RigError(f"limits file {path}: `real_fixtures.{variation}` must be a "
                                   "table of sections")
                for name, own in sections.items():
                    check(f"real_fixtures.{variation}.{name}", own)
        else:
            check(section, table)
    return limits


def dlpf_noise_bandwidth_hz(dlpf_cfg: int) -> float:
    """Equivalent noise bandwidth of the chip's DLPF model at the 1 kHz internal rate:
    white noise of density N leaves it with variance N² x this."""
    k = dlpf_coefficient(dlpf_cfg)
    h = np.zeros(4000)
    y1 = y2 = 0.0
    for i in range(h.size):  # impulse response of the two cascaded sections
        y1 += k * ((1.0 if i == 0 else 0.0) - y1)
        y2 += k * (y1 - y2)
        h[i] = y2
    return float(np.sum(h**2) * INTERNAL_RATE_HZ / 2)


def noise_metrics(samples: dict, sel: np.ndarray, params: dict) -> dict:
    """Noise per axis over the still window: raw-count sigma and the density it implies."""
    acc_lsb, gyro_lsb = runner.sensitivities(params)
    bw = dlpf_noise_bandwidth_hz(int(params.get("DLPF_CFG", 1)))
    acc_sigma = np.std(samples["acc"][sel].astype(float), axis=0)
    gyro_sigma = np.std(samples["gyro"][sel].astype(float), axis=0)
    return {
        "accel_lsb_sigma": acc_sigma.tolist(),
        "gyro_lsb_sigma": gyro_sigma.tolist(),
        "accel_density_ug_rthz": (acc_sigma / acc_lsb * 1e6 / np.sqrt(bw)).tolist(),
        "gyro_density_mdps_rthz": (gyro_sigma / gyro_lsb * 1e3 / np.sqrt(bw)).tolist(),
    }


def acceptance_plan(fixture: motion.Profile, store: bool) -> Plan:
    """Calibrate on the fixture, then keep still for the verification window."""
    cal_at = int(runner.BOOT_S * INTERNAL_RATE_HZ)
    messages = [(cal_at // 3, _request_params()), (cal_at, runner.calibrate_command())]
    if store:
        messages.append((int((runner.BOOT_S + runner.CAL_S) * INTERNAL_RATE_HZ),
                         runner.store_command()))
    return Plan(runner.prefixed(fixture, runner.BOOT_S), messages)


def _request_params():
    m = dialect.module()
    return m.MAVLink_param_request_list_message(runner.FIRMWARE_SYSTEM, runner.FIRMWARE_COMPONENT)


def verify_window(capture, from_s: float) -> np.ndarray:
    stim = capture.sample_stim
    return (stim >= int(from_s * INTERNAL_RATE_HZ)) & (stim < len(capture.truth))


class AcceptUnit:
    """The unit under acceptance: a target plus the unit's identity and, for an emulated unit,
    its chip and EEPROM (unit; None for a board, which has its own)."""

    def __init__(self, target, unit: Unit | None, fixture: motion.Profile, unit_id: str):
        self.target, self.unit, self.fixture, self.unit_id = target, unit, fixture, unit_id


@contextmanager
def open_unit(args):
    """The unit `rig accept` names: an emulated one (fresh EEPROM) or the board on a port,
    whose own sensor the operator puts on the still fixture (rig.bench physical mode)."""
    fixture = motion.load(getattr(args, "fixture", None) or "still")
    if args.rig != "sim":
        _check_board_fixture(fixture)
        # physical mode: the firmware reads its own MPU6050; injected counts would say
        # nothing of it
        with open_target(args.rig, baud=args.baud, firmware=args.firmware,
                         mode="physical") as target:
            if target.boot.rate_hz != ACCEPT_RATE_HZ:
                raise RigError(f"the board on {target.port} samples at {target.boot.rate_hz} Hz "
                               f"(RATE_HZ in its EEPROM) and rig accept checks at "
                               f"{ACCEPT_RATE_HZ} Hz: set RATE_HZ to {ACCEPT_RATE_HZ} and store "
                               "it, or reset its parameters (MAV_CMD_PREFLIGHT_STORAGE, "
                               "param1 = 2)")
            yield AcceptUnit(target, None, fixture, args.unit_id or args.rig.split(":", 1)[1])
        return
    with tempfile.TemporaryDirectory(prefix="rig-accept-") as tmp:
        with open_target(args.rig, baud=args.baud, firmware=args.firmware) as target:
            unit = Unit(preset=args.imu, seed=args.seed, eeprom=Path(tmp) / "eeprom.bin")
            yield AcceptUnit(target, unit, fixture,
                             args.unit_id or f"sim-{Path(args.imu).stem}-{args.seed}")


def _check_board_fixture(fixture: motion.Profile) -> None:
    """A board is accepted at rest on the still fixture, or turned by the operator through the
    tilt table's orientations; anything else is refused before anyone is prompted."""
    if turns(fixture):
        from rig import bench
        try:
            bench.fixture_steps(fixture)
        except RigError as e:
            raise RigError(f"rig accept --fixture {fixture.name} on a board: {e}") from None
        if any(seg.kind == "translate" for seg in fixture.segments):
            raise RigError(f"rig accept --fixture {fixture.name} on a board: the fixture also "
                           "moves the unit along the rail, and the tilt table only turns it")
        return
    if any(seg.kind != "still" for seg in fixture.segments):
        raise RigError(f"rig accept --fixture {fixture.name} on a board: the fixture moves the "
                       "unit, and a board is accepted at rest on the still fixture (the default) "
                       "or turned on the tilt table (six-position)")


def turns(fixture: motion.Profile) -> bool:
    """Is the fixture the tilt table (it rotates the unit), so that scale can be calibrated?"""
    return any(seg.kind == "rotate" for seg in fixture.segments)


def accept(au: AcceptUnit, *, unit_id: str | None = None, store: bool = False,
           limits: dict | None = None) -> dict:
    """Run the acceptance check; the record says pass or fail per item and overall."""
    limits = limits or load_limits()
    tilt_table = turns(au.fixture)
    still = runner.still_profile(ACCEPT_STILL_S, au.fixture) if tilt_table \
        else runner.kept_still(au.fixture, ACCEPT_STILL_S)
    capture = au.target.execute(acceptance_plan(still, store or tilt_table), au.unit)
    runner.check_boot(capture)
    _check_calibration_answered(capture)
    params = runner.params_of(capture)
    verify_from = runner.BOOT_S + runner.CAL_S
    cal = runner.calibration_metrics(capture, verify_from)
    offsets = cal.pop("offsets", None)
    why_not = _not_converged_because(cal.pop("state", None))
    sel = verify_window(capture, verify_from)
    s = runner.samples_of(capture)
    metrics = {"calibration": cal,
               "noise": noise_metrics(s, sel, params) if sel.sum() >= 100 else {},
               "temperature": {"die_c": _die_temperature(capture)}}
    sections = {k: limits[k] for k in ACCEPT_SECTIONS if k in limits}
    judged = analysis.judge(metrics, sections)
    judged.insert(0, _item("calibration.converged", cal["converged"]))
    unmeasured = {}
    if cal["converged"]:  # then every limited figure must have been measured: none passes unseen
        seen = {i["item"] for i in judged}
        for name in (f"{sec}.{key.rsplit('_', 1)[0]}" for sec, t in sections.items() for key in t):
            if name not in seen:
                seen.add(name)
                judged.append(_item(name, False))
                unmeasured[name] = (f"not measured: {int(sel.sum())} samples in the "
                                    "verification window")
    fit, why_not_scaled = None, {}
    if tilt_table and cal["converged"]:
        fit, metrics["scale"], scale_items, why_not_scaled = _scale(au, offsets)
        judged += scale_items
        judged += analysis.judge(metrics, {"scale": limits.get("scale", {})})
    if store:
        judged += _prove_store(au, capture, params, offsets, limits,
                               window_s=still.duration - runner.CAL_S)
    boot = capture.of_type("RIG_BOOT_INFO")[0]
    reasons = {"calibration.converged": why_not, **unmeasured, **why_not_scaled}
    failed = [i["item"] + (f" ({reasons[i['item']]})" if reasons.get(i["item"]) else "")
              for i in judged if not i["passed"]]
    verdict = (f"Unit {unit_id or au.unit_id} passes all {len(judged)} acceptance items."
               if not failed else
               f"Unit {unit_id or au.unit_id} FAILS acceptance: {', '.join(failed)}.")
    return {"unit_id": unit_id or au.unit_id, "rig": au.target.name,
            "seed": au.unit.seed if au.unit else None,
            "imu": au.unit.preset if au.unit else None, "fw_hash": f"{boot.fw_hash:#010x}",
            "dialect_hash": f"{boot.dialect_hash:#010x}", "limits": limits,
            "measured": metrics, "offsets": offsets,
            "scale": fit.as_dict() if fit else None, "items": judged,
            "passed": not failed, "verdict": verdict}


def _scale(au: AcceptUnit, offsets: dict) -> tuple:
    """Scale-calibrate on the tilt table, then verify on a second run of it: the fit, the
    `scale` metrics (fit residual, distance of the matrices from identity, the clock's from
    nominal, verified errors), the yes/no items `scale.calibrated` and `scale.verified`, and why
    each that failed did. A table not turned as prompted (a board's operator: no turn seen, a
    rest in another pose) fails the item of its run, not the check: a unit whose sensor does not
    see the turns cannot be told from one that was not turned."""
    metrics = dict.fromkeys(("fit_residual_mg", "acc_scale_dev", "acc_cross", "gyro_scale_dev",
                             "gyro_cross", "clock_dev_ppm", "verify_accel_mg",
                             "verify_tilt_deg"))
    try:
        fit = scale.calibrate(au.target, au.unit, offsets["gyro_residual"], au.fixture)
    except FixtureNotPerformed as e:  # nothing to verify
        return None, metrics, [_item("scale.calibrated", False)], {"scale.calibrated": str(e)}
    metrics.update(fit_residual_mg=fit.fit_residual_mg, **scale.bounds(fit))
    items = [_item("scale.calibrated", True)]
    try:
        check = scale.verify(au.target, au.unit, au.fixture)
    except FixtureNotPerformed as e:
        return fit, metrics, items + [_item("scale.verified", False)], {"scale.verified": str(e)}
    metrics.update(verify_accel_mg=check["verify_accel_mg"],
                   verify_tilt_deg=check["verify_tilt_deg"])
    return fit, metrics, items + [_item("scale.verified", True)], {}


def _not_converged_because(state: int | None) -> str | None:
    """Why the calibration did not converge, from its last RIG_CAL_STATUS state."""
    m = dialect.module()
    return {m.RIG_CAL_CONVERGED: None,
            m.RIG_CAL_FAILED_MOVED: "the unit moved while it calibrated",
            m.RIG_CAL_FAILED_NO_CONVERGENCE: "it reached its iteration limit"}.get(
        state, f"it had not ended {runner.CAL_S:g} s after it started")


def _check_calibration_answered(capture) -> None:
    """A unit that neither acknowledged the calibration command nor reported a calibration
    could not be tested (a calibration that did not end in its still window fails instead)."""
    m = dialect.module()
    acks = [a for a in capture.of_type("COMMAND_ACK")
            if a.command == m.MAV_CMD_PREFLIGHT_CALIBRATION]
    if not acks and not capture.of_type("RIG_CAL_STATUS"):
        raise RigError("the unit did not answer MAV_CMD_PREFLIGHT_CALIBRATION: no COMMAND_ACK "
                       "and no RIG_CAL_STATUS came in the session")


def _item(name: str, passed: bool) -> dict:
    """A yes/no acceptance item."""
    return {"item": name, "value": bool(passed), "limit": True, "bound": "eq",
            "passed": bool(passed), "margin": None}


def _die_temperature(capture) -> float | None:
    raw = capture.of_type("RAW_IMU")
    temps = [m.temperature for m in raw if getattr(m, "temperature", 0)]
    return float(np.mean(temps)) / 100.0 if temps else None


def _prove_store(au: AcceptUnit, stored: Capture, params: dict, offsets: dict | None,
                 limits: dict, window_s: float) -> list:
    """The unit saved its record (the storage command's final COMMAND_ACK came in the session
    that sent it); restarted with its EEPROM it must load the record and hold, re-measured
    over a still window as long as the first verification's (window_s: runner.VERIFY_S
    says why a shorter one fails good units). The emulator's every session is a power
    cycle; a board is rebooted, and only once the save is done."""
    m = dialect.module()
    saved = any(a.command == m.MAV_CMD_PREFLIGHT_STORAGE and a.result == m.MAV_RESULT_ACCEPTED
                for a in stored.of_type("COMMAND_ACK"))
    items = [_item("store.saved", saved)]
    if not saved:
        return items
    if not au.target.emulated:
        au.target.reboot()
    plan = Plan(runner.still_profile(runner.BOOT_S + window_s, au.fixture),
                [(int(runner.BOOT_S * INTERNAL_RATE_HZ) // 3, _request_params())])
    capture = au.target.execute(plan, au.unit)
    runner.check_boot(capture)
    boot = capture.of_type("RIG_BOOT_INFO")[0]
    loaded = boot.eeprom_state == 0
    items.append(_item("store.loaded", loaded))
    sel = verify_window(capture, runner.BOOT_S)
    if loaded and offsets is not None:
        measured = sel.sum() >= 100
        res = runner.residuals(capture, sel, runner.params_of(capture) or params,
                               offsets["gyro_residual"]) if measured else \
            {"residual_accel_mg": None, "residual_gyro_dps": None}
        judged = analysis.judge({"calibration": res},
                                {"calibration": limits.get("calibration", {})})
        if not measured:  # a record loaded but not re-measured is no pass
            judged = [_item(f"calibration.{name}", False) for name in res]
        for item in judged:
            item["item"] = "store." + item["item"].split(".", 1)[1]
            items.append(item)
    return items
