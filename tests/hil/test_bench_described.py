"""A described firmware on a bench, physical mode (rig.procedures.foreign_bench), for real: the
example sketches on an emulated Uno on a pty (booting through Optiboot, reset when the port
opens, as a Uno on USB), in real time on the emulated fixture of test_bench_physical, which
performs each move when the scripted operator is asked for it. What a bench knows is judged:
the estimate at the start pose and at the fixtures' stops."""

import json
import sys
from contextlib import contextmanager

import pytest
from test_bench_physical import ScriptedOperator, on_the_fixture, uno_on_a_fixture
from test_bench_physical import _at_a_terminal as at_a_terminal_with_fixture

from rig import RigError, paths
from rig.limits import judge, load_limits
from rig.model import description as describe
from rig.model import imu, motion
from rig.procedures import foreign_bench
from rig.targets import physical

pytestmark = pytest.mark.sim_only
EXAMPLES = paths.ROOT / "examples"
BASE_TURN = {"segments": [  # the tilt table's base turned on the bench: a heading change
    {"type": "still", "duration": 2.5},
    {"type": "rotate", "axis": "z", "angle": 90.0, "duration": 1.0},
    {"type": "hold", "duration": 3.0}]}


@contextmanager
def board_on_a_fixture(elf, profile, seed: int = 1, preset: str = "typical"):
    """The sketch on an emulated Uno on a pty, in real time, on the emulated fixture of the
    profile (a motion.Profile); yields the pty and the fixture."""
    with on_the_fixture(elf, profile, imu.Sensor(preset, seed), uno=True) as (url, fixture):
        yield url, fixture


def _bench_limits() -> dict:
    """examples/limits.toml's steady tilt limit: at the stop, 1 s on. (Its still limit is
    for the emulator's run, a pure function of the seed: on a bench the sketch's filter starts
    from the accel angles of whichever noisy sample came first, up to 0.3° off, and decays
    from there through the first rest.)"""
    angle = load_limits(EXAMPLES / "limits.toml")["angle"]
    return {"angle": {"tilt_err_steady_deg_max": angle["tilt_err_steady_deg_max"]}}


@pytest.mark.parametrize("name", ["mpu_angles", "mpu_mavlink"])
def test_example_is_prompted_and_judged_at_the_stops(name, examples_built):
    profile = motion.load("tilt")
    with board_on_a_fixture(examples_built / f"{name}.elf", profile) as (port, fixture):
        operator = ScriptedOperator(fixture)
        m, error = foreign_bench.run(port, describe.load(EXAMPLES / f"{name}.toml"), "tilt",
                                     prompt=operator)
    assert error is None, error
    assert [s.kind for s in operator.steps] == ["ready", "still", "move", "still"]
    assert fixture.started == [3.0]  # the tilt happened, when the operator was asked for it
    assert m["rig"] == f"serial:{port}" and m["output"]["protocol"] == m["samples"]["instrument"]
    # judged at rest against the stops: flat, then x down (90° about y)
    items = judge(m, _bench_limits())
    assert [i["item"] for i in items] == ["angle.tilt_err_steady_deg"]
    assert all(i["passed"] for i in items), items
    assert m["angle"]["tilt_err_still_deg"] < 0.5, m["angle"]
    # nothing judged where a bench has no truth, nor what only the emulator sees
    assert m["angle"]["tilt_err_peak_deg"] is None and m["latency"]["estimate_lag_ms"] is None
    assert m["chip"] is None and m["calibration"]["converged"] is None
    assert m["latency"]["output_p99_us"] is None and m["latency"]["compute_cycles_p99"] is None
    assert m["angle"]["yaw_err_steady_deg"] is None  # no turn about z
    assert m["output"]["unparsed"] == (2 if name == "mpu_angles" else 0)  # its two # lines
    assert m["output"]["attitudes"] > 300  # 100 Hz through a profile of 9 s, on a busy host
    performed = m["sim"]["sim_s"]
    assert 9.0 <= performed < 30.0, performed  # nominal 9 s; the move lasts until it settled


def test_a_base_turn_judges_the_yaw_at_its_stop(examples_built):
    profile = motion.from_dict(BASE_TURN, name="base-turn")
    with board_on_a_fixture(examples_built / "mpu_mavlink.elf", profile) as (port, fixture):
        operator = ScriptedOperator(fixture)
        m, error = foreign_bench.run(port, describe.load(EXAMPLES / "mpu_mavlink.toml"),
                                     profile, prompt=operator)
    assert error is None, error
    assert "turn the table's base on the bench 90° counterclockwise" in operator.steps[2].text
    # the heading change from the start (the gyro's scale error), judged at the stop only
    assert m["angle"]["yaw_err_steady_deg"] < 3.0, m["angle"]
    assert m["angle"]["yaw_err_peak_deg"] is None
    assert m["angle"]["tilt_err_steady_deg"] < 0.5  # still flat


def test_a_description_of_another_protocol_says_what_the_port_sent(examples_built, tmp_path):
    text = tmp_path / "text.toml"
    text.write_text('[output]\nprotocol = "text"\ncolumns = ["roll", "pitch"]\n'
                    'roll = "roll"\npitch = "pitch"\n')
    with board_on_a_fixture(examples_built / "mpu_mavlink.elf", motion.load("tilt")) as \
            (port, fixture):
        operator = ScriptedOperator(fixture)
        with pytest.raises(RigError) as refused:
            foreign_bench.run(port, describe.load(text), "tilt", prompt=operator)
    message = str(refused.value)
    assert message.startswith(f"the board on {port} sent no text output that {text} reads in "
                              "10 s: it sent MAVLink (ATTITUDE x"), message
    assert 'does the description say protocol = "mavlink"?' in message and "\n" not in message
    assert [s.kind for s in operator.steps] == ["ready"]  # nobody asked to move it


class IdleOperator(ScriptedOperator):
    """Answers every prompt and moves nothing."""

    def __call__(self, step) -> None:
        self.steps.append(step)


def test_a_move_the_estimate_never_shows_fails_the_run_naming_the_step(examples_built,
                                                                       monkeypatch):
    monkeypatch.setattr(physical, "MOVE_TIMEOUT_S", 2.0)  # not 15 s: the test waits for it
    with board_on_a_fixture(examples_built / "mpu_angles.elf", motion.load("tilt")) as (port, _):
        m, error = foreign_bench.run(port, describe.load(EXAMPLES / "mpu_angles.toml"), "tilt",
                                     prompt=IdleOperator())
    assert error == ("the firmware's estimate showed no move within 3 s of 'tilt the table "
                     "about its y hinge to its 90° stop in about 1 s, until the board's x axis "
                     "points down'")
    # nothing judged: the run was not performed
    assert m["angle"]["tilt_err_steady_deg"] is None and m["output"]["attitudes"] > 0


def test_rig_run_and_the_plugin_on_a_bench_with_a_person_at_the_terminal(examples_built,
                                                                         tmp_path):
    # what a person at the bench runs: the command line, then a test of their own
    out = tmp_path / "m.json"
    with board_on_a_fixture(examples_built / "mpu_angles.elf", motion.load("tilt")) as \
            (port, fixture):
        shown, status = at_a_terminal_with_fixture(
            [sys.executable, "-m", "rig", "run", "tilt", f"--rig=serial:{port}", "--mode",
             "physical", "--describe", str(EXAMPLES / "mpu_angles.toml"), "--json", str(out)],
            fixture)
    assert status == 0, shown
    assert "rig: tilt the table about its y hinge to its 90° stop" in shown
    m = json.loads(out.read_text())
    assert m["angle"]["tilt_err_steady_deg"] < 0.5 and m["angle"]["tilt_err_peak_deg"] is None

    test = tmp_path / "test_bench_tilt.py"
    test.write_text("def test_tilt(firmware_under_test):\n"
                    "    m = firmware_under_test.run('tilt')\n"
                    "    assert m['angle']['tilt_err_steady_deg'] < 0.5\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    with board_on_a_fixture(examples_built / "mpu_mavlink.elf", motion.load("tilt")) as \
            (port, fixture):
        shown, status = at_a_terminal_with_fixture(
            ["env", "PYTEST_DISABLE_PLUGIN_AUTOLOAD=1", sys.executable, "-m", "pytest", "-q",
             "-p", "rig.pytest_plugin", "-p", "no:cacheprovider", "--rootdir", str(tmp_path),
             "-c", str(tmp_path / "pytest.ini"), str(test), f"--rig=serial:{port}",
             "--rig-mode", "physical", "--rig-describe", str(EXAMPLES / "mpu_mavlink.toml")],
            fixture)
    assert status == 0, shown
    assert "1 passed" in shown, shown
    assert "rig: keep the unit still at the stop: done" in shown


def test_rig_run_takes_the_mode_for_our_firmware_too(tmp_path):
    # one option for both: our firmware's physical mode from the command line, as pytest's
    out = tmp_path / "m.json"
    with uno_on_a_fixture("tilt", tmp_path) as (port, fixture):
        shown, status = at_a_terminal_with_fixture(
            [sys.executable, "-m", "rig", "run", "tilt", f"--rig=serial:{port}", "--mode",
             "physical", "--rate", "500", "--json", str(out)], fixture)
    assert status == 0, shown
    assert fixture.started == [3.0]
    m = json.loads(out.read_text())
    assert m["rig"] == f"serial:{port}" and m["angle"]["tilt_err_peak_deg"] is None
    assert m["angle"]["tilt_err_steady_deg"] is not None
