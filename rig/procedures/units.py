"""Calibrated emulated units: each calibrated once as one off the line would be (offsets, then
scale on the tilt table, kept in its EEPROM) and cached in build/sim/units per firmware build,
preset and seed."""

import fcntl
import json
import os
import shutil
import sys
import tempfile
import zlib
from contextlib import contextmanager
from pathlib import Path

from rig import RigError, paths
from rig.analysis.calibration import (
    calibration_metrics,
)
from rig.model import calibration_record
from rig.procedures import observed, scale
from rig.procedures.session import (
    BOOT_S,
    CAL_S,
    STORE_BEFORE_END_S,
    VERIFY_S,
    calibration_plan,
    check_boot,
)
from rig.targets.base import (
    Target,
    Unit,
)

UNITS = paths.BUILD / "sim" / "units"


def _unit_key(preset: str, seed: int) -> str:
    """What a cached unit depends on: the firmware build, the preset and seed, the calibration's
    windows, and the scale procedure (its fixture profile and the host code that fits it and
    measures the clock)."""
    fw = paths.FIRMWARE_HASH.read_text().strip() if paths.FIRMWARE_HASH.exists() else "dev"
    procedure = zlib.crc32(Path(scale.__file__).read_bytes()
                           + (paths.PROFILES / f"{scale.FIXTURE}.toml").read_bytes()
                           + f"{CAL_S} {VERIFY_S} probes {STORE_BEFORE_END_S}".encode())
    return f"{fw}-{procedure:08x}-{Path(preset).stem}-{seed}"


def calibrated_unit(target: Target, preset: str, seed: int) -> tuple[Unit, dict]:
    """An emulated unit of this preset and seed that went through calibration as one off the
    line would: offsets on the still fixture, then scale on the tilt table (rig.procedures.scale),
    both kept in its EEPROM; with what that calibration measured. Cached per firmware build: an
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
        return calibration_record.disagreement(calibration_record.calibration(eeprom),
                                               cal["offsets"], cal["scale"])
    except RigError as e:
        return f"EEPROM image: {e}"
    except (OSError, ValueError, KeyError, TypeError) as e:
        return f"its record {record.name} is unreadable: {e}"


def _calibrate_unit(target: Target, preset: str, seed: int, eeprom: Path, record: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="rig-unit-", dir=UNITS) as tmp:
        work = Path(tmp) / "eeprom.bin"
        observe = observed.instrument(target)
        capture = target.execute(calibration_plan(thin=bool(observe)), Unit(preset, seed, work),
                                 **observe)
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
