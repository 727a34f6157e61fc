"""Fault injection on the emulated Uno: fault names and ids (the harness's `F` records, see
rig/sim/harness/faults.c) and the `--fault SPEC` grammar of docs/faults.md.

    SPEC  := NAME ["@" START ["-" END]] [":" VALUE]

START and END are seconds of the profile; a lasting fault with END is cleared then (a record
with value 0). Board faults before boot (`eeprom-corrupt`, `clone-whoami`) take no time.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from rig import RigError

SAMPLE_HZ = 1000  # stimulus samples per second (the chip's internal clock)

LASTING, ONESHOT, PREBOOT = "lasting", "one-shot", "before boot"


@dataclass(frozen=True)
class Kind:
    id: int
    name: str
    group: str  # sensor, link or board
    timing: str  # LASTING (cleared by value 0), ONESHOT or PREBOOT
    default: float | None  # value when the spec gives none; None: the spec must give one
    low: float
    high: float
    unit: str  # what VALUE means, for messages and docs
    integer: bool = False


KINDS = {k.name: k for k in (
    Kind(1, "nack", "sensor", LASTING, 1, 1, 1, "none (the chip NACKs its address)"),
    Kind(2, "stuck", "sensor", LASTING, 1, 1, 1, "none (output registers frozen)"),
    Kind(3, "bus-low", "sensor", LASTING, 1, 1, 1, "none (SDA held low)"),
    Kind(4, "int-stop", "sensor", LASTING, 1, 1, 1, "none (data-ready stops driving INT)"),
    Kind(5, "clone-whoami", "sensor", PREBOOT, None, 0, 255, "WHO_AM_I byte, like 0x98",
         integer=True),
    Kind(6, "saturate", "sensor", LASTING, 32, 1e-3, 1000, "g added to each accel axis"),
    Kind(7, "temp-step", "sensor", LASTING, None, -200, 200, "degrees C added to the die"),
    Kind(8, "bit-errors", "link", LASTING, None, 1e-9, 1, "bit error rate (per bit)"),
    Kind(9, "drop-bytes", "link", LASTING, None, 1e-9, 1, "probability a byte is dropped"),
    Kind(10, "garbage", "link", ONESHOT, 200, 1, 100_000, "random bytes sent to the host",
         integer=True),
    Kind(11, "flood", "link", ONESHOT, 2000, 1, 100_000, "random bytes sent to the firmware",
         integer=True),
    Kind(12, "wdt-reset", "board", ONESHOT, 1, 1, 1, "none (a watchdog reset)"),
    Kind(13, "ext-reset", "board", ONESHOT, 1, 1, 1, "none (the reset pin)"),
    Kind(14, "brownout", "board", ONESHOT, 1, 1, 1, "none (a brown-out reset)"),
    Kind(15, "eeprom-corrupt", "board", PREBOOT, 4, 1, 1024, "bytes with one bit flipped",
         integer=True),
    Kind(16, "bus-slow", "sensor", LASTING, 2, 1, 100, "times as long an SCL period",
         integer=True),
)}
BY_ID = {k.id: k for k in KINDS.values()}

_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?inf|nan"
_TIMES = re.compile(rf"(?P<start>{_NUMBER})(?:-(?P<end>{_NUMBER}))?", re.IGNORECASE)
_NAME = re.compile(r"[a-z][a-z0-9-]*")


@dataclass(frozen=True)
class Fault:
    """One parsed --fault SPEC."""

    spec: str
    kind: Kind
    start_s: float | None  # None: before boot
    end_s: float | None
    value: float

    @property
    def name(self) -> str:
        return self.kind.name

    def records(self, offset_s: float = 0.0) -> list[tuple[int, int, float]]:
        """(sample index, fault id, value) records; the profile starts offset_s into the run."""
        if self.start_s is None:
            return [(0, self.kind.id, self.value)]
        out = [(_index(self.start_s + offset_s), self.kind.id, self.value)]
        if self.end_s is not None:
            out.append((_index(self.end_s + offset_s), self.kind.id, 0.0))
        return out


def _index(t_s: float) -> int:
    return int(round(t_s * SAMPLE_HZ))


def _fail(spec: str, why: str) -> RigError:
    return RigError(f"--fault {spec!r}: {why} (see docs/faults.md)")


def _seconds(spec: str, text: str, what: str) -> float:
    try:
        t = float(text)
    except ValueError:
        raise _fail(spec, f"{what} {text!r} is not a number of seconds") from None
    if not math.isfinite(t) or t < 0:
        raise _fail(spec, f"{what} {text!r} must be a finite time of 0 s or more")
    return t


def _value(spec: str, kind: Kind, text: str) -> float:
    try:
        v = float(int(text, 0)) if kind.integer else float(text)
    except ValueError:
        want = "an integer" if kind.integer else "a number"
        raise _fail(spec, f"value {text!r} is not {want} ({kind.unit})") from None
    if not (kind.low <= v <= kind.high):
        raise _fail(spec, f"value {text} is outside {kind.low:g}..{kind.high:g} ({kind.unit})")
    return v


def _times(spec: str, text: str) -> tuple[str, str | None]:
    """START[-END] as texts: numbers may carry a sign or an exponent (1e-3), so the dash
    between the two is the one a number cannot hold."""
    if not text:
        raise _fail(spec, "is not NAME[@START[-END]][:VALUE], like nack@2.0-2.5")
    m = _TIMES.fullmatch(text)
    if m:
        return m["start"], m["end"]
    cut = re.search(r"(?<=[^eE+-])-", text)  # not a number: split where START can end
    return (text, None) if cut is None else (text[:cut.start()], text[cut.end():])


def parse(spec: str) -> Fault:
    """One SPEC as a Fault; RigError (one sentence naming the spec) if it is malformed."""
    head, colon, value_text = spec.strip().partition(":")
    name, at, times = head.partition("@")
    name = name.strip().lower()
    if not _NAME.fullmatch(name):
        raise _fail(spec, "is not NAME[@START[-END]][:VALUE], like nack@2.0-2.5")
    kind = KINDS.get(name) or KINDS.get(name.removeprefix("i2c-"))  # "I2C-NACK" is a nack
    if kind is None:
        raise _fail(spec, f"unknown fault {name!r}; known: {', '.join(KINDS)}")
    start = end = None
    if kind.timing == PREBOOT:
        if at:
            raise _fail(spec, f"{kind.name} happens before boot and takes no @time")
    else:
        if not at:
            raise _fail(spec, f"{kind.name} needs a start time, like {kind.name}@2.0")
        start_text, end_text = _times(spec, times.strip())
        start = _seconds(spec, start_text, "start")
        if end_text is not None:
            if kind.timing != LASTING:
                raise _fail(spec, f"{kind.name} is a one-shot fault and takes no end time")
            end = _seconds(spec, end_text, "end")
            if end <= start:
                raise _fail(spec, f"end {end_text} s is not after start {start_text} s")
    if not colon:
        if kind.default is None:
            raise _fail(spec, f"{kind.name} needs a value: {kind.unit}")
        value = float(kind.default)
    else:
        if kind.low == kind.high:
            raise _fail(spec, f"{kind.name} takes no value")
        value = _value(spec, kind, value_text.strip())
    return Fault(spec, kind, start, end, value)


def parse_all(specs, offset_s: float = 0.0, duration_s: float | None = None
              ) -> list[tuple[int, int, float]]:
    """Every SPEC's records, sorted by sample; a fault starting after the profile's end
    (duration_s) is an error."""
    records = []
    for spec in specs:
        f = parse(spec)
        if duration_s is not None and f.start_s is not None and f.start_s >= duration_s:
            raise _fail(spec, f"starts at {f.start_s:g} s, after the profile's end "
                        f"({duration_s:g} s)")
        records += f.records(offset_s)
    return sorted(records)


# ---- what the host makes of a faulted run ------------------------------------------------

LINK_TOLERANCE = 0.05
"""Fraction of the firmware's frames a run may lose to link faults and still complete."""

_FLAG_OVERRUN, _FLAG_SENSOR_FAULT, _FLAG_SATURATED = 1, 16, 32
_CYCLES_PER_SAMPLE = 16_000
_RESET_CAUSES = {1: "power-on", 2: "external", 4: "brown-out", 8: "watchdog"}


def reset_cause(mcusr: int) -> str:
    """MCUSR bits at boot as a word: the highest-priority reset source set."""
    for bit in (8, 4, 2, 1):
        if mcusr & bit:
            return _RESET_CAUSES[bit]
    return "unknown"


def message_cycles(messages: list, tx) -> list[int]:
    """The simulated cycle by which each message had been handed to the host, from the
    harness's `tx` events (cycle, bytes so far) and where each frame ended in the received
    stream (rig.mavlink.link.Parser): exact whatever frames a link fault corrupted; faults that add
    or remove bytes shift it by those bytes."""
    ends = np.array([m._stream_end for m in messages])
    if not len(tx):
        return [0] * len(messages)
    at = np.searchsorted(tx[:, 1], ends).clip(max=len(tx) - 1)
    return tx[at, 0].tolist()


def _applied(capture, fault: Fault, offset_s: float) -> int:
    """Cycle at which the harness applied the fault: at the start of the stimulus chunk that
    holds its time, so the last record of it at or before that time."""
    index, fid, value = fault.records(offset_s)[0]
    found = [c for c, i, v in capture.events.faults
             if i == fid and v == value and c <= index * _CYCLES_PER_SAMPLE]
    return found[-1] if found else index * _CYCLES_PER_SAMPLE


def _window(capture, start_cycle: int) -> list[tuple]:
    """(message, cycle) of the messages sent from start_cycle until the stimulus ended (after
    it, the chip has no more samples and the firmware rightly reports that data-ready
    stopped)."""
    end = len(capture.truth) * _CYCLES_PER_SAMPLE
    cycles = message_cycles(capture.messages, capture.events.tx)
    return [(m, c) for m, c in zip(capture.messages, cycles, strict=True)
            if start_cycle < c <= end]


def _first(after: list[tuple], match) -> tuple | None:
    return next(((m, c) for m, c in after if match(m)), None)


def _sensor_report(fault: Fault, after: list[tuple]) -> tuple[str, int] | None:
    """What the firmware said about a sensor fault after it began, and the cycle by which it
    had said it; or None."""
    # (not "MPU6050 recovered": that ends an earlier fault)
    text = _first(after, lambda m: m.get_type() == "STATUSTEXT"
                  and m.text.startswith(("MPU6050 fault", "MPU6050 WHO_AM_I")))

    def flagged(bit):
        return _first(after, lambda m: m.get_type() == "RIG_SAMPLE" and m.flags & bit)
    if fault.name == "saturate":
        said, what = flagged(_FLAG_SATURATED), "saturated samples (RIG_SAMPLE flag)"
    elif fault.name == "bus-slow" and not text:   # a loop behind, not a sensor fault
        said, what = flagged(_FLAG_OVERRUN), "samples read late (RIG_SAMPLE OVERRUN flag)"
    elif text:
        said, what = text, repr(text[0].text)
    else:
        said, what = flagged(_FLAG_SENSOR_FAULT), "a sensor fault (RIG_SAMPLE flag)"
    return None if said is None else (what, said[1])


def run_error(capture, faults: list[Fault], offset_s: float) -> str | None:
    """The error that ends a faulted run, naming the fault and what the firmware did, or None
    when only tolerable link faults were injected. `offset_s`: the profile's start in the run."""
    m_boots = capture.of_type("RIG_BOOT_INFO")
    reasons = []
    for f in faults:
        if f.kind.group == "sensor" and f.name != "clone-whoami":
            applied = _applied(capture, f, offset_s)
            said = _sensor_report(f, _window(capture, applied))
            reasons.append(f"fault {f.spec}: " + (
                f"the firmware reported {said[0]}, "
                f"{(said[1] - applied) / _CYCLES_PER_SAMPLE:.1f} ms after it began"
                if said else "the firmware did not report it"))
        elif f.name == "clone-whoami":
            seen = [b.who_am_i for b in m_boots]
            texts = [m.text for m in capture.of_type("STATUSTEXT") if "WHO_AM_I" in m.text]
            reasons.append(f"fault {f.spec}: " + (
                f"the firmware reported {texts[0]!r}" if texts else
                f"the firmware did not report it (boot info WHO_AM_I {seen})"))
        elif f.name == "eeprom-corrupt":
            state = m_boots[0].eeprom_state if m_boots else None
            reasons.append(f"fault {f.spec}: " + (
                "the firmware found its EEPROM record corrupt and booted with defaults"
                if state == 2 else f"the firmware did not notice it (eeprom_state {state})"))
        elif f.kind.group == "board":
            firsts = {m_boots[0].boot_count} if m_boots else set()
            again = [b for b in m_boots if b.boot_count not in firsts]
            reasons.append(f"fault {f.spec}: " + (
                f"the firmware restarted (boot {again[0].boot_count}, reset cause "
                f"{reset_cause(again[0].reset_cause)}); samples after it are not part of the "
                "run" if again else "the firmware did not restart"))
    link_faults = [f for f in faults if f.kind.group == "link"]
    if link_faults:
        stats = capture.link
        sent = stats["frames"] + stats["lost"]
        share = stats["lost"] / sent if sent else 1.0
        if share > LINK_TOLERANCE or not sent:
            names = ", ".join(f.spec for f in link_faults)
            reasons.append(f"fault {names}: {stats['lost']} of {sent} frames lost "
                           f"({share:.1%}), beyond the {LINK_TOLERANCE:.0%} a run tolerates")
    return "; ".join(reasons) or None


def summary(capture, faults: list[Fault], offset_s: float) -> list[dict]:
    """The metrics JSON's `faults` block: each fault as injected, with when the harness applied
    it (simulated seconds of the profile); a link fault with the link's losses."""
    applied: dict = {}
    if capture.events is not None:
        for cycle, fid, _ in capture.events.faults:
            applied.setdefault(fid, []).append(cycle / 16e6 - offset_s)
    out = []
    link = capture.link
    for f in faults:
        entry = {"spec": f.spec, "name": f.name, "group": f.kind.group,
                 "start_s": f.start_s, "end_s": f.end_s, "value": f.value,
                 "applied_s": applied.get(f.kind.id)}
        if f.kind.group == "link":  # how much the run lost, said beside the fault
            entry.update(frames_lost=link["lost"], frames_rejected=link["crc_errors"]
                         + link["unknown"], bytes_discarded=link["bytes_discarded"])
        out.append(entry)
    return out
