"""Physical mode's host side without a board: the instructions a profile becomes, the profiles
the fixtures cannot perform, the performed profile, and the terminal prompt on a real tty."""

import os
import pty
import select
import subprocess
import sys
import time

import numpy as np
import pytest

from rig import RigError
from rig.mavlink.messages import calibrate_command
from rig.model import motion
from rig.procedures.session import with_still_lead
from rig.targets.physical import _step_commands, fixture_steps, performed_profile


def _profile(*segments, **top):
    return motion.from_dict({"segments": list(segments), **top}, name="mine")


STILL = {"type": "still", "duration": 3.0}


@pytest.mark.parametrize("name, move", [
    ("rail", "push the carriage along the rail to its end stop (1.2 m along +x) in about 2.5 s"),
    ("tilt", "tilt the table about its y hinge to its 90° stop in about 1 s, until the board's "
             "x axis points down"),
    ("tilt-roll", "tilt the table about its x hinge to its 90° stop in about 1 s, until the "
                  "board's y axis points up"),
])
def test_a_builtin_profile_becomes_ready_rest_move_rest(name, move):
    steps = fixture_steps(with_still_lead(motion.load(name), 0.5))
    assert [s.kind for s in steps] == ["ready", "still", "move", "still"]
    assert "start pose" in steps[0].text and steps[0].durations == ()
    assert steps[1].durations == (0.5, 3.0)  # the session's setup and the profile's rest
    assert steps[2].text == move
    assert steps[3].text == "keep the unit still at the stop" and steps[3].seconds == 5.0


def test_still_and_a_push_there_and_back_are_fixture_stops():
    assert [s.kind for s in fixture_steps(motion.load("still"))] == ["ready", "still"]
    there_and_back = _profile(
        STILL, {"type": "translate", "axis": "x", "distance": 1.2, "duration": 2.5}, STILL,
        {"type": "translate", "axis": "x", "distance": -1.2, "duration": 2.5}, STILL)
    steps = fixture_steps(there_and_back)
    assert steps[4].text == "push the carriage back to the rail's start stop in about 2.5 s"


STOPS = ("the rail stops at 0 and 1.2 m along x; the tilt table turns about its x and y hinges "
         "in steps of 90° (flat, at its stops, or on any face) and its base about the vertical "
         "in steps of 90°; physical mode compares the estimate only there")


def test_the_six_position_table_is_told_by_the_board_axis_up():
    steps = fixture_steps(with_still_lead(motion.load("six-position"), 0.9))
    assert steps[0].text == ("put the unit on the tilt table flat, the board's +z axis up, and "
                             "let go")
    moves = [s.text for s in steps if s.kind == "move"]
    assert [s.kind for s in steps] == ["ready", "still"] + ["move", "still"] * 8
    assert moves == [
        "turn the table about its x hinge by 90° in about 1.5 s, until the board's +y axis "
        "points up",
        "turn the table about its x hinge by 90° in about 1.5 s, until the board's -z axis "
        "points up",
        "turn the table about its x hinge by 90° in about 1.5 s, until the board's -y axis "
        "points up",
        "turn the table about its x hinge by 90° in about 1.5 s, until the board's +z axis "
        "points up",
        "turn the table about its y hinge by 90° in about 1.5 s, until the board's +x axis "
        "points up",
        "turn the table about its y hinge by 180° in about 3 s (the board's -z axis up "
        "halfway), until the board's -x axis points up",
        "turn the table about its y hinge by 90° in about 1.5 s, until the board's +z axis "
        "points up",
        "turn the table's base on the bench 90° counterclockwise (seen from above) to its "
        "square stop in about 1.5 s, the board's +z axis still up"]
    assert steps[1].seconds == pytest.approx(4.9) and steps[3].seconds == 4.0


@pytest.mark.parametrize("profile, message", [
    (_profile(STILL, {"type": "translate", "axis": "x", "distance": 0.5, "duration": 2.0},
              STILL),
     f"the 1st move of profile 'mine' (translate 0.5 m along x) does not end at a fixture "
     f"stop: {STOPS}"),
    (_profile(STILL, {"type": "translate", "axis": "y", "distance": 1.2, "duration": 2.5},
              STILL),
     f"the 1st move of profile 'mine' (translate 1.2 m along y) does not end at a fixture "
     f"stop: {STOPS}"),
    (_profile(STILL, {"type": "rotate", "axis": "z", "angle": 45, "duration": 1.0}, STILL),
     f"the 1st move of profile 'mine' (rotate 45° about z) does not end at a fixture stop: "
     f"{STOPS}"),
    (_profile(STILL, {"type": "rotate", "axis": "x", "angle": 120, "duration": 1.0}, STILL),
     f"the 1st move of profile 'mine' (rotate 120° about x) does not end at a fixture stop: "
     f"{STOPS}"),
    (_profile(STILL, {"type": "rotate", "axis": "y", "angle": 90, "duration": 1.0},
              {"type": "hold", "duration": 1.0}),
     "the 1st move of profile 'mine' (rotate 90° about y) is not followed by a rest of at "
     "least 1.5 s at its stop (a still or hold segment), where physical mode reads the "
     "estimate"),
    (_profile(STILL, attitude={"pitch": 30.0}),
     f"profile 'mine' starts tilted, not at a fixture stop: {STOPS}"),
])
def test_a_profile_the_fixtures_cannot_perform_is_one_sentence(profile, message):
    with pytest.raises(RigError) as refused:
        fixture_steps(profile)
    assert str(refused.value) == message


def test_the_performed_profile_keeps_the_stops_and_takes_the_durations():
    rail = motion.load("rail")
    done = performed_profile(rail, [3.4, 2.9, 5.0])
    assert [s.duration for s in done.segments] == [3.4, 2.9, 5.0]
    truth = done.truth(1000)
    assert len(truth) == 11300
    np.testing.assert_allclose(truth.pos[-1], [1.2, 0, 0], atol=1e-9)
    assert np.all(truth.vel[:3400] == 0) and np.all(truth.vel[6300:] == 0)


def _prompt_in(step: str) -> list[str]:
    return [sys.executable, "-c", "from rig import RigError\n"
            "from rig.targets.physical import Step, terminal_prompt\n"
            f"try:\n    terminal_prompt({step})\n    print('answered')\n"
            "except RigError as e:\n    print(e)\n"]


def test_the_terminal_prompt_without_a_terminal_says_so():
    # a new session has no controlling terminal, as under CI
    out = subprocess.run(_prompt_in("Step('move', 'push it')"), capture_output=True,
                         text=True, timeout=30, start_new_session=True, env=os.environ)
    assert out.stdout.strip() == (
        "physical mode prompts the person at the fixture on a terminal and this process has "
        "none (/dev/tty); run it at the bench from a terminal, without pytest-xdist")


def _on_a_tty(step: str, answer: bytes = b"") -> str:
    """Run terminal_prompt(step) in a child whose controlling terminal is a new pty; type
    `answer` once it has asked. Everything the terminal showed."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: its /dev/tty is the pty
        os.execve(sys.executable, _prompt_in(step), os.environ)
    shown, deadline = b"", time.monotonic() + 30
    try:
        while time.monotonic() < deadline:
            if answer and b"press Enter" in shown:
                os.write(fd, answer)
                answer = b""
            ready, _, _ = select.select([fd], [], [], 0.1)
            if ready:
                try:
                    chunk = os.read(fd, 1024)
                except OSError:  # the child is gone
                    break
                if not chunk:
                    break
                shown += chunk
    finally:
        os.close(fd)
        os.waitpid(pid, 0)
    return shown.decode()


def test_the_terminal_prompt_waits_for_enter_after_a_move():
    shown = _on_a_tty("Step('move', 'push the carriage to its end stop')", b"\n")
    assert "rig: push the carriage to its end stop; then press Enter" in shown
    assert shown.rstrip().endswith("answered")


def test_the_terminal_prompt_counts_a_rest_down():
    started = time.monotonic()
    shown = _on_a_tty("Step('still', 'keep the unit still', (0.5,))")
    assert time.monotonic() - started >= 0.5
    assert "rig: keep the unit still:  0.5 s" in shown and "keep the unit still: done" in shown
    assert shown.rstrip().endswith("answered")


def _plan(profile, *at_s):
    from rig.targets.base import Plan
    return Plan(profile, [(int(t * 1000), calibrate_command()) for t in at_s])


def test_a_plans_commands_go_to_the_rest_they_fall_in_counted_from_its_start():
    rail = with_still_lead(motion.load("rail"), 0.5)  # rests 0.5 + 3 s, push 2.5 s, rest 5 s
    steps = fixture_steps(rail)
    commands = _step_commands(_plan(rail, 0.3, 6.5), steps, rate_hz=500)
    assert [[offset for offset, _ in c] for c in commands] == [[], [150], [], [250]]
    assert commands[1][0][1].get_type() == "COMMAND_LONG"


def test_the_still_fixture_is_asked_for_as_such():
    assert fixture_steps(motion.load("still"))[0].text == (
        "put the unit on the still fixture and let go")


@pytest.mark.parametrize("at_s, message", [
    (4.0, "physical mode sends commands while the unit rests, and the plan's COMMAND_LONG at "
          "4 s falls in the move 'push the carriage along the rail to its end stop (1.2 m along "
          "+x) in about 2.5 s'"),
    (12.0, "the plan's COMMAND_LONG at 12 s comes at or after the end of profile 'rail' (11 s)"),
])
def test_a_command_a_person_cannot_be_timed_for_is_one_sentence(at_s, message):
    rail = with_still_lead(motion.load("rail"), 0.5)
    with pytest.raises(RigError) as refused:
        _step_commands(_plan(rail, at_s), fixture_steps(rail), rate_hz=1000)
    assert str(refused.value) == message


def test_the_scale_calibrations_messages_go_to_the_rest_at_the_firmwares_counts():
    # RIG_CAL_SET restarts the core: sent in a rest, each after the previous one's echo
    from rig.procedures import scale
    fit = scale.ScaleFit(np.eye(3), np.zeros(3), np.eye(3), [0, 1, 2], [0.0] * 6, 120.0)
    plan = scale.apply_plan(fit, [0.0, 0.0, 0.0], motion.load("six-position"))
    steps = fixture_steps(plan.profile)
    commands = _step_commands(plan, steps, rate_hz=1000)
    assert [(offset, m.get_type()) for offset, m in commands[1]] == [
        (350, "RIG_CAL_SET"), (600, "RIG_CAL_SET"), (850, "COMMAND_LONG")]


def test_a_message_physical_mode_cannot_send_in_a_rest_is_refused():
    from rig.targets.base import Plan
    still = motion.load("still")
    from rig.mavlink import dialect
    plan = Plan(still, [(350, dialect.module().MAVLink_rig_inject_message(
        0, [0, 0, 0], [0, 0, 0], 0))])
    with pytest.raises(RigError) as refused:
        _step_commands(plan, fixture_steps(still), rate_hz=1000)
    assert str(refused.value) == (
        "physical mode sends PARAM_SET first and COMMAND_LONG, PARAM_REQUEST_LIST, "
        "PARAM_REQUEST_READ, RIG_CAL_SET during rests, and the plan's RIG_INJECT at 0.35 s is "
        "none of them")
