"""One session on a target: the timing every session follows (boot, parameters, calibration
windows), the profiles it runs, and the checks that the firmware came up as asked."""


import numpy as np

from rig import FixtureNotPerformed, RigError
from rig.mavlink import dialect
from rig.mavlink.messages import calibrate_command, param_set, store_command
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.sim import faults
from rig.targets.base import CYCLES_PER_SAMPLE, Capture, Plan, Target, Unit

BOOT_S = 0.3  # firmware boot and sensor bring-up before the host talks to it
CAL_S = 5.0  # still time given to calibration (the default procedure needs at most 3 s of data)
VERIFY_S = 15.0  # still time after calibration over which residuals are re-measured. The
# calibration's own mean scatters ~0.17 mg per axis (3 s at 400 ug/rtHz) against the 0.5 mg
# limit, and the window's mean adds 0.4/sqrt(2T) mg: 0.07 mg at 15 s (0.13 mg at 5 s would fail
# good units); a longer window gains little, as the bias's instability then outweighs it.
PARAM_AT_S = 0.35  # the first PARAM_SET: the firmware is up and sampling by then
PARAM_SPACING_S = 0.25  # between PARAM_SETs: a core parameter restarts the core, and its RX
# ring holds about one frame meanwhile
BENCH_VERIFY_S = 5.0  # a board's injected calibration re-measured over this (15 s is the
# emulator's; a bench run already waits ~10 s for the calibration at 500 Hz)
FILTERS = {"none": 0, "kalman": 1, "noise": 2, "sma": 3}
RATES = (100, 200, 250, 500, 1000)
SERVICE_TLM_DIV = 255  # a record every 255 samples: the firmware's load in service
DEFAULT_TLM_DIV = 1  # the firmware's own (firmware/config.c): a record per sample
THIN_AT_S = 0.2  # a session that thins the records sets TLM_DIV here: up, not yet calibrating
STORE_BEFORE_END_S = 1.0  # a thinned session stores this long before its end: the save takes
# ~0.7 s


def still_profile(seconds: float, template: motion.Profile | None = None) -> motion.Profile:
    """A still fixture for `seconds`, at the template's attitude (flat by default)."""
    data = {"name": "still-fixture", "segments": [{"type": "still", "duration": seconds}]}
    if template is not None:
        roll, pitch, yaw = np.degrees(motion.euler_from_quat(template.attitude))
        data["attitude"] = {"roll": float(roll), "pitch": float(pitch), "yaw": float(yaw)}
    return motion.from_dict(data, source="<still fixture>")


def with_still_lead(profile: motion.Profile, seconds: float) -> motion.Profile:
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
    session errors and fault reports become the run's error (rig.sim.faults.run_error) instead."""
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
        if text.severity <= dialect.module().MAV_SEVERITY_ERROR:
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
                     cal_s: float = CAL_S, thin: bool = False) -> Plan:
    """Calibrate offsets on the still fixture, keep still extra_still_s, store the result.
    thin (probes read every sample): the records thinned as in service, and TLM_DIV set back
    to the firmware's default just before the store, moved to the session's end, so that the
    record keeps a record per sample for the unit's later sessions on the link."""
    profile = still_profile(BOOT_S + cal_s + extra_still_s)
    messages = [(int(BOOT_S * INTERNAL_RATE_HZ), calibrate_command())]
    if thin:
        messages.insert(0, (int(THIN_AT_S * INTERNAL_RATE_HZ),
                            param_set("TLM_DIV", SERVICE_TLM_DIV)))
    if store and thin:
        at = int((profile.duration - STORE_BEFORE_END_S) * INTERNAL_RATE_HZ)
        messages += [(at, param_set("TLM_DIV", DEFAULT_TLM_DIV)), (at, store_command())]
    elif store:
        messages.append((int((BOOT_S + cal_s) * INTERNAL_RATE_HZ), store_command()))
    return Plan(profile, messages)


def fresh_session(target: Target, plan: Plan, unit: Unit, **kwargs) -> Capture:
    """One session from the unit's EEPROM, the target rebooted first (the emulator's sessions
    are power cycles anyway), so that nothing an earlier session set (parameters, a
    calibration not stored) stays into this one."""
    target.reboot()
    return target.execute(plan, unit, **kwargs)
