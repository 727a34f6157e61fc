"""`rig accept`: the calibration acceptance check of one unit, for the production line.

The unit sits on the still fixture: it is calibrated, then verified over a further still
window — residual bias per axis re-measured after calibration, noise density per axis against
the datasheet, die temperature — each item against fixtures/limits.toml with its margin. With
`store`, the calibration is saved to EEPROM and proven: the unit is power-cycled, must report
the record loaded, and its residuals are measured again.

On the tilt table (a fixture that turns, e.g. `six-position`) the offsets are calibrated at the
table's starting pose, then the table's static orientations and known turns give the scale
calibration (rig.procedures.scale), and the fixture is run once more to verify it: accel and tilt
error per orientation. Every session is a power cycle, so a tilt-table check keeps the calibration
in EEPROM from the offsets on.

The procedure is the same on the emulator and on a board; only the target differs. A board
(rig.targets.board.SerialTarget in physical mode) is accepted with its own sensor: the operator puts
it on the still fixture when prompted, the commands go out at the plan's sample counts of the
firmware's own clock, and `store` reboots it (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) where the
emulator is power-cycled. On the tilt table the operator is walked through every orientation
and turn (rig.targets.physical.fixture_steps: "turn the table about its x hinge by 90° ..., until
the board's +y axis points up", the base's 90° turn about the vertical), every session starts from
a reboot, the RIG_CAL_SETs go out at a rest, each awaited by its echo, and the sample clock is
measured against the host's clock instead of the table's duration
(rig.procedures.scale.measure_clock), which a person sets. A table not turned as prompted (no turn
seen, a rest in another pose) fails `scale.calibrated` (or `scale.verified`, in the verification's
run) with the reason.
"""

import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rig import FixtureNotPerformed, RigError
from rig.analysis.calibration import calibration_metrics, residuals
from rig.analysis.noise_density import noise_metrics
from rig.limits import judge, load_limits
from rig.mavlink import dialect
from rig.mavlink.messages import (
    FIRMWARE_COMPONENT,
    FIRMWARE_SYSTEM,
    calibrate_command,
    param_set,
    store_command,
)
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.procedures import observed, scale
from rig.procedures.session import (
    BOOT_S,
    CAL_S,
    THIN_AT_S,
    VERIFY_S,
    check_boot,
    kept_still,
    still_profile,
    with_still_lead,
)
from rig.targets import open_target
from rig.targets.base import Capture, Plan, Unit, params_of, samples_of
from rig.targets.labgrid import cli_options
from rig.targets.physical import fixture_steps

ACCEPT_SECTIONS = ("calibration", "noise", "temperature")
ACCEPT_STILL_S = CAL_S + VERIFY_S
"""Time on the still fixture (after boot): the calibration, then the verification window; a
shorter still fixture is kept still at its end for that long."""
ACCEPT_RATE_HZ = 1000
"""The firmware's default sample rate, which the plan's windows (the calibration's CAL_S
counted in samples) and the limits are made for."""




def acceptance_plan(fixture: motion.Profile, store: bool, thin: bool = False) -> Plan:
    """Calibrate on the fixture, then keep still for the verification window. thin (probes read
    every sample, nothing stored): the records thinned as in service."""
    cal_at = int(BOOT_S * INTERNAL_RATE_HZ)
    messages = [(cal_at // 3, _request_params()), (cal_at, calibrate_command())]
    if thin:
        messages.insert(1, (int(THIN_AT_S * INTERNAL_RATE_HZ),
                            param_set("TLM_DIV", observed.SERVICE_TLM_DIV)))
    if store:
        messages.append((int((BOOT_S + CAL_S) * INTERNAL_RATE_HZ),
                         store_command()))
    return Plan(with_still_lead(fixture, BOOT_S), messages)


def _request_params():
    m = dialect.module()
    return m.MAVLink_param_request_list_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT)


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
    whose own sensor the operator puts on the still fixture (rig.targets.physical)."""
    fixture = motion.load(getattr(args, "fixture", None) or "still")
    if args.rig != "sim":
        _check_board_fixture(fixture)
        # physical mode: the firmware reads its own MPU6050; injected counts would say
        # nothing of it
        with open_target(args.rig, baud=args.baud, firmware=args.firmware,
                         mode="physical", **cli_options(args)) as target:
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
    if has_turns(fixture):
        try:
            fixture_steps(fixture)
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


def has_turns(fixture: motion.Profile) -> bool:
    """Is the fixture the tilt table (it rotates the unit), so that scale can be calibrated?"""
    return any(seg.kind == "rotate" for seg in fixture.segments)


def accept(candidate: AcceptUnit, *, unit_id: str | None = None, store: bool = False,
           limits: dict | None = None) -> dict:
    """Run the acceptance check; the record says pass or fail per item and overall."""
    limits = limits or load_limits()
    tilt_table = has_turns(candidate.fixture)
    still = still_profile(ACCEPT_STILL_S, candidate.fixture) if tilt_table \
        else kept_still(candidate.fixture, ACCEPT_STILL_S)
    stores = store or tilt_table
    # a session that stores keeps a record per sample: the record holds every parameter
    observe = {} if stores else observed.instrument(candidate.target)
    capture = candidate.target.execute(acceptance_plan(still, stores, thin=bool(observe)),
                                       candidate.unit, **observe)
    check_boot(capture)
    _check_calibration_answered(capture)
    params = params_of(capture)
    verify_from = BOOT_S + CAL_S
    cal = calibration_metrics(capture, verify_from)
    offsets = cal.pop("offsets", None)
    why_not = _not_converged_because(cal.pop("state", None))
    sel = verify_window(capture, verify_from)
    s = samples_of(capture)
    metrics = {"calibration": cal,
               "noise": noise_metrics(s, sel, params) if sel.sum() >= 100 else {},
               "temperature": {"die_c": _die_temperature(capture)}}
    sections = {k: limits[k] for k in ACCEPT_SECTIONS if k in limits}
    judged = judge(metrics, sections)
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
        fit, metrics["scale"], scale_items, why_not_scaled = _scale(candidate, offsets)
        judged += scale_items
        judged += judge(metrics, {"scale": limits.get("scale", {})})
    if store:
        judged += _prove_store(candidate, capture, params, offsets, limits,
                               window_s=still.duration - CAL_S)
    boot = capture.of_type("RIG_BOOT_INFO")[0]
    reasons = {"calibration.converged": why_not, **unmeasured, **why_not_scaled}
    failed = [i["item"] + (f" ({reasons[i['item']]})" if reasons.get(i["item"]) else "")
              for i in judged if not i["passed"]]
    verdict = (f"Unit {unit_id or candidate.unit_id} passes all {len(judged)} acceptance items."
               if not failed else
               f"Unit {unit_id or candidate.unit_id} FAILS acceptance: {', '.join(failed)}.")
    return {"unit_id": unit_id or candidate.unit_id, "rig": candidate.target.name,
            "seed": candidate.unit.seed if candidate.unit else None,
            "imu": candidate.unit.preset if candidate.unit else None,
            "fw_hash": f"{boot.fw_hash:#010x}",
            "dialect_hash": f"{boot.dialect_hash:#010x}", "limits": limits,
            "measured": metrics, "offsets": offsets,
            "scale": fit.as_dict() if fit else None, "items": judged,
            "passed": not failed, "verdict": verdict}


def _scale(candidate: AcceptUnit, offsets: dict) -> tuple:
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
        fit = scale.calibrate(candidate.target, candidate.unit, offsets["gyro_residual"],
                              candidate.fixture)
    except FixtureNotPerformed as e:  # nothing to verify
        return None, metrics, [_item("scale.calibrated", False)], {"scale.calibrated": str(e)}
    metrics.update(fit_residual_mg=fit.fit_residual_mg, **scale.deviations(fit))
    items = [_item("scale.calibrated", True)]
    try:
        check = scale.verify(candidate.target, candidate.unit, candidate.fixture)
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
        state, f"it had not ended {CAL_S:g} s after it started")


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


def _prove_store(candidate: AcceptUnit, stored: Capture, params: dict, offsets: dict | None,
                 limits: dict, window_s: float) -> list:
    """The unit saved its record (the storage command's final COMMAND_ACK came in the session
    that sent it); restarted with its EEPROM it must load the record and hold, re-measured
    over a still window as long as the first verification's (window_s: VERIFY_S
    says why a shorter one fails good units). The emulator's every session is a power
    cycle; a board is rebooted, and only once the save is done."""
    m = dialect.module()
    saved = any(a.command == m.MAV_CMD_PREFLIGHT_STORAGE and a.result == m.MAV_RESULT_ACCEPTED
                for a in stored.of_type("COMMAND_ACK"))
    items = [_item("store.saved", saved)]
    if not saved:
        return items
    if not candidate.target.emulated:
        candidate.target.reboot()
    plan = Plan(still_profile(BOOT_S + window_s, candidate.fixture),
                [(int(BOOT_S * INTERNAL_RATE_HZ) // 3, _request_params())])
    capture = candidate.target.execute(plan, candidate.unit)
    check_boot(capture)
    boot = capture.of_type("RIG_BOOT_INFO")[0]
    loaded = boot.eeprom_state == 0
    items.append(_item("store.loaded", loaded))
    sel = verify_window(capture, BOOT_S)
    if loaded and offsets is not None:
        measured = sel.sum() >= 100
        res = residuals(capture, sel, params_of(capture) or params,
                               offsets["gyro_residual"]) if measured else \
            {"residual_accel_mg": None, "residual_gyro_dps": None}
        judged = judge({"calibration": res},
                                {"calibration": limits.get("calibration", {})})
        if not measured:  # a record loaded but not re-measured is no pass
            judged = [_item(f"calibration.{name}", False) for name in res]
        for item in judged:
            item["item"] = "store." + item["item"].split(".", 1)[1]
            items.append(item)
    return items
