"""Physical mode: a person moves the unit on the fixtures (the rail, the tilt table) while the
firmware estimates from its own sensor; the profile becomes the steps they are prompted through,
and the records are followed to know when each step began and ended."""

import bisect
import itertools
import os
import select
import termios
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from rig import FixtureNotPerformed, RigError
from rig.mavlink import dialect
from rig.mavlink.link import Link
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.targets.base import Capture

IN_REST_MESSAGES = ("COMMAND_LONG", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "RIG_CAL_SET")
"""What physical mode sends during a rest. A RIG_CAL_SET restarts the core, its stillness
detector with it: the rest check starts over at its echo (as after a calibration), and nothing
more is sent until the echo came (the firmware's receive ring holds one frame meanwhile)."""
ECHOED = ("RIG_CAL_SET",)  # answered by their echo, each awaited before the next message
ECHO_TIMEOUT_S = 1.0  # for an echo; without one the session's judge finds it missing


def _step_commands(plan, steps: list, rate_hz: int) -> list[list]:
    """The plan's messages other than PARAM_SET (those go first) by the step they fall in:
    for each step, (firmware samples from the step's start, message), the plan's 1 kHz sample
    indices taken on the nominal step durations. A person's move has no sample clock, so a
    message in one, or after the profile's end, is refused in one sentence."""
    ends = np.cumsum([s.seconds for s in steps])
    commands = [[] for _ in steps]
    for index, msg in sorted(plan.messages, key=lambda x: x[0]):
        if msg.get_type() == "PARAM_SET":
            continue
        t = index / INTERNAL_RATE_HZ
        if msg.get_type() not in IN_REST_MESSAGES:
            raise RigError(f"physical mode sends PARAM_SET first and {', '.join(IN_REST_MESSAGES)} "
                           f"during rests, and the plan's {msg.get_type()} at {t:g} s is none of "
                           "them")
        i = int(np.searchsorted(ends, t, side="right"))
        if i == len(steps):
            raise RigError(f"the plan's {msg.get_type()} at {t:g} s comes at or after the end of "
                           f"profile '{plan.profile.name}' ({ends[-1]:g} s)")
        if steps[i].kind != "still":
            raise RigError(f"physical mode sends commands while the unit rests, and the plan's "
                           f"{msg.get_type()} at {t:g} s falls in the move '{steps[i].text}'")
        offset = t - (ends[i] - steps[i].seconds)
        commands[i].append((int(round(offset * rate_hz)), msg))
    return commands


RAIL_END_STOP_M = 1.2
"""The rail's end stop, from its start stop along +x (the push of fixtures/profiles/rail.toml)."""
TABLE_STOP_DEG = 90.0
"""The tilt table's stop, from flat, about either hinge (x or y)."""
STOP_REST_S = 1.5
"""The rest a move must end in: the estimate is read 0.5 s after the stop, the steady tilt from
1 s on (rig.analysis)."""
STOP_TOLERANCE_M, STOP_TOLERANCE_DEG = 1e-3, 0.5  # a pose within these is that stop
MOVE_TIMEOUT_S = 15.0  # from the operator's answer until the firmware sees the move begin
STILL_TIMEOUT_S = 5.0  # beyond a rest for the firmware's stillness detector to agree
STILL_LAG = 64  # samples the firmware's stillness detector may take to notice a move (ins.c)
RECORD_TIMEOUT_S = 2.0  # the firmware streams a record per sample: silence this long is a fault
OPERATOR_TIMEOUT_S = 600.0  # for the person at the fixture to press Enter
_AXIS_NAMES = {(1, 0, 0): "x", (0, 1, 0): "y", (0, 0, 1): "z"}


@dataclass(frozen=True)
class Step:
    """One instruction to the person at the fixture.

    kind: "ready" (bring the unit to its start pose; the run begins when they answer),
    "still" (keep it still: the target times it) or "move" (push the carriage or tilt the table
    to a stop; they answer once it rests there). durations: the nominal seconds of each plan
    segment the step performs (a rest may span several)."""

    kind: str
    text: str
    durations: tuple = ()

    @property
    def seconds(self) -> float:
        return float(sum(self.durations))


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def _axis_name(axis) -> str | None:
    """x, -y, ... for a unit vector along a coordinate axis, else None."""
    rounded = tuple(int(round(v)) for v in axis)
    if not np.allclose(axis, rounded, atol=1e-9):
        return None
    name = _AXIS_NAMES.get(tuple(abs(v) for v in rounded))
    return None if name is None else ("-" if sum(rounded) < 0 else "") + name


def _face(up) -> str | None:
    """The board's axis that points up (+x, -z, ...) when one does, within STOP_TOLERANCE_DEG:
    the unit rests on one of the tilt table's faces."""
    i = int(np.argmax(np.abs(up)))
    if abs(up[i]) < np.cos(np.radians(STOP_TOLERANCE_DEG)):
        return None
    return ("+" if up[i] > 0 else "-") + "xyz"[i]


def _move_text(seg, pos_end, up_end, tilt_deg: float, faces: bool, up_mid) -> str:
    """What the person does for one move, from where it ends: the position, the up direction
    (sensor axes) and the tilt from the start pose at its end. faces: the profile turns the
    table through its faces (the six-position calibration), and every turn is told by the
    board axis it ends with up; up_mid: the up direction halfway through the move."""
    if seg.kind == "translate":
        if pos_end[0] > RAIL_END_STOP_M / 2:
            return (f"push the carriage along the rail to its end stop ({RAIL_END_STOP_M:g} m "
                    f"along +x) in about {seg.duration:g} s")
        return f"push the carriage back to the rail's start stop in about {seg.duration:g} s"
    hinge = _axis_name(seg.axis).lstrip("-")
    degrees = abs(np.degrees(seg.amount))
    if hinge == "z":  # the base turned on the bench, about the vertical
        sense = "counterclockwise" if np.sign(seg.amount) * np.sum(seg.axis) > 0 \
            else "clockwise"
        return (f"turn the table's base on the bench {degrees:g}° {sense} (seen from above) to "
                f"its square stop in about {seg.duration:g} s, the board's {_face(up_end)} axis "
                "still up")
    if faces:
        halfway = f" (the board's {_face(up_mid)} axis up halfway)" \
            if degrees > 90 + STOP_TOLERANCE_DEG and _face(up_mid) else ""
        return (f"turn the table about its {hinge} hinge by {degrees:g}° in about "
                f"{seg.duration:g} s{halfway}, until the board's {_face(up_end)} axis points up")
    if tilt_deg < STOP_TOLERANCE_DEG:
        return f"tilt the table about its {hinge} hinge back flat in about {seg.duration:g} s"
    down = int(np.argmax(np.abs(up_end)))
    side = "up" if up_end[down] > 0 else "down"
    return (f"tilt the table about its {hinge} hinge to its {TABLE_STOP_DEG:g}° stop in about "
            f"{seg.duration:g} s, until the board's {'xyz'[down]} axis points {side}")


def fixture_steps(profile: motion.Profile) -> list[Step]:
    """The instructions that perform `profile` on the bench's fixtures, ready first; RigError
    in one sentence if a move does not end at rest at a fixture stop (the rail's start or end
    stop; the tilt table flat, at its stop, or on any face, turned about a hinge in steps of
    90°; its base turned on the bench about the vertical against its square stop in steps of
    90°): only there is the truth known."""
    segments = profile.segments
    ends = np.cumsum([s.duration for s in segments])
    at_ends = profile.evaluate(ends)
    ups, up_start = at_ends.up(), profile.evaluate([0.0]).up()[0]
    ups_mid = profile.evaluate(ends - np.array([s.duration for s in segments]) / 2).up()
    flat = motion.quat_rotate(profile.attitude, np.array([0.0, 0.0, 1.0]))[2]
    stops = (f"the rail stops at 0 and {RAIL_END_STOP_M:g} m along x; the tilt table turns "
             f"about its x and y hinges in steps of {TABLE_STOP_DEG:g}° (flat, at its stops, "
             f"or on any face) and its base about the vertical in steps of {TABLE_STOP_DEG:g}°; "
             "physical mode compares the estimate only there")
    if np.degrees(np.arccos(np.clip(flat, -1, 1))) > STOP_TOLERANCE_DEG:
        raise RigError(f"profile '{profile.name}' starts tilted, not at a fixture stop: {stops}")
    tilts = np.degrees(np.arccos(np.clip(ups @ up_start, -1, 1)))
    before = np.concatenate([[0.0], tilts[:-1]])
    # the six-position calibration: beyond flat and the 90° stops (over, or from stop to stop)
    faces = any(seg.kind == "rotate" and ((_axis_name(seg.axis) or "").lstrip("-") == "z"
                                          or tilts[i] > TABLE_STOP_DEG + STOP_TOLERANCE_DEG
                                          or min(tilts[i], before[i]) > STOP_TOLERANCE_DEG)
                for i, seg in enumerate(segments))
    still_only = all(seg.kind == "still" for seg in segments)
    steps = [Step("ready", "put the unit on the still fixture and let go" if still_only else
                  "put the unit on the tilt table flat, the board's +z axis up, and let go"
                  if faces else
                  "put the unit on the fixture at its start pose (the carriage at the rail's "
                  "start stop, the table flat) and let go")]
    moves = 0
    for i, seg in enumerate(segments):
        if seg.kind == "still":
            if steps[-1].kind == "still":
                steps[-1] = Step("still", steps[-1].text, steps[-1].durations + (seg.duration,))
            else:
                steps.append(Step("still", "keep the unit still", (seg.duration,)))
            continue
        moves += 1
        amount = f"{seg.amount:g} m" if seg.kind == "translate" \
            else f"{np.degrees(seg.amount):g}°"
        what = (f"the {_ordinal(moves)} move of profile '{profile.name}' ({seg.kind} {amount} "
                f"{'along' if seg.kind == 'translate' else 'about'} "
                f"{_axis_name(seg.axis) or list(seg.axis)})")
        pos = at_ends.pos[i]
        tilt = float(tilts[i])
        at_rail_stop = (np.all(np.abs(pos[1:]) < STOP_TOLERANCE_M)
                        and min(abs(pos[0]), abs(pos[0] - RAIL_END_STOP_M)) < STOP_TOLERANCE_M)
        # the rail runs along x, the table's hinges along x and y; its base turns about z
        hinge = (_axis_name(seg.axis) or "?").lstrip("-")
        if seg.kind == "translate":
            at_stop = at_rail_stop and min(tilt, abs(tilt - TABLE_STOP_DEG)) < STOP_TOLERANCE_DEG
            along_fixture = hinge == "x"
        else:
            steps_of_90 = np.degrees(abs(seg.amount)) / TABLE_STOP_DEG
            at_stop = (at_rail_stop and _face(ups[i]) is not None
                       and abs(steps_of_90 - round(steps_of_90)) * TABLE_STOP_DEG
                       < STOP_TOLERANCE_DEG and round(steps_of_90) >= 1)
            # about the vertical only while a board axis points up (the base on the bench)
            along_fixture = hinge in ("x", "y") or (hinge == "z" and _face(ups_mid[i]) is not None)
        if not (at_stop and along_fixture):
            raise RigError(f"{what} does not end at a fixture stop: {stops}")
        rest = 0.0
        for later in segments[i + 1:]:
            if later.kind != "still":
                break
            rest += later.duration
        if rest < STOP_REST_S:
            raise RigError(f"{what} is not followed by a rest of at least {STOP_REST_S:g} s at "
                           "its stop (a still or hold segment), where physical mode reads the "
                           "estimate")
        steps.append(Step("move", _move_text(seg, pos, ups[i], tilt, faces, ups_mid[i]),
                          (seg.duration,)))
        steps.append(Step("still", "keep the unit still at the stop"))  # its rest fills it
    return steps


def performed_profile(profile: motion.Profile, durations) -> motion.Profile:
    """The profile as the person performed it: the same segments, each lasting as long as it
    took (seconds of the firmware's sample count)."""
    # a rest of less than a sample (rounded away) still needs a duration to be evaluated
    segments = [replace(seg, duration=max(float(d), 1e-3))
                for seg, d in zip(profile.segments, durations, strict=True)]
    return motion.Profile(profile.name, segments, description=profile.description,
                          gravity=profile.gravity,
                          temperature=float(profile.evaluate([0.0]).temperature[0]),
                          attitude=profile.attitude, mount=profile.mount)


def terminal_prompt(step: Step) -> None:
    """The person at the fixture, on the terminal (/dev/tty: pytest does not capture it). A
    rest is counted down; the start and a move wait for Enter."""
    try:
        tty = os.open("/dev/tty", os.O_RDWR | os.O_NOCTTY)
    except OSError:
        raise RigError("physical mode prompts the person at the fixture on a terminal and this "
                       "process has none (/dev/tty); run it at the bench from a terminal, "
                       "without pytest-xdist") from None
    try:
        if step.kind == "still":
            deadline = time.monotonic() + step.seconds
            while (left := deadline - time.monotonic()) > 0:
                os.write(tty, f"\rrig: {step.text}: {left:4.1f} s ".encode())
                time.sleep(min(left, 0.1))
            os.write(tty, f"\rrig: {step.text}: done  \n".encode())
            return
        termios.tcflush(tty, termios.TCIFLUSH)  # an Enter typed ahead answers nothing
        os.write(tty, f"\nrig: {step.text}; then press Enter ".encode())
        ready, _, _ = select.select([tty], [], [], OPERATOR_TIMEOUT_S)
        if not ready:
            raise RigError(f"nobody answered '{step.text}' within {OPERATOR_TIMEOUT_S:g} s")
        os.read(tty, 1024)  # the line typed: a terminal in canonical mode gives it whole
    finally:
        os.close(tty)


class _Records:
    """The RIG_SAMPLE records of a physical run as the reader thread appends them to
    `messages` (from index `skip` on): the firmware's sample count and STILL and CALIBRATING
    flags of each, where calibrations failed, and where the core restarted (a RIG_CAL_SET's
    echo)."""

    def __init__(self, messages: list, skip: int, rate_hz: int):
        m = dialect.module()
        self.messages, self.seen, self.rate_hz = messages, skip, rate_hz
        self.skip = skip
        self.samples: list[int] = []
        self.still: list[bool] = []
        self.calibrating: list[bool] = []
        self.calibration_failures: list[int] = []
        """The sample count of the newest record when each failed RIG_CAL_STATUS came."""
        self.restarts: set[int] = set()
        """Indices into samples of the first record after each RIG_CAL_SET echo."""
        self._still_flag, self._calibrating_flag = m.RIG_SAMPLE_STILL, m.RIG_SAMPLE_CALIBRATING
        self._failed = (m.RIG_CAL_FAILED_MOVED, m.RIG_CAL_FAILED_NO_CONVERGENCE)

    def _update(self) -> None:
        n = len(self.messages)
        for msg in self.messages[self.seen:n]:
            if msg.get_type() == "RIG_SAMPLE":
                self.samples.append(msg.sample)
                self.still.append(bool(msg.flags & self._still_flag))
                self.calibrating.append(bool(msg.flags & self._calibrating_flag))
            elif msg.get_type() == "RIG_CAL_STATUS" and msg.state in self._failed:
                self.calibration_failures.append(self.samples[-1] if self.samples else -1)
            elif msg.get_type() == "RIG_CAL_SET":  # the echo: sent once the core restarted
                self.restarts.add(len(self.samples))
        self.seen = n

    def calibration_failed_since(self, begin: int) -> bool:
        self._update()
        return any(at >= begin for at in self.calibration_failures)

    def newest(self) -> int:
        self._update()
        return self.samples[-1] if self.samples else -1

    def first(self, since: int, still: bool | None, timeout: float, what: str,
              progress=None, error: type = RigError) -> int:
        """The sample count of the first record at or after `since` whose STILL flag is
        `still` (any record: None), waiting for it up to `timeout` s; error(what) then, or
        RigError if the records stop coming."""
        deadline = time.monotonic() + timeout
        i = bisect.bisect_left(self.samples, since)
        heard = time.monotonic()
        while True:
            before = len(self.samples)
            self._update()
            if len(self.samples) > before:
                heard = time.monotonic()
            for j in range(i, len(self.samples)):
                if self.samples[j] >= since and (still is None or self.still[j] == still):
                    return self.samples[j]
            i = max(i, len(self.samples))
            now = time.monotonic()
            if now > deadline:
                raise error(what)
            if now - heard > RECORD_TIMEOUT_S:
                raise RigError(f"the Uno sent no RIG_SAMPLE for {RECORD_TIMEOUT_S:g} s while "
                               f"waiting: {what}")
            if progress is not None and self.samples:
                progress((self.samples[-1] - self.samples[0]) / self.rate_hz)
            time.sleep(0.02)

    def moved_after_still(self, begin: int, end: int) -> int | None:
        """The sample count of the first record in [begin, end) that is not still although an
        earlier one in that span was (the unit moved during a rest), or None. A calibration
        judges the stillness of its own records, and restarts the core when it ends (the
        detector starts over): the span is judged again from its last calibrating record, and
        from a RIG_CAL_SET's echo (another restart)."""
        self._update()
        settled = False
        i = bisect.bisect_left(self.samples, begin)
        for j, (sample, still, calibrating) in enumerate(
                zip(self.samples[i:], self.still[i:], self.calibrating[i:], strict=True), i):
            if sample >= end:
                break
            if calibrating or j in self.restarts:
                settled = False
                if calibrating:
                    continue
            if settled and not still:
                return sample
            settled = settled or still
        return None


class MessageSchedule:
    """Messages for the board at firmware sample counts: the reader thread sends each once a
    record of that count or later has come (within one read of the port). After a message the
    firmware answers with its echo (ECHOED: it restarts the core meanwhile), the next waits for
    that echo, or ECHO_TIMEOUT_S."""

    def __init__(self, link: Link):
        self.link = link
        self._lock = threading.Lock()
        self._items: list = []  # (sample count, order added, message), sorted
        self._order = itertools.count()
        self._awaiting = None  # (message type, sensor, host deadline) of an echo due
        self._echoed = threading.Event()
        self._echoed.set()

    def add(self, count: int, msg) -> None:
        with self._lock:
            bisect.insort(self._items, (count, next(self._order), msg))

    def send_through(self, got: list) -> None:
        """Send what the newest record among `got` makes due."""
        if self._awaiting is not None:
            kind, sensor, deadline = self._awaiting
            if any(m.get_type() == kind and m.sensor == sensor for m in got) \
                    or time.monotonic() > deadline:
                self._awaiting = None
                self._echoed.set()
            else:
                return
        newest = max((m.sample for m in got if m.get_type() == "RIG_SAMPLE"), default=None)
        if newest is None:
            return
        with self._lock:
            k = bisect.bisect_right(self._items, (newest, float("inf")))
            ready, self._items = self._items[:k], self._items[k:]
        for i, (_, _, msg) in enumerate(ready):
            self.link.send(msg)
            if msg.get_type() in ECHOED:
                self._echoed.clear()
                self._awaiting = (msg.get_type(), msg.sensor, time.monotonic() + ECHO_TIMEOUT_S)
                with self._lock:  # the rest go out after the echo
                    for item in ready[i + 1:]:
                        bisect.insort(self._items, item)
                return

    def wait_for_echoes(self) -> None:
        """Until the echo of the last echoed message came (or ECHO_TIMEOUT_S passed)."""
        self._echoed.wait(ECHO_TIMEOUT_S + 0.5)


def perform(target, plan, rate_hz: int, tlog, progress):
    """Physical mode: prompt the person through the plan's steps while the firmware
    estimates from its own sensor, then place its records on the profile as performed.

    Each rest is timed by the firmware's sample count; a move lasts from the first record
    the firmware's stillness detector clears to the first it sets again once the operator
    has answered. The performed profile is the plan's with those durations, so its truth
    is exact at rest (the start pose, the fixtures' stops) and only a model in between:
    the Capture says so (truth_at_rest_only), and the motion's own metrics are null."""
    steps = fixture_steps(plan.profile)  # a profile the fixtures cannot perform fails here
    commands = _step_commands(plan, steps, rate_hz)
    m = dialect.module()
    target.prompt(steps[0])  # the unit at its start pose before the core restarts there
    setup = target._set_params(plan)
    setup.append(target._switch_source(m.RIG_SOURCE_SENSOR))
    while got := target.link.recv(0):  # records from before the restart: not the run's
        setup.extend(got)
    messages = [target.boot, *setup]
    stamps = [float("nan")] * len(messages)  # read before the session: not timed
    started = time.monotonic()
    records = _Records(messages, len(messages), rate_hz)
    due = MessageSchedule(target.link)
    starts, error, not_performed = None, None, False
    with target._receiving(messages, tlog, due, stamps) as closed:
        try:
            starts = _prompt_through(target, steps[1:], records, progress, due, commands[1:])
            due.wait_for_echoes()
            time.sleep(0.2)  # the last records on their way
        except RigError as e:
            error, not_performed = str(e), isinstance(e, FixtureNotPerformed)
    if closed:
        error, not_performed = closed[0], False
    is_record = [r.get_type() == "RIG_SAMPLE" for r in messages]
    counts = np.array([r.sample for r, y in zip(messages, is_record, strict=True) if y],
                      dtype=np.int64)
    received = np.array([t for t, y in zip(stamps, is_record, strict=True) if y])
    # the records read before the switch (setup) are not the run's: they may even come
    # from before a reboot, whose sample count was higher
    in_session = np.array([i >= records.skip for i, y in enumerate(is_record) if y],
                          dtype=bool)
    if error is None:
        truth = performed_profile(plan.profile, np.diff(starts) / rate_hz).truth(INTERNAL_RATE_HZ)
        # the firmware counts its samples since boot: the run starts at the first step
        stim = np.where(in_session & (counts >= starts[0]), np.round(
            (counts - starts[0]) * INTERNAL_RATE_HZ / rate_hz), -1).astype(np.int64)
        stim[stim >= len(truth)] = -1  # the records that came after the plan's end
    else:  # nothing is aligned: the run's error is what it reports
        truth, stim = plan.profile.truth(INTERNAL_RATE_HZ), np.full(counts.shape, -1)
    return Capture(messages=messages, truth=truth, sample_stim=stim,
                   link=target.link.stats.as_dict(), events=None, sim_s=len(truth) / 1000,
                   wall_s=time.monotonic() - started, error=error, truth_at_rest_only=True,
                   not_performed=not_performed, received_s=received)

def _prompt_through(target, steps: list, records: "_Records", progress, due: "MessageSchedule",
                    commands: list) -> np.ndarray:
    """Prompt each step and follow it in the record stream; a rest's commands (commands[i]
    for steps[i]: sample offsets from its start, messages) go out as its records reach
    them. Returns the firmware's sample count at the start of every plan segment, and at
    the end of the last."""
    first = records.first(0, None, RECORD_TIMEOUT_S,
                          "the Uno sent no RIG_SAMPLE after the switch to its sensor")
    starts, move_from = [first], first
    for step, step_commands in zip(steps, commands, strict=True):
        begin = starts[-1]
        for offset, msg in step_commands:
            due.add(begin + offset, msg)
        target.prompt(step)
        if step.kind == "still":
            nominal = begin + np.cumsum([round(d * records.rate_hz) for d in step.durations])
            end = int(nominal[-1])
            took = step.seconds * 1.5 + 5.0
            records.first(end, None, took, f"{step.seconds:g} s of samples took the Uno "
                          f"more than {took:g} s during '{step.text}'", progress)
            if records.calibration_failed_since(begin):
                # the firmware's calibration judged this rest and failed (it moved, or
                # never converged): its verdict is the run's, and the stillness detector
                # of an uncalibrated sensor has nothing to add
                starts += nominal.tolist()
                move_from = end
                continue
            settled = records.first(
                begin, True, STILL_TIMEOUT_S,
                f"the firmware never saw the unit still during '{step.text}' (its "
                "stillness detector: ZUPT_ACC_MG, ZUPT_GYR_DPS, ZUPT_MS); is it resting, "
                "and its sensor calibrated at rest and stored (MAV_CMD_PREFLIGHT_CALIBRATION, "
                "MAV_CMD_PREFLIGHT_STORAGE)?")
            moved = records.moved_after_still(begin, end)
            if moved is not None:
                raise RigError(f"the unit moved during '{step.text}', "
                               f"{(moved - begin) / records.rate_hz:.1f} s into it; run "
                               "it again with hands off the fixture")
            starts += nominal.tolist()
            move_from = max(end, settled)
        else:
            answered = records.newest()
            moving = records.first(
                move_from, False, MOVE_TIMEOUT_S,
                f"the firmware saw no move within {MOVE_TIMEOUT_S:g} s of '{step.text}'",
                error=FixtureNotPerformed)
            # the rest before it lasted until the move began, which the detector noticed
            # up to STILL_LAG samples late
            starts[-1] = max(moving - STILL_LAG, starts[-2] + 1)
            stopped = records.first(
                max(moving, answered), True, MOVE_TIMEOUT_S + step.seconds,
                f"the firmware saw no stop within {MOVE_TIMEOUT_S + step.seconds:g} s of "
                f"'{step.text}'; let the fixture rest at its stop", progress,
                error=FixtureNotPerformed)
            starts.append(stopped)
    return np.array(starts, dtype=np.int64)
