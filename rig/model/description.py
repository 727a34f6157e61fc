"""Firmware descriptions: how rig reads a firmware it did not write (docs/any-firmware.md).

A description is a TOML file with an `[output]` table (what the firmware sends on its UART and
how to read it), optionally `[probes]` (variables the emulator reads from its memory),
`[[send]]` (bytes to send it at simulated times) and `[calibration]` (the residuals the chip's
side is judged with). Every problem is one RigError sentence naming the file, the key and the
fix. Our own firmware's description is firmware/ins.toml. (rig.procedures.foreign reads a
firmware by it.)
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rig import RigError
from rig.paths import FIRMWARE_DESCRIPTION, no_unknown_keys

OURS = FIRMWARE_DESCRIPTION

PROTOCOLS = ("rig", "mavlink", "text")
SEPARATORS = {"whitespace": None, ",": ",", ";": ";", "\t": "\t"}
UNITS = ("degrees", "radians")
MAVLINK_MESSAGES = ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
"""Messages whose fields give roll/pitch (ATTITUDE: roll, pitch, yaw; ATTITUDE_QUATERNION: q1..q4)
or position (LOCAL_POSITION_NED: x, y, z)."""
PROBE_NAMES = ("roll", "pitch", "yaw")
_NAME = re.compile(r"-?[A-Za-z_][\w.]*")
_PIN = re.compile(r"[B-D][0-7]")


@dataclass(frozen=True)
class Field:
    """A value of the output by name; negate: the description's "-name"."""

    name: str
    negate: bool = False


@dataclass(frozen=True)
class Send:
    at_s: float
    data: bytes


@dataclass
class Description:
    source: str
    protocol: str
    baud: int = 115200
    separator: str | None = None
    """Text fields split at this character, or at runs of spaces and tabs (None)."""
    columns: list[str] = field(default_factory=list)
    roll: Field | None = None
    pitch: Field | None = None
    yaw: Field | None = None
    """Judged only where declared (a MAVLink firmware names ATTITUDE's field too: without a
    magnetometer many send a yaw of 0), relative to its first value."""
    quaternion: list[Field] | None = None
    """w, x, y, z (text columns); a MAVLink ATTITUDE_QUATERNION gives its own."""
    position: list[Field] | None = None
    """x, y, z in metres, the navigation frame (x along the rail, z up)."""
    radians: bool = False
    sample_pin: str | None = None
    """The pin (e.g. "B5") the firmware toggles once per sample it has processed, if it has
    one: the emulator times each edge against the sample's data-ready (compute latency)."""
    probes: dict[str, str] = field(default_factory=dict)
    """roll/pitch/yaw -> the symbol of a float variable, in the unit of `units`."""
    send: list[Send] = field(default_factory=list)
    residual_accel_mg_max: float = 2.0
    residual_gyro_dps_max: float = 0.1

    @property
    def reads_attitude(self) -> bool:
        return bool((self.roll and self.pitch) or self.quaternion or
                    ("roll" in self.probes and "pitch" in self.probes) or
                    self.protocol == "mavlink")


def load(path) -> Description:
    """Read and check a description file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise RigError(f"cannot read the firmware description {path}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigError(f"{path}: not valid TOML ({exc}); fix the line it names") from None
    return from_dict(data, str(path))


def _field(value, where: str, columns: list[str] | None) -> Field:
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise RigError(f"{where} = {value!r}: give a field name, \"-name\" to negate it")
    f = Field(value.lstrip("-"), value.startswith("-"))
    if columns is not None and f.name not in columns:
        raise RigError(f"{where} = {value!r}: no column {f.name!r} in [output] columns "
                       f"{columns}; name one of them")
    return f


def _fields(value, where: str, n: int, columns) -> list[Field]:
    if not isinstance(value, list) or len(value) != n:
        raise RigError(f"{where}: give a list of {n} field names")
    return [_field(v, f"{where}[{i}]", columns) for i, v in enumerate(value)]


def from_dict(data: dict, source: str = "<description>") -> Description:
    no_unknown_keys(data, {"output", "probes", "send", "calibration"}, source)
    out = data.get("output")
    if not isinstance(out, dict):
        raise RigError(f"{source}: no [output] table; say at least protocol = \"text\", "
                       "\"mavlink\" or \"rig\"")
    where = f"{source} [output]"
    no_unknown_keys(out, {"protocol", "baud", "separator", "columns", "roll", "pitch", "yaw",
                   "quaternion", "position", "units", "sample_pin"}, where)
    protocol = out.get("protocol")
    if protocol not in PROTOCOLS:
        raise RigError(f"{where} protocol = {protocol!r}: give one of {', '.join(PROTOCOLS)}")
    d = Description(source=source, protocol=protocol)
    baud = out.get("baud", 115200)
    if not isinstance(baud, int) or isinstance(baud, bool) or not 300 <= baud <= 2_000_000:
        raise RigError(f"{where} baud = {baud!r}: give the firmware's baud rate, e.g. 115200")
    d.baud = baud
    units = out.get("units", "degrees")
    if units not in UNITS:
        raise RigError(f"{where} units = {units!r}: give \"degrees\" or \"radians\"")
    d.radians = units == "radians"
    pin = out.get("sample_pin")
    if pin is not None and not (isinstance(pin, str) and _PIN.fullmatch(pin)):
        raise RigError(f"{where} sample_pin = {pin!r}: give a port pin such as \"B0\"")
    d.sample_pin = pin

    columns = None
    if protocol == "text":
        sep = out.get("separator", "whitespace")
        if sep not in SEPARATORS:
            raise RigError(f"{where} separator = {sep!r}: give \"whitespace\", \",\", \";\" "
                           "or \"\\t\"")
        d.separator = SEPARATORS[sep]
        columns = out.get("columns")
        if (not isinstance(columns, list) or not columns or
                not all(isinstance(c, str) and re.fullmatch(r"[A-Za-z_]\w*", c) for c in columns)):
            raise RigError(f"{where} columns: give the names of a line's fields in order, "
                           "e.g. [\"roll\", \"pitch\"]")
        if len(set(columns)) != len(columns):
            raise RigError(f"{where} columns {columns}: each name once")
        d.columns = columns
    else:
        for key in ("separator", "columns"):
            if key in out:
                raise RigError(f"{where} {key}: only protocol = \"text\" has {key}; remove it")
    for key in ("roll", "pitch", "yaw"):
        if key in out:
            if protocol == "rig":
                raise RigError(f"{where} {key}: rig's own protocol names its fields; remove it")
            setattr(d, key, _field(out[key], f"{where} {key}", columns))
    if "quaternion" in out:
        if protocol != "text":
            raise RigError(f"{where} quaternion: only text columns need naming; a MAVLink "
                           "ATTITUDE_QUATERNION is read as it is")
        d.quaternion = _fields(out["quaternion"], f"{where} quaternion", 4, columns)
    if "position" in out:
        if protocol != "text":
            raise RigError(f"{where} position: only text columns need naming; a MAVLink "
                           "LOCAL_POSITION_NED is read as it is")
        d.position = _fields(out["position"], f"{where} position", 3, columns)
    if protocol == "mavlink":
        d.roll = d.roll or Field("roll")
        d.pitch = d.pitch or Field("pitch")
    if protocol == "text" and bool(d.roll) != bool(d.pitch):
        raise RigError(f"{where}: name both roll and pitch, or neither")

    probes = data.get("probes", {})
    if not isinstance(probes, dict):
        raise RigError(f"{source} [probes]: a table of name = \"symbol\"")
    no_unknown_keys(probes, set(PROBE_NAMES), f"{source} [probes]")
    for key, symbol in probes.items():
        if not isinstance(symbol, str) or not re.fullmatch(r"[A-Za-z_][\w.\[\]]*", symbol):
            raise RigError(f"{source} [probes] {key} = {symbol!r}: give the name of a float "
                           "variable of the firmware")
    if ("roll" in probes) != ("pitch" in probes):
        raise RigError(f"{source} [probes]: name both roll and pitch, or neither")
    d.probes = dict(probes)

    sends = data.get("send", [])
    if not isinstance(sends, list):
        raise RigError(f"{source} send: write it as [[send]] tables (at_s, text)")
    for i, s in enumerate(sends):
        w = f"{source} [[send]] #{i + 1}"
        if not isinstance(s, dict):
            raise RigError(f"{w}: a table with at_s and text")
        no_unknown_keys(s, {"at_s", "text"}, w)
        at = s.get("at_s")
        if not isinstance(at, (int, float)) or isinstance(at, bool) or not \
                (math.isfinite(at) and at >= 0):
            raise RigError(f"{w} at_s = {at!r}: give the simulated time in seconds (>= 0)")
        text = s.get("text")
        if not isinstance(text, str) or not text:
            raise RigError(f"{w} text: give the characters to send, e.g. \"x\" or \"\\n\"")
        d.send.append(Send(float(at), text.encode()))
    d.send.sort(key=lambda s: s.at_s)

    cal = data.get("calibration", {})
    if not isinstance(cal, dict):
        raise RigError(f"{source} [calibration]: a table of limits")
    no_unknown_keys(cal, {"residual_accel_mg_max", "residual_gyro_dps_max"},
                    f"{source} [calibration]")
    for key in cal:
        v = cal[key]
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v > 0:
            raise RigError(f"{source} [calibration] {key} = {v!r}: give a positive number")
        setattr(d, key, float(v))

    if protocol != "rig" and not (d.reads_attitude or d.position):
        raise RigError(f"{source}: nothing to judge: name roll and pitch (or quaternion, or "
                       "position) in [output], or roll and pitch in [probes]")
    return d
