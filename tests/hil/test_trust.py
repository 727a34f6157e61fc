"""A run that went wrong never passes: a cached unit that does not verify, a link that goes
silent, a profile too short to measure."""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from rig import RigError, paths
from rig.mavlink import tlog
from rig.mavlink.link import Parser
from rig.mavlink.tlog import EMULATED_EPOCH_US
from rig.model import motion
from rig.procedures import units
from rig.procedures.run import RunOptions, run_profile
from rig.procedures.session import BOOT_S, CAL_S, check_boot, still_profile
from rig.procedures.units import _unit_key, calibrated_unit
from rig.targets.base import Capture
from rig.targets.sim import SimTarget

pytestmark = pytest.mark.sim_only

SEED = 4242  # a unit of its own


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """The unit's cache entry, copied into a cache of this test's own: the tests break it,
    and tests on other workers must not see that."""
    eeprom = calibrated_unit(SimTarget(), "typical", SEED)[0].eeprom
    record = eeprom.with_suffix(".json")
    monkeypatch.setattr(units, "UNITS", tmp_path / "units")
    units.UNITS.mkdir()
    shutil.copy(eeprom, units.UNITS / eeprom.name)
    shutil.copy(record, units.UNITS / record.name)


def _entry(seed: int):
    stem = units.UNITS / _unit_key("typical", seed)
    return stem.with_suffix(".eeprom"), stem.with_suffix(".json")


def _still(seconds: float = 3.0):
    return RunOptions(still_profile(seconds), seed=SEED)


def flip_a_bit(path):
    image = bytearray(path.read_bytes())
    image[40] ^= 0x04  # inside the record's parameters
    path.write_bytes(image)


def erase(path):
    path.write_bytes(b"\xff" * len(path.read_bytes()))


def empty(path):
    path.write_bytes(b"")


@pytest.mark.parametrize("damage", [flip_a_bit, erase, empty])
def test_a_cached_unit_that_does_not_verify_is_calibrated_again_and_said(damage, capfd,
                                                                        own_cache):
    target = SimTarget()
    calibrated_unit(target, "typical", SEED)
    eeprom, record = _entry(SEED)
    good = eeprom.read_bytes()
    damage(eeprom)
    result = run_profile(target, _still())
    assert "did not verify (EEPROM image: " in capfd.readouterr().err
    assert result.error is None
    cal = result.metrics["calibration"]
    assert cal["converged"] and cal["loaded"] and cal["eeprom_state"] == "loaded"
    assert eeprom.read_bytes() == good  # the same unit, calibrated the same again
    # the calibrated unit reads level: uncalibrated, this one reads ~24° off
    assert result.metrics["angle"]["tilt_err_still_deg"] < 0.1


def test_a_unit_record_cut_short_is_calibrated_again(capfd, own_cache):
    target = SimTarget()
    calibrated_unit(target, "typical", SEED)
    _, record = _entry(SEED)
    record.write_text(record.read_text()[:40])  # killed during the write
    _, cal = calibrated_unit(target, "typical", SEED)
    assert "is unreadable" in capfd.readouterr().err
    assert cal["converged"] and json.loads(record.read_text()) == cal


def test_a_record_that_disagrees_with_its_eeprom_is_calibrated_again(capfd, own_cache):
    target = SimTarget()
    calibrated_unit(target, "typical", SEED)
    _, record = _entry(SEED)
    cal = json.loads(record.read_text())
    cal["offsets"]["gyro_offset"][0] += 1  # an EEPROM of another unit, or of another run
    record.write_text(json.dumps(cal))
    calibrated_unit(target, "typical", SEED)
    assert "its gyro_offset is" in capfd.readouterr().err


def test_a_run_reports_the_calibration_the_firmware_loaded_at_this_boot():
    """Residuals are re-measured in the run, never copied from the calibration's."""
    target = SimTarget()
    _, cached = calibrated_unit(target, "typical", SEED)
    result = run_profile(target, _still(3.0))
    cal = result.metrics["calibration"]
    assert cal["loaded"] and cal["converged"]
    assert cal["residual_accel_mg"] != cached["residual_accel_mg"]
    assert max(map(abs, cal["residual_accel_mg"])) < 0.5


def test_two_runs_on_a_new_unit_calibrate_it_once(tmp_path, monkeypatch):
    counted = SimTarget()
    sessions = []
    execute = counted.execute

    def counting(plan, unit, **kw):
        sessions.append(unit.seed)
        return execute(plan, unit, **kw)
    counted.execute = counting
    monkeypatch.setattr(units, "UNITS", tmp_path / "solo")
    calibrated_unit(counted, "typical", 77)
    one_calibration, sessions[:] = len(sessions), []
    monkeypatch.setattr(units, "UNITS", tmp_path / "shared")
    results = []
    threads = [threading.Thread(target=lambda: results.append(
        calibrated_unit(counted, "typical", 77)[1])) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2 and results[0] == results[1]
    assert len(sessions) == one_calibration


def test_a_link_that_goes_silent_fails_the_run_saying_when():
    result = run_profile(SimTarget(), RunOptions(
        still_profile(3.0), calibrate=False, faults=["drop-bytes@0.5:1"]))
    assert result.error and "the link went silent 0.49" in result.error
    samples = result.metrics["samples"]
    assert samples["received"] < 600 and samples["lost"] == samples["due"] - samples["received"]


def test_a_link_silent_from_the_start_says_so():
    result = run_profile(SimTarget(), RunOptions(
        still_profile(1.0), calibrate=False, faults=["drop-bytes@0:1"]))
    assert result.error and "the link is silent" in result.error
    assert result.metrics["samples"]["received"] == 0


def test_a_link_silent_from_boot_says_so_not_flash_it():
    with pytest.raises(RigError, match="the link is silent: no MAVLink frame arrived"):
        check_boot(Capture(
            messages=[], truth=None, sample_stim=None, link={"frames": 0, "bytes_received": 3},
            events=None, sim_s=1.0, wall_s=1.0))


def test_a_profile_too_short_to_measure_is_no_pass():
    profile = motion.from_dict({"name": "blink", "segments": [
        {"type": "still", "duration": 1e-9}]})
    result = run_profile(SimTarget(), RunOptions(profile, calibrate=False))
    assert result.error and "nothing was measured" in result.error


def test_records_thinned_by_tlm_div_are_counted_against_those_due():
    result = run_profile(SimTarget(), RunOptions(
        still_profile(3.0), calibrate=False, params={"TLM_DIV": 50}, instrument="uart"))
    samples = result.metrics["samples"]
    assert result.error is None
    assert samples["record_every"] == 50 and samples["due"] == samples["sent"] // 50
    assert samples["lost"] == 0 and samples["received"] >= samples["due"]


@pytest.mark.parametrize("sig, says", [(signal.SIGTERM, "terminated"),
                                       (signal.SIGINT, "interrupted")])
def test_a_stopped_run_cleans_up_keeps_its_log_and_no_stale_result(tmp_path, sig, says):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    old, tlog = tmp_path / "m.json", tmp_path / "r.tlog"
    old.write_text('{"an": "earlier run"}\n')
    proc = subprocess.Popen(
        [sys.executable, "-m", "rig", "run", "rail", "--no-calibrate", "--json", str(old),
         "--tlog", str(tlog)], stderr=subprocess.PIPE, text=True,
        env={**os.environ, "TMPDIR": str(tmp), "PYTHONPATH": str(paths.ROOT)})
    try:
        deadline = time.monotonic() + 120  # a bound for a hung run, not a rate
        while not (tlog.exists() and tlog.stat().st_size > 20_000):  # the run is under way
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 2 and f"rig: {says}" in err, err
    assert not old.exists() and "an earlier run's) removed" in err
    assert list(tmp.iterdir()) == []  # no rig-run-*, rig-sim-* left behind
    assert len(Parser().feed(_frames(tlog))) > 100


def _frames(path) -> bytes:
    """The raw frames of a .tlog, back to back."""
    return b"".join(frame for _, frame in tlog.records(path.read_bytes()))


def _stamps(path) -> list[tuple[str, float]]:
    from pymavlink import mavutil
    log = mavutil.mavlink_connection(str(path))
    out = []
    while (m := log.recv_match()) is not None:  # seconds of simulated time
        out.append((m.get_type(), m._timestamp - EMULATED_EPOCH_US / 1e6))
    return out


@pytest.mark.parametrize("fault", ["wdt-reset@1.0", "int-stop@1.0"])
def test_tlog_time_is_the_emulators_simulated_time(tmp_path, fault):
    """Monotonic through a reset (the sample index starts again) and after a sensor fault
    (no more samples to take the time from), and true: heartbeats a second apart."""
    tlog = tmp_path / "r.tlog"
    run_profile(SimTarget(), RunOptions(
        still_profile(3.0), calibrate=False, faults=[fault], tlog=tlog))
    stamps = _stamps(tlog)
    times = [t for _, t in stamps]
    assert times == sorted(times) and len(stamps) > 1000
    beats = [t for name, t in stamps if name == "HEARTBEAT"]
    late = [b for b in beats if b > 1.0 + BOOT_S + 0.1]
    assert len(late) >= 2 and all(0.9 < d < 1.1 for d in np.diff(late))
    assert times[-1] >= 3.0 + BOOT_S - 0.1  # the log ends when the run did


class _LinkCutAt(SimTarget):
    """The emulated Uno whose link goes silent at a stimulus sample (a real drop-bytes fault)."""

    def __init__(self, sample: int, tmp_path):
        # our image under another name: its sessions read the samples through the link the
        # fault cuts, as a board's are (probes of our firmware would not lose them)
        elf = tmp_path / "ins.elf"
        shutil.copy(paths.FIRMWARE_ELF, elf)
        super().__init__(elf)
        self.sample = sample

    def execute(self, plan, unit, **kw):
        from rig.sim import faults
        plan.faults.append((self.sample, faults.KINDS["drop-bytes"].id, 1.0))
        return super().execute(plan, unit, **kw)


def test_accept_never_passes_a_unit_whose_verification_was_not_measured(tmp_path):
    from rig.model import motion
    from rig.procedures import accept
    from rig.targets.base import Unit
    verify_from = int((BOOT_S + CAL_S) * 1000)
    record = accept.accept(accept.AcceptUnit(
        _LinkCutAt(verify_from + 50, tmp_path), Unit("typical", 3, eeprom=tmp_path / "e.bin"),
        motion.load("still"), "cut"))
    assert not record["passed"]
    assert "calibration.residual_accel_mg (not measured: " in record["verdict"]
    assert "noise." in record["verdict"]
