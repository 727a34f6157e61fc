"""A described firmware on a bench, in physical mode: the board runs its own firmware on its own
sensor, a person moves the unit through the profile's fixture steps (rig.targets.physical's
steps and prompts), and what the firmware prints on its port is read as its description says
(rig.procedures.foreign's parsers) and judged where the truth is known: at rest, at the start
pose and at the fixtures' stops (docs/any-firmware.md, "On a bench").

A firmware of another protocol has no sample count and no stillness flag, so the host's clock
times everything: each output is stamped when its last byte arrived, a rest lasts its nominal
seconds from when it began, and a move lasts from its prompt until the estimate shows the unit
moved and then settled at the stop (or, for a move the firmware's outputs cannot show, until
the person answered).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import serial

from rig import FixtureNotPerformed, RigError, analysis
from rig.model import description as describe
from rig.model import motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.procedures import foreign
from rig.targets import physical

FIRST_OUTPUT_S = 10.0
"""From opening the port to the first output with an estimate: a Uno's reset and Optiboot's
wait (1.6 s), then the firmware's own start (the examples calibrate for 1 s), on a loaded host
several times that."""
SILENCE_S = 2.0  # a firmware that streams its estimate and is silent this long has stopped
MOVED_SHARE = 0.5  # of the move's change in tilt, heading or position: the unit has moved
SETTLE_WINDOW_S = 0.5
SETTLE_DEG, SETTLE_M = 1.0, 0.005  # the estimate's spread over the window at rest
POLL_S = 0.05
NS = 1e9


class PortReader:
    """The bytes from the board as they arrive, each stamped with the host's monotonic clock
    (ns) when the read that brought it returned, from a thread."""

    def __init__(self, stream):
        self.stream = stream
        self.data = bytearray()
        self._stamps: list[tuple[int, int]] = []  # (bytes so far, ns)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.error: str | None = None
        self._thread = threading.Thread(target=self._read, name="rig-bench-port", daemon=True)

    def __enter__(self) -> PortReader:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _read(self) -> None:
        try:
            while not self._stop.is_set():
                # what has arrived, or the next byte: stamped as soon as it is there
                chunk = self.stream.read(max(1, self.stream.in_waiting))
                if chunk:
                    now = time.monotonic_ns()
                    with self._lock:
                        self.data += chunk
                        self._stamps.append((len(self.data), now))
        except (OSError, serial.SerialException) as e:
            self.error = f"the port went away: {e}"

    def snapshot(self) -> tuple[bytes, np.ndarray]:
        """The bytes so far and (N, 2) stamps of each (its arrival twice: the shape of the
        emulator's tx_bytes, which the parsers take)."""
        with self._lock:
            data, stamps = bytes(self.data), list(self._stamps)
        ends = np.array([e for e, _ in stamps], np.int64)
        counts = np.diff(np.concatenate([[0], ends]))
        at = np.repeat(np.array([t for _, t in stamps], np.int64), counts)
        return data, np.column_stack([at, at])


class Estimates:
    """The firmware's estimate as it arrives: the up direction (sensor axes), yaw and position
    of each output that carries them, stamped by the host (ns)."""

    def __init__(self, port: PortReader, desc: describe.Description, where: str):
        self.port, self.desc, self.where = port, desc, where
        self.t = np.zeros(0, np.int64)
        self.up = np.zeros((0, 3))
        self.yaw = np.zeros(0)
        self.pos = np.zeros((0, 3))
        self._parsed = 0  # bytes read into outputs

    def update(self) -> None:
        if self.port.error:
            raise RigError(f"{self.where}: {self.port.error}")
        data, stamps = self.port.snapshot()
        # parsed with each byte's index as its stamp: where the next read starts
        index = np.arange(self._parsed, len(data))
        outputs, _ = foreign.read_outputs(data[self._parsed:],
                                          np.column_stack([index, index]), self.desc)
        if not outputs:
            return
        self._parsed = outputs[-1].end + 1
        t, up, yaw, pos = [], [], [], []
        for o in outputs:
            rp = foreign.roll_pitch(o.values, o.kind, self.desc)
            p = foreign.position(o.values, o.kind, self.desc)
            if rp is None and p is None:
                continue
            y = foreign.yaw_of(o.values, o.kind, self.desc)
            t.append(stamps[o.end, 1])
            up.append(foreign.up_of(*rp) if rp is not None else [np.nan] * 3)
            yaw.append(np.nan if y is None else y)
            pos.append(p if p is not None else [np.nan] * 3)
        if t:
            self.t = np.concatenate([self.t, t])
            self.up = np.vstack([self.up, up])
            self.yaw = np.concatenate([self.yaw, yaw])
            self.pos = np.vstack([self.pos, pos])

    def newest_ns(self) -> int | None:
        return int(self.t[-1]) if self.t.size else None

    def wait_first(self, timeout: float) -> int:
        """The stamp of the first output with an estimate; RigError saying what the port sent
        instead after `timeout` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.update()
            if self.t.size:
                return int(self.t[0])
            time.sleep(POLL_S)
        data, tx = self.port.snapshot()
        what, hint = foreign.seen(data, tx)
        raise RigError(f"{self.where} sent no {self.desc.protocol} output that "
                       f"{self.desc.source} reads in {timeout:g} s: it sent {what}, "
                       f"{len(data)} bytes at {self.desc.baud} baud; is that the board's "
                       f"firmware and its baud, and does the description say {hint}?")

    def wait_until(self, ns: int, what: str, condition=None, timeout: float | None = None,
                   error: type = RigError):
        """Until an output stamped at or after `ns` came (and `condition(self)` holds, if
        given, returning its value); RigError if the firmware falls silent, error(what) after
        `timeout` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self.update()
            newest = self.newest_ns()
            if newest is not None and newest >= ns:
                found = condition(self) if condition is not None else True
                if found is not None and found is not False:
                    return found
            now = time.monotonic_ns()
            if newest is not None and now - newest > SILENCE_S * NS:
                raise RigError(f"{self.where} sent no estimate for {SILENCE_S:g} s during "
                               f"'{what}'")
            if deadline is not None and time.monotonic() > deadline:
                raise error(what)
            time.sleep(POLL_S)


def _tilt_deg(up: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return analysis.tilt_error_deg(up, np.broadcast_to(ref, up.shape))


def _expected_change(profile: motion.Profile, segment: int) -> tuple[float, float, float]:
    """What one move changes: tilt (deg), heading (deg) and position (m), start to end."""
    ends = np.cumsum([s.duration for s in profile.segments])
    a = profile.evaluate(np.array([ends[segment] - profile.segments[segment].duration,
                                   ends[segment]]))
    up = a.up()
    tilt = float(analysis.tilt_error_deg(up[:1], up[1:])[0])
    heading = float(np.degrees(abs(np.unwrap(a.rpy[:, 2])[1] - a.rpy[0, 2])))
    return tilt, heading, float(np.linalg.norm(a.pos[1] - a.pos[0]))


def _moved(est: Estimates, before: int, change: tuple):
    """A test for est: the newest output's estimate differs from the one at `before` by at
    least MOVED_SHARE of the move's change (its stamp then), else None; None too if nothing
    the firmware gives can show this move (then the person's answer says it)."""
    tilt, heading, dist = change
    i0 = max(int(np.searchsorted(est.t, before, side="right")) - 1, 0)
    ref_up, ref_yaw, ref_pos = est.up[i0], est.yaw[i0], est.pos[i0]

    def test(e: Estimates):
        if tilt > 10 and not np.isnan(ref_up).any():
            if _tilt_deg(e.up[-1:], ref_up)[0] > MOVED_SHARE * tilt:
                return int(e.t[-1])
        elif heading > 10 and not np.isnan(ref_yaw):
            turned = np.degrees(abs((e.yaw[-1] - ref_yaw + np.pi) % (2 * np.pi) - np.pi))
            if turned > MOVED_SHARE * heading:
                return int(e.t[-1])
        elif dist > 0.01 and not np.isnan(ref_pos).any():
            if np.linalg.norm(e.pos[-1] - ref_pos) > MOVED_SHARE * dist:
                return int(e.t[-1])
        return None
    observable = ((tilt > 10 and not np.isnan(ref_up).any())
                  or (heading > 10 and not np.isnan(ref_yaw))
                  or (dist > 0.01 and not np.isnan(ref_pos).any()))
    return test if observable else None


def _settled(since: int):
    """A test for est: the stamp of the first window of SETTLE_WINDOW_S from `since` on over
    which the estimate stayed within SETTLE_DEG and SETTLE_M (the unit rests), else None."""
    checked = [None]  # the first window start not yet found unsteady

    def test(e: Estimates):
        i = checked[0] if checked[0] is not None else int(np.searchsorted(e.t, since))
        window = SETTLE_WINDOW_S * NS
        while i < len(e.t) and e.t[-1] - e.t[i] >= window:
            j = int(np.searchsorted(e.t, e.t[i] + window, side="right"))
            up, pos, yaw = e.up[i:j], e.pos[i:j], np.unwrap(e.yaw[i:j])
            steady = True
            if not np.isnan(up).any():
                steady &= bool(_tilt_deg(up, up[0]).max() <= SETTLE_DEG)
            if not np.isnan(yaw).any():
                steady &= bool(np.degrees(np.ptp(yaw)) <= SETTLE_DEG)
            if not np.isnan(pos).any():
                steady &= bool(np.linalg.norm(pos - pos[0], axis=1).max() <= SETTLE_M)
            if steady:
                return int(e.t[i])
            i += 1
        checked[0] = i
        return None
    return test


def perform(est: Estimates, profile: motion.Profile, steps: list, prompt,
            t0: int) -> list[float]:
    """Prompt the person through the steps after the ready one, from the first estimate
    (stamp t0, ns); the seconds each profile segment lasted as performed."""
    durations, begin, segment = [], t0, 0
    for step in steps:
        if step.kind == "still":
            prompt(step)  # a terminal counts the rest down; the rest lasts at least that
            end = max(begin + int(step.seconds * NS), time.monotonic_ns())
            est.wait_until(end, step.text)
            nominal = list(step.durations)
            nominal[-1] += (end - begin) / NS - step.seconds
            durations += nominal
            segment += len(nominal)
            begin = end
            continue
        moved_test = _moved(est, begin, _expected_change(profile, segment))
        prompt(step)  # the person answers once the unit rests at the stop
        answered = time.monotonic_ns()
        since = answered
        if moved_test is not None:
            since = est.wait_until(
                begin, f"the firmware's estimate showed no move within "
                f"{physical.MOVE_TIMEOUT_S + step.seconds:g} s of '{step.text}'", moved_test,
                physical.MOVE_TIMEOUT_S + step.seconds, FixtureNotPerformed)
        rest = est.wait_until(
            since, f"the firmware's estimate did not settle within {physical.MOVE_TIMEOUT_S:g} "
            f"s of '{step.text}'; let the fixture rest at its stop", _settled(since),
            physical.MOVE_TIMEOUT_S, FixtureNotPerformed)
        durations.append((rest - begin) / NS)
        segment += 1
        begin = rest
    return durations


def run(port: str, desc: describe.Description, profile, *, prompt=None,
        firmware=None) -> tuple[dict, str | None]:
    """Physical mode for a described firmware on the board at `port` through `profile` (a
    name, a file or a motion.Profile): (metrics, error or None). prompt(step): the person at
    the fixture (the terminal by default)."""
    prompt = prompt or physical.terminal_prompt
    if not isinstance(profile, motion.Profile):
        profile = motion.load(profile)
    steps = physical.fixture_steps(profile)  # refused before anyone is asked to do anything
    where = f"the board on {port}"
    started = time.monotonic()
    # the board resets when its port opens and many sketches calibrate at once: at rest first
    prompt(steps[0])
    try:
        stream = serial.serial_for_url(port, baudrate=desc.baud, timeout=POLL_S)
    except (OSError, serial.SerialException) as e:
        raise RigError(f"cannot open {port}: {e}; give the board's port (rig ports)") from None
    error, durations, opened = None, None, time.monotonic_ns()
    with stream, PortReader(stream) as rx:
        est = Estimates(rx, desc, where)
        t0 = est.wait_first(FIRST_OUTPUT_S)
        try:
            durations = perform(est, profile, steps[1:], prompt, t0)
        except RigError as e:
            error = str(e)
        data, tx = rx.snapshot()
    return metrics(data, tx - opened, (t0 - opened) / NS, desc, profile, durations, port=port,
                   firmware=firmware, wall_s=time.monotonic() - started), error


def metrics(data: bytes, tx: np.ndarray, t0_s: float, desc: describe.Description,
            profile: motion.Profile, durations: list | None, *, port: str, firmware,
            wall_s: float) -> dict:
    """The metrics JSON of a bench run: the outputs' estimates against the profile as
    performed (durations, s, from the first estimate, t0_s), judged at rest only; everything
    else null (no chip, no cycles on a bench). tx: each byte's stamps, ns from the port's
    opening (the board's reset)."""
    outputs, unparsed = foreign.read_outputs(data, tx, desc)
    rpy, used = foreign.attitude(outputs, desc)
    pos, with_pos = foreign.positions(outputs, desc)
    judged = sorted({id(o): o for o in used + with_pos}.values(), key=lambda o: o.first) \
        or outputs
    m = foreign.metrics_skeleton(desc, profile, outputs, unparsed, used, judged,
                                 rig=f"serial:{port}", seed=None, preset=None,
                                 firmware=firmware, hz=NS)
    m["output"]["bytes"] = len(data)
    if durations is None:
        return m
    truth = physical.performed_profile(profile, durations).truth(INTERNAL_RATE_HZ)
    m["sim"] = {"sim_s": len(truth) / INTERNAL_RATE_HZ, "wall_s": wall_s, "rtf": None}

    def at(outs):
        k = np.round((np.array([o.end for o in outs]) / NS - t0_s) * INTERNAL_RATE_HZ)
        return k.astype(np.int64), (k >= 0) & (k < len(truth))
    if used:
        k, sel = at(used)
        m["angle"], _ = foreign.judge_attitude(truth, k[sel], rpy[sel], at_rest_only=True)
    if with_pos:
        k, sel = at(with_pos)
        m["displacement"] = foreign.judge_position(truth, k[sel], pos[sel])
    return m
