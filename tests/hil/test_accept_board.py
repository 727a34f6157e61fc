"""`rig accept --rig serial:PORT` for real, against the emulated Uno on a pty: the firmware
calibrates its own (emulated) MPU6050 streaming the still fixture (or the tilt table), and a
person at a terminal answers the prompts (played by the test through a pty, as in
test_bench_physical.py). The check's procedure is the emulator's; here the board's side of it
is proven: the prompts, the commands at the firmware's sample counts, the reboots, the sample
clock against the host's, and the exit statuses."""

import json
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from terminal import at_a_terminal
from test_bench_physical import ScriptedOperator, uno_on_a_fixture

from rig import paths
from rig.mavlink import dialect
from rig.mavlink.messages import param_set, store_command
from rig.model import imu, motion
from rig.procedures import accept, scale
from rig.targets.board import SerialTarget

pytestmark = pytest.mark.sim_only
DATA = Path(__file__).parent / "data"
READY = "rig: put the unit on the still fixture and let go; then press Enter"


def _accept_at_a_terminal(url: str, *args: str, answer: bytes = b"\n", after_ready=None,
                          timeout: float = 60.0) -> tuple[str, int]:
    """`rig accept --rig serial:URL ARGS` at a terminal: whenever it says "press Enter" the
    person types `answer`; after_ready() is called once the first prompt is answered."""
    def answered(k):
        if k == 0 and after_ready is not None:
            after_ready()
    return at_a_terminal([sys.executable, "-m", "rig", "accept", "--rig", f"serial:{url}", *args],
                         lambda k, asked: answer, answered, timeout)


def test_a_board_on_the_still_fixture_passes_and_writes_its_record(tmp_path):
    out = tmp_path / "record.json"
    with uno_on_a_fixture("still", tmp_path, calibrated=False) as (url, _):
        shown, status = _accept_at_a_terminal(url, "--unit-id", "uno-7", "--json", str(out))
    assert status == 0, shown
    assert READY in shown and "rig: keep the unit still: done" in shown
    assert "Unit uno-7 passes all" in shown
    record = json.loads(out.read_text())
    assert record["rig"] == f"serial:{url}" and record["passed"]
    assert record["seed"] is None and record["imu"] is None  # a board, not an emulated unit
    names = [i["item"] for i in record["items"]]
    assert {"calibration.converged", "calibration.iterations", "calibration.still_s",
            "calibration.residual_accel_mg", "calibration.residual_gyro_dps",
            "noise.accel_density_ug_rthz", "noise.gyro_density_mdps_rthz",
            "temperature.die_c"} <= set(names)
    assert all(i["passed"] for i in record["items"])
    cal = record["measured"]["calibration"]
    # the firmware calibrated its own sensor: a fresh unit's offsets moved off zero
    assert cal["converged"] and cal["still_s"] <= 3.0
    assert any(record["offsets"]["gyro_offset"]) and len(record["offsets"]["acc_offset"]) == 3
    assert max(abs(v) for v in cal["residual_accel_mg"]) < 0.5
    assert max(abs(v) for v in cal["residual_gyro_dps"]) < 0.02


def test_a_board_calibrated_before_passes_again(tmp_path):
    # its stillness detector sees the rest during the calibration, and the core restarts when
    # the calibration ends: no move, although the detector starts over
    with uno_on_a_fixture("still", tmp_path, calibrated=True) as (url, _):
        shown, status = _accept_at_a_terminal(url)
    assert status == 0, shown
    assert "passes all" in shown


def test_store_saves_reboots_the_board_and_remeasures(tmp_path):
    with uno_on_a_fixture("still", tmp_path, calibrated=False) as (url, fixture):
        operator = ScriptedOperator(fixture)
        with SerialTarget(url, mode="physical", prompt=operator) as board:
            first_boot = board.boot
            record = accept.accept(accept.AcceptUnit(board, None, motion.load("still"), "uno"),
                                   store=True)
            rebooted = board.boot
    assert record["passed"], record["verdict"]
    items = {i["item"]: i for i in record["items"]}
    assert items["store.saved"]["passed"] and items["store.loaded"]["passed"]
    assert items["store.residual_accel_mg"]["passed"] and items["store.residual_gyro_dps"]["passed"]
    # a real reboot of the firmware (the watchdog), not a new emulator: one boot more, and
    # the record it now loads from its EEPROM, which it had none of before
    assert first_boot.eeprom_state == 1 and rebooted.eeprom_state == 0
    assert rebooted.boot_count == first_boot.boot_count + 1 and rebooted.reset_cause & 8
    # the operator was asked for the still fixture again before the re-measurement
    assert [s.kind for s in operator.steps] == ["ready", "still", "ready", "still"]


def test_a_board_moved_during_calibration_fails_naming_the_item(tmp_path, monkeypatch):
    # the emulated fixture is bumped 5 cm along x 1.5 s after the operator let go: while the
    # firmware calibrates (from 0.3 s, about 3 s of still data)
    with uno_on_a_fixture(str(DATA / "bumped.toml"), tmp_path, calibrated=False) as (url, fix):
        shown, status = _accept_at_a_terminal(
            url, after_ready=lambda: threading.Timer(1.5, fix.perform_next_move).start())
    assert status == 1, shown
    assert fix.started == [2.0]  # the bump happened
    assert ("FAILS acceptance: calibration.converged (the unit moved while it calibrated)."
            in " ".join(shown.split())), shown


def test_a_board_moved_after_calibration_cannot_be_tested(tmp_path):
    # bumped in the verification window (from 5.3 s): the residuals and noise would be the
    # operator's, not the unit's
    with uno_on_a_fixture(str(DATA / "bumped.toml"), tmp_path, calibrated=False) as (url, fix):
        shown, status = _accept_at_a_terminal(
            url, after_ready=lambda: threading.Timer(7.0, fix.perform_next_move).start())
    assert status == 2, shown
    assert re.search(r"rig: the unit moved during 'keep the unit still', [0-9.]+ s into it; "
                     r"run it again with hands off the fixture", shown), shown
    assert "Traceback" not in shown


def test_ctrl_c_at_the_prompt_is_could_not_test_in_one_sentence(tmp_path):
    out = tmp_path / "record.json"
    with uno_on_a_fixture("still", tmp_path, calibrated=False) as (url, _):
        shown, status = _accept_at_a_terminal(url, "--json", str(out), answer=b"\x03")
    assert status == 2, shown
    assert ("rig: the check was interrupted: the unit is not judged and no record was written"
            in shown), shown
    assert "Traceback" not in shown and not out.exists()


def test_a_board_running_another_build_cannot_be_tested(tmp_path):
    elf = tmp_path / "ins.elf"  # this build's image, said to be another build
    elf.write_bytes(paths.FIRMWARE_ELF.read_bytes())
    elf.with_suffix(".hash").write_text("0x12345678\n")
    with uno_on_a_fixture("still", tmp_path, calibrated=False) as (url, _):
        shown, status = _accept_at_a_terminal(url, "--firmware", str(elf))
    assert status == 2, shown
    assert "this build is 0x12345678; flash it with --rig-flash or `rig flash`" in shown
    assert READY not in shown  # nobody was asked to do anything


def _rig(*args: str):
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True,
                          timeout=60, cwd=paths.ROOT)


def _one_sentence(stderr: str) -> str:
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    return stderr.strip()


def test_a_board_that_is_not_there_cannot_be_tested_in_one_sentence(tmp_path):
    out = tmp_path / "record.json"
    port = tmp_path / "ttyACM0"
    proc = _rig("accept", "--rig", f"serial:{port}", "--json", str(out))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert _one_sentence(proc.stderr) == (f"rig: serial port {port} does not exist: is the board "
                                          "plugged in? `rig ports` lists the serial ports")
    assert not out.exists()


def test_a_port_where_nothing_answers_cannot_be_tested_in_one_sentence():
    master, slave = os.openpty()  # a serial line with nobody on it
    try:
        proc = _rig("accept", "--rig", f"serial:{os.ttyname(slave)}")
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "waiting for HEARTBEAT or RIG_BOOT_INFO" in _one_sentence(proc.stderr)


def test_a_fixture_a_board_cannot_be_accepted_on_is_refused_before_the_port_is_opened(
        tmp_path):
    proc = _rig("accept", "--rig", f"serial:{tmp_path / 'ttyACM0'}", "--fixture", "rail")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert _one_sentence(proc.stderr) == (
        "rig: rig accept --fixture rail on a board: the fixture moves the unit, and a board is "
        "accepted at rest on the still fixture (the default) or turned on the tilt table "
        "(six-position)")


TABLE_READY = "put the unit on the tilt table flat, the board's +z axis up, and let go"
FIRST_TURN = ("turn the table about its x hinge by 90° in about 1.5 s, until the board's +y axis "
              "points up")


def _on_the_tilt_table(url: str, fixture, *args: str, turn: bool = True,
                       timeout: float = 300.0) -> tuple[str, int]:
    """`rig accept --rig serial:URL --fixture six-position ARGS` at a terminal, the person
    putting the unit back on the table flat when asked (the emulated fixture starts its
    profile over) and turning the table when asked (unless not `turn`: Enter alone)."""
    def answer(k, asked):
        if TABLE_READY in asked:
            fixture.back_to_start()
        elif "turn the table" in asked and turn:
            fixture.perform_next_move()
        return b"\n"
    return at_a_terminal([sys.executable, "-m", "rig", "accept", "--rig", f"serial:{url}",
                          "--fixture", "six-position", *args], answer, timeout=timeout)


TABLE_UNIT = 3  # a chip whose clock is 2,152 ppm fast


def test_a_board_turned_through_the_tilt_table_passes_with_its_scale_and_clock_stored(
        tmp_path, record_property):
    # the whole procedure, as on the emulator: offsets on the still fixture, the table's run
    # (a reboot before every session), the fit, RIG_CAL_SET at a rest, the table again to
    # verify, then --store's reboot and re-measurement: about 155 s in real time
    out = tmp_path / "record.json"
    with uno_on_a_fixture("six-position", tmp_path, seed=TABLE_UNIT, calibrated=False,
                          preset=str(DATA / "steady.toml")) as (url, fix):
        shown, status = _on_the_tilt_table(url, fix, "--unit-id", "uno-6", "--store",
                                           "--json", str(out))
    assert status == 0, shown
    assert "Unit uno-6 passes all" in shown
    told = " ".join(shown.split())
    for prompt in (TABLE_READY, FIRST_TURN,
                   "until the board's -z axis points up", "until the board's -y axis points up",
                   "until the board's +x axis points up",
                   "turn the table about its y hinge by 180° in about 3 s (the board's -z axis "
                   "up halfway), until the board's -x axis points up",
                   "turn the table's base on the bench 90° counterclockwise (seen from above) to "
                   "its square stop in about 1.5 s, the board's +z axis still up"):
        assert prompt in told, prompt
    assert told.count(FIRST_TURN) == 2  # the calibration's run and the verification's
    assert len(fix.started) == 16
    record = json.loads(out.read_text())
    assert record["passed"] and record["seed"] is None
    items = {i["item"]: i for i in record["items"]}
    assert {"calibration.converged", "scale.calibrated", "scale.verified",
            "scale.fit_residual_mg", "scale.acc_scale_dev", "scale.acc_cross",
            "scale.gyro_scale_dev", "scale.gyro_cross",
            "scale.verify_accel_mg", "scale.verify_tilt_deg", "store.saved", "store.loaded",
            "store.residual_accel_mg", "store.residual_gyro_dps"} <= set(items)
    assert all(i["passed"] for i in record["items"])
    assert any(record["offsets"]["gyro_offset"]) and len(record["offsets"]["acc_offset"]) == 3
    fit = record["scale"]
    assert len(fit["acc_matrix"]) == 9 and fit["gyro_axes"] == [0, 1, 2]
    # the chip's clock (the harness runs that much faster than real time) against the host's:
    # the least-delayed record of every second over the table's ~54 s
    true_ppm = imu.Sensor(str(DATA / "steady.toml"), TABLE_UNIT).chip.clock_ppm
    for name, value in (("clock_ppm_true", true_ppm), ("clock_ppm", fit["clock_ppm"]),
                        ("clock_uncertainty_ppm", fit["clock"]["uncertainty_ppm"]),
                        ("fit_residual_mg_max", max(fit["fit_residual_mg"])),
                        ("verify_accel_mg_max", max(record["measured"]["scale"]
                                                    ["verify_accel_mg"])),
                        ("verify_tilt_deg_max", max(record["measured"]["scale"]
                                                    ["verify_tilt_deg"]))):
        record_property(name, value)
    assert fit["clock"]["source"] == "host clock" and fit["clock"]["span_s"] > 45
    # The emulated board is paced to the host's clock; on a host too busy to keep that pace the
    # receive times scatter, and the rig must then leave the clock nominal, saying so, rather
    # than store what it could not measure. Otherwise the measurement is the chip's clock.
    if fit["clock"]["uncalibrated"] is not None:
        assert fit["clock"]["uncertainty_ppm"] > scale.CLOCK_UNCERTAINTY_MAX_PPM, fit["clock"]
        assert fit["clock_ppm"] == 0.0 and "scale.clock_dev_ppm" not in items
    else:
        # the chip's clock within what the rig says it knows (3 standard uncertainties; a
        # loaded host scatters the receive times, and the rig must say so), and 50 ppm at best
        bound = max(50.0, 3 * fit["clock"]["uncertainty_ppm"])
        assert fit["clock_ppm"] == pytest.approx(true_ppm, abs=bound), (fit["clock"], true_ppm)
        assert items["scale.clock_dev_ppm"]["passed"]
    scale_m = record["measured"]["scale"]
    assert max(scale_m["verify_accel_mg"]) < 1.0 and max(scale_m["verify_tilt_deg"]) < 0.1


def test_a_board_not_turned_as_prompted_fails_the_scale_calibration_naming_it(tmp_path):
    # the operator presses Enter at the first turn without turning: the firmware sees no turn
    # (the physical mode's 15 s), and the unit cannot pass without its scale calibration
    out = tmp_path / "record.json"
    with uno_on_a_fixture("six-position", tmp_path, calibrated=False) as (url, fix):
        shown, status = _on_the_tilt_table(url, fix, "--json", str(out), turn=False,
                                           timeout=120)
    assert status == 1, shown
    assert fix.started == []
    assert (f"FAILS acceptance: scale.calibrated (the firmware saw no move within 15 s of "
            f"'{FIRST_TURN}')." in " ".join(shown.split())), shown
    assert "Traceback" not in shown
    record = json.loads(out.read_text())
    failed = [i["item"] for i in record["items"] if not i["passed"]]
    assert failed == ["scale.calibrated"] and record["scale"] is None
    assert record["measured"]["calibration"]["converged"]  # the offsets were fine


def test_a_board_storing_another_rate_cannot_be_tested_in_one_sentence(tmp_path):
    # the calibration's window is counted in samples and the limits are made for 1 kHz
    with uno_on_a_fixture("still", tmp_path, calibrated=False) as (url, _):
        with SerialTarget(url, mode="physical") as board:  # a ground station's earlier visit
            board.link.send(param_set("RATE_HZ", 500))
            board.link.wait_for("PARAM_VALUE", condition=lambda v: v.param_id == "RATE_HZ")
            board.link.send(store_command())
            board.link.wait_for("COMMAND_ACK", condition=lambda a: a.result == 0 and a.command
                                == dialect.module().MAV_CMD_PREFLIGHT_STORAGE)
            board.reboot()
            assert board.boot.rate_hz == 500
        shown, status = _accept_at_a_terminal(url)
    assert status == 2, shown
    assert (f"rig: the board on {url} samples at 500 Hz (RATE_HZ in its EEPROM) and rig accept "
            "checks at 1000 Hz: set RATE_HZ to 1000 and store it, or reset its parameters "
            "(MAV_CMD_PREFLIGHT_STORAGE, param1 = 2)") in " ".join(shown.split()), shown
    assert READY not in shown
