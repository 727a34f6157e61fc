"""Physical mode's code path (rig.targets.board.SerialTarget, mode "physical") for real, against the
emulated Uno on a pty: the firmware estimates from its own (emulated) sensor, a scripted
operator answers every prompt at once, and the emulated fixture performs each move when the
operator is asked for it. No person needed: these run in CI. The tests a person performs at
the bench are in test_physical.py; the last test here runs one of them through the plugin with
a person played at a terminal."""

import queue
import re
import shutil
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest
from terminal import at_a_terminal

from rig import RigError, paths
from rig.model import imu, motion
from rig.procedures.run import RunOptions, RunResult, run_profile
from rig.procedures.session import BOOT_S, PARAM_AT_S, PARAM_SPACING_S
from rig.procedures.units import calibrated_unit
from rig.sim import Harness, realtime_priority
from rig.targets import physical
from rig.targets.board import SerialTarget
from rig.targets.sim import SimTarget

pytestmark = pytest.mark.sim_only
RATE_HZ = 500  # the suite's rate (--rig-rate): sensor mode streams no injection to slow it
CHUNK = 10  # stimulus samples per write: a move starts within 10 ms of being asked for
LEAD_S = 0.1  # the stimulus runs this far ahead of the real-time emulator, no further


class EmulatedFixture:
    """The bench's rail and tilt table, emulated: the unit rests in its pose until the operator
    starts the profile's next move, which the fixture then performs exactly as the profile has
    it (the truth), and rests at the move's stop until the next one."""

    def __init__(self, profile: motion.Profile, sensor: imu.Sensor):
        self.profile, self.sensor = profile, sensor
        ends = np.cumsum([s.duration for s in profile.segments])
        self.moves = [(ends[i] - s.duration, ends[i]) for i, s in enumerate(profile.segments)
                      if s.kind != "still"]
        self.started = []  # the profile time of each move asked for
        self._next = 0  # the move the next request performs
        self._asked: queue.Queue = queue.Queue()

    def perform_next_move(self) -> None:
        self._asked.put("move")

    def back_to_start(self) -> None:
        """The unit put back at the profile's start pose (once a move in progress ended), and
        the next request performs its first move again: the tilt table's next run."""
        self._asked.put("start")

    def feed(self, harness: Harness, stop: threading.Event) -> None:
        """The stimulus, paced to the real-time emulator so that a move starts when asked. The
        chip's sample k is taken at physical (wall) time k / its sample rate: its clock error
        (the harness runs that much faster than real time, Harness clock_ppm)."""
        realtime_priority()
        began, k, at, until = time.monotonic(), 0, 0.0, 0.0  # profile time now and move end
        period = 1 / self.sensor.sample_rate
        while not stop.is_set():
            ahead = k * period - (time.monotonic() - began)
            if ahead > LEAD_S:
                time.sleep(ahead - LEAD_S)
                continue
            if at >= until and not self._asked.empty():
                if self._asked.get() == "start":
                    at, until, self._next = 0.0, 0.0, 0
                elif self._next < len(self.moves):  # past the last: nothing to perform
                    at, until = self.moves[self._next]
                    self._next += 1
                    self.started.append(at)
            t = np.minimum(at + np.arange(1, CHUNK + 1) * period, until) if at < until \
                else np.full(CHUNK, at)
            at = float(t[-1])
            truth = self.profile.evaluate(t, np.arange(k, k + CHUNK))
            harness.send_samples(self.sensor.apply(truth).stimulus())
            k += CHUNK
        harness.end()


class ScriptedOperator:
    """Plays the person at the fixture: answers each prompt at once, starting each move on the
    emulated fixture; keeps the steps it was given."""

    def __init__(self, fixture: EmulatedFixture | None = None):
        self.fixture, self.steps = fixture, []

    def __call__(self, step) -> None:
        self.steps.append(step)
        if step.kind == "move":
            self.fixture.perform_next_move()


@contextmanager
def uno_on_a_fixture(profile_name: str, tmp_path, seed: int = 1, calibrated: bool = True,
                     preset: str = "typical"):
    """An emulated Uno on a pty, in real time (its chip's sample clock off by the seed's error,
    as a board's), on the emulated fixture of the profile; calibrated: with its offsets and
    scale in its EEPROM, as a unit off the line."""
    eeprom = tmp_path / "eeprom.bin"
    if calibrated:
        unit, _ = calibrated_unit(SimTarget(), preset, seed)
        shutil.copy(unit.eeprom, eeprom)  # every boot counts in the EEPROM: not the cached one
    with on_the_fixture(paths.FIRMWARE_ELF, motion.load(profile_name), imu.Sensor(preset, seed),
                        eeprom=eeprom) as (url, fixture):
        yield url, fixture


@contextmanager
def on_the_fixture(elf, profile: motion.Profile, sensor: imu.Sensor, **harness_options):
    """The firmware elf on an emulated board on a pty, in real time (its chip's sample clock
    off by the sensor's error, as a board's), on the emulated fixture of the profile; yields
    the pty and the fixture."""
    fixture = EmulatedFixture(profile, sensor)
    with Harness(elf, uart="pty", realtime=True, accel_factory=sensor.chip.accel_factory_offsets,
                 clock_ppm=sensor.chip.clock_ppm, **harness_options) as harness:
        stop = threading.Event()
        feeder = threading.Thread(target=fixture.feed, args=(harness, stop), daemon=True)
        feeder.start()
        try:
            yield harness.url, fixture
        finally:
            stop.set()
            feeder.join(timeout=5)


def run_physically(url: str, operator: ScriptedOperator, profile) -> RunResult:
    with SerialTarget(url, mode="physical", prompt=operator) as target:
        return run_profile(target, RunOptions(profile, params={
            "RATE_HZ": RATE_HZ}))


def test_rail_is_prompted_and_compared_at_the_end_stop(tmp_path):
    with uno_on_a_fixture("rail", tmp_path) as (url, fixture):
        operator = ScriptedOperator(fixture)
        result = run_physically(url, operator, "rail")
    assert [s.kind for s in operator.steps] == ["ready", "still", "move", "still"]
    ready, still, push, hold = operator.steps
    assert "start pose" in ready.text and "keep the unit still" in still.text
    assert "end stop (1.2 m along +x)" in push.text and "at the stop" in hold.text
    # the session's setup (one parameter) and the profile's 3 s: one rest
    assert still.seconds == pytest.approx(
        BOOT_S + PARAM_AT_S + PARAM_SPACING_S + 3.0)
    assert push.seconds == 2.5 and hold.seconds == 5.0
    assert fixture.started == [3.0]  # the push happened, when the operator was asked for it
    assert result.error is None and result.capture.truth_at_rest_only
    m = result.metrics
    assert m["rig"] == f"serial:{url}" and m["rate_hz"] == RATE_HZ
    assert m["samples"]["received"] >= 0.98 * m["samples"]["sent"]
    # compared at the stops: the rail's end stop is the truth; the move lasted as performed
    d = m["displacement"]
    assert d["truth_m"] == pytest.approx(1.2, abs=1e-6)
    assert d["error_m"] < 0.03, d  # emulated runs give 7-10 mm; physical reads a little later
    assert d["hold_drift_m"] < 0.02, d
    assert m["angle"]["tilt_err_peak_deg"] is None
    assert m["noise"]["accel_lsb_sigma"] is not None
    assert m["latency"]["compute_cycles_p99"] is not None
    performed = result.capture.truth.t[-1]
    assert 10.5 < performed < 14.0, performed  # nominal 10.85 s, plus the operator's reaction


def test_a_profile_without_fixture_stops_is_refused_in_one_sentence(tmp_path):
    half_push = motion.from_dict({"segments": [
        {"type": "still", "duration": 3.0},
        {"type": "translate", "axis": "x", "distance": 0.5, "duration": 2.0},
        {"type": "still", "duration": 3.0}]}, name="half-push")
    with uno_on_a_fixture("still", tmp_path) as (url, _):
        operator = ScriptedOperator()
        with pytest.raises(RigError) as refused:
            run_physically(url, operator, half_push)
    message = str(refused.value)
    assert message == ("the 1st move of profile 'half-push' (translate 0.5 m along x) does not "
                       "end at a fixture stop: the rail stops at 0 and 1.2 m along x; the tilt "
                       "table turns about its x and y hinges in steps of 90° (flat, at its stops, "
                       "or on any face) and its base about the vertical in steps of 90°; "
                       "physical mode compares the estimate only there")
    assert operator.steps == []  # refused before anyone was asked to do anything


class EagerOperator(ScriptedOperator):
    """Starts the push 1.5 s into the first rest, while still asked to keep the unit still
    (once the firmware has seen it still: a move from the start would spoil its attitude
    alignment and, rightly, its stillness detection with it)."""

    def __call__(self, step) -> None:
        self.steps.append(step)
        if step.kind == "still" and len(self.steps) == 2:
            threading.Timer(1.5, self.fixture.perform_next_move).start()


def test_a_move_during_a_rest_fails_the_run_naming_the_step(tmp_path):
    with uno_on_a_fixture("rail", tmp_path) as (url, fixture):
        with pytest.raises(RigError, match=r"^the unit moved during 'keep the unit still', "
                           r"([0-9.]+) s into it; run it again with hands off the fixture$") as e:
            run_physically(url, EagerOperator(fixture), "rail")
    # 1.5 s of wall time; the firmware's count says when (the emulator may lag or lead a little)
    assert 1.0 <= float(re.search(r"([0-9.]+) s into", str(e.value)).group(1)) <= 3.0


def test_an_operator_who_does_not_move_is_told_so_in_time(tmp_path, monkeypatch):
    monkeypatch.setattr(physical, "MOVE_TIMEOUT_S", 2.0)  # not 15 s: the test waits for it
    quick_push = motion.from_dict({"segments": [
        {"type": "still", "duration": 1.0},
        {"type": "translate", "axis": "x", "distance": 1.2, "duration": 2.5},
        {"type": "still", "duration": 2.0}]}, name="quick-push")
    with uno_on_a_fixture("still", tmp_path) as (url, fixture):
        operator = ScriptedOperator(fixture)  # the still fixture has no move to perform
        with pytest.raises(RigError, match=r"^the firmware saw no move within 2 s of 'push the "
                           r"carriage along the rail to its end stop \(1.2 m along \+x\) in "
                           r"about 2.5 s'$"):
            run_physically(url, operator, quick_push)
    assert [s.kind for s in operator.steps] == ["ready", "still", "move"]


def test_an_uncalibrated_unit_is_told_so(tmp_path, monkeypatch):
    monkeypatch.setattr(physical, "STILL_TIMEOUT_S", 1.0)
    with uno_on_a_fixture("rail", tmp_path, calibrated=False) as (url, fixture):
        # its gyro bias (up to 20 deg/s) is far above the stillness threshold (2 deg/s)
        with pytest.raises(RigError, match=r"^the firmware never saw the unit still during "
                           r"'keep the unit still' .* calibrated at rest and stored "):
            run_physically(url, ScriptedOperator(fixture), "rail")


def _at_a_terminal(argv: list[str], fixture: EmulatedFixture, timeout: float = 120.0):
    """Run argv at a terminal, a person at it: whenever it says "press Enter" they do,
    performing the move on the emulated fixture first if it asks for one."""
    def answer(k, asked):
        if any(verb in asked for verb in ("push the", "tilt the")):
            fixture.perform_next_move()
        return b"\n"
    return at_a_terminal(argv, answer, timeout=timeout)


def test_the_physical_tests_run_through_the_plugin_with_a_person_at_the_terminal(tmp_path):
    # what a person at the bench runs (README), the emulated Uno on a pty as the board
    with uno_on_a_fixture("tilt", tmp_path) as (url, fixture):
        shown, status = _at_a_terminal(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist",
             "tests/hil/test_physical.py::test_tilt_table_stop[tilt]",
             f"--rig=serial:{url}", "--rig-mode", "physical"], fixture)
    assert status == 0, shown
    assert "1 passed" in shown
    assert fixture.started == [3.0]
    for told in ("rig: put the unit on the fixture at its start pose",
                 "rig: keep the unit still: done",
                 "rig: tilt the table about its y hinge to its 90° stop in about 1 s, until the "
                 "board's x axis points down; then press Enter",
                 "rig: keep the unit still at the stop: done"):
        assert told in shown, shown

