"""Motion profiles and their exact ground truth.

A profile (fixtures/profiles/*.toml, format in docs/profiles.md) is a list of segments with
closed-form min-jerk shapes and exact durations, so truth at any instant is a formula, not an
integration. Frames:

- navigation frame: ENU-like, x along the rail (east), y north, z up; gravity is (0, 0, -g),
  so a flat still sensor reads specific force (0, 0, +g), the MPU6050's "az = +1 g" convention.
- sensor frame: the MPU6050's x, y, z axes. The fixture (carriage or tilt table) carries the
  sensor through an optional mount misalignment.
- attitude: unit quaternion (w, x, y, z) rotating sensor-frame vectors into the navigation
  frame; roll/pitch/yaw are Z-Y-X Euler angles of that rotation (R = Rz(yaw) Ry(pitch) Rx(roll)).
  A still sensor at pitch θ reads ax = -g sin θ, az = g cos θ, and at roll φ reads
  ay = g sin φ, az = g cos φ: the firmware's atan2(-ax, az) and atan2(ay, az).

Position is the sensor's (rotations turn the fixture about the sensor's origin: no lever arm).
Earth rotation (15 °/h) is not modelled: it is far below the gyro's bias tolerance.
"""

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig import RigError, paths
from rig.paths import no_unknown_keys

STANDARD_GRAVITY = 9.80665
DEFAULT_TEMPERATURE_C = 25.0

# The 1.5 m rail: the carriage is 0.1 m long and each end stop takes 0.05 m, so the sensor's
# origin can travel 1.5 - 0.1 - 2 * 0.05 = 1.3 m. Every translation runs on the rail.
RAIL_LENGTH_M = 1.5
RAIL_USABLE_M = 1.3
# Hand-driven fixtures: beyond these the profile cannot be performed (or measured) as written.
MAX_ACCEL = 2 * STANDARD_GRAVITY  # m/s², peak translational acceleration
MAX_JERK = 200.0  # m/s³, peak translational jerk
MAX_RATE_DPS = 1000.0  # °/s, peak angular rate (half the gyro's widest range)
MAX_ANGULAR_ACCEL_DPS2 = 10000.0  # °/s²
MAX_SEGMENT_S = 86400.0  # one segment at most a day: a typo guard, not physics

# Min-jerk shape s(u) = 10u³ - 15u⁴ + 6u⁵ on u in [0, 1] and its peaks.
MIN_JERK_PEAK_VEL = 1.875  # max s'(u), at u = 1/2
MIN_JERK_PEAK_ACC = 10 / math.sqrt(3)  # max |s''(u)|, at u = 1/2 ± sqrt(3)/6
MIN_JERK_PEAK_JERK = 60.0  # max |s'''(u)|, at u = 0 and 1

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
_SEGMENT_KEYS = {
    "still": {"type", "duration", "temperature"},
    "hold": {"type", "duration", "temperature"},
    "translate": {"type", "axis", "distance", "duration", "temperature"},
    "rotate": {"type", "axis", "angle", "duration", "frame", "temperature"},
}
_PROFILE_KEYS = {"name", "description", "gravity", "temperature", "attitude", "mount",
                 "segments"}
_ANGLE_KEYS = {"roll", "pitch", "yaw"}


def _min_jerk(u: np.ndarray):
    """s, s', s'' of the min-jerk shape at u in [0, 1] (Horner form: exact at u = 0 and 1)."""
    s = u * u * u * (10.0 + u * (-15.0 + u * 6.0))
    ds = u * u * (30.0 + u * (-60.0 + u * 30.0))
    dds = u * (60.0 + u * (-180.0 + u * 120.0))
    return s, ds, dds


def _libm(fn, *args: np.ndarray) -> np.ndarray:
    """fn from math applied elementwise.

    Why not numpy's ufuncs: numpy picks SIMD sin/cos/atan2 per CPU, which can differ in the
    last bit, and truth and sensor output must be the same bits on every machine.
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
    values = [fn(*v) for v in zip(*(a.ravel().tolist() for a in arrays), strict=True)]
    return np.array(values, dtype=float).reshape(arrays[0].shape)


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q of (..., 4) arrays (w, x, y, z)."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, dtype=float), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors v by unit quaternions q: v' = q v q*."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    # v' = v + 2w (u x v) + 2 u x (u x v), written out so no BLAS kernel is involved
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([
        a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
        a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
        a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
    ], axis=-1)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion of R = Rz(yaw) Ry(pitch) Rx(roll), angles in radians."""
    def about(axis, angle):
        return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * c for c in _AXES[axis])])
    return quat_multiply(quat_multiply(about("z", yaw), about("y", pitch)), about("x", roll))


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw in radians (Z-Y-X) of (..., 4) unit quaternions."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    roll = _libm(math.atan2, 2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = _libm(math.asin, np.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = _libm(math.atan2, 2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


@dataclass
class Truth:
    """Ground truth at a run of sample instants (one row per sample).

    index: (N,) int64 sample number; t: (N,) s since the profile's start.
    pos, vel, acc: (N, 3) m, m/s, m/s², navigation frame (x along the rail, z up).
    quat: (N, 4) w, x, y, z, sensor -> navigation, continuous in time (after a full turn it
    may be the equivalent -q). rpy: (N, 3) roll, pitch, yaw, rad (roll and yaw are arbitrary
    near pitch ±90°: measure tilt with up()).
    rate: (N, 3) rad/s, angular rate of the sensor, sensor axes.
    specific_force: (N, 3) m/s², acc minus gravity, sensor axes (flat and still: (0, 0, +g)).
    temperature: (N,) °C. segment: (N,) index into Profile.segments.
    """

    index: np.ndarray
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    quat: np.ndarray
    rpy: np.ndarray
    rate: np.ndarray
    specific_force: np.ndarray
    temperature: np.ndarray
    segment: np.ndarray

    def __len__(self):
        return len(self.t)

    def up(self) -> np.ndarray:
        """(N, 3) the navigation frame's up direction in sensor axes (a tilt reference)."""
        return quat_rotate(quat_conjugate(self.quat), np.array([0.0, 0.0, 1.0]))


@dataclass(frozen=True)
class Segment:
    """One validated segment. kind: still, translate or rotate (hold is a still).

    axis: unit vector (translate: navigation frame; rotate: `frame`'s axis).
    amount: distance in m (translate) or angle in rad (rotate); 0 for still.
    temperature: °C reached at the segment's end (linear ramp from its start value).
    """

    kind: str
    duration: float
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    amount: float = 0.0
    frame: str = "nav"
    temperature: float | None = None


class Profile:
    """A loaded, validated profile. Build with load() or from_dict()."""

    def __init__(self, name: str, segments: list[Segment], *, description: str = "",
                 gravity: float = STANDARD_GRAVITY, temperature: float = DEFAULT_TEMPERATURE_C,
                 attitude: np.ndarray | None = None, mount: np.ndarray | None = None):
        self.name = name
        self.description = description
        self.segments = segments
        self.gravity = gravity
        identity = np.array([1.0, 0.0, 0.0, 0.0])
        self.attitude = identity if attitude is None else attitude  # of the fixture, at t = 0
        self.mount = identity if mount is None else mount  # fixture -> sensor
        self._boundaries(temperature)

    def _boundaries(self, temperature: float):
        """State at each segment's start, so evaluation is closed form in every segment."""
        starts, positions, attitudes, temperatures = [0.0], [np.zeros(3)], [self.attitude], \
            [temperature]
        for seg in self.segments:
            pos, q, temp = positions[-1], attitudes[-1], temperatures[-1]
            axis = np.array(seg.axis)
            if seg.kind == "translate":
                pos = pos + axis * seg.amount
            elif seg.kind == "rotate":
                q = self._rotated(q, axis, np.array([seg.amount]), seg.frame)[0]
            starts.append(starts[-1] + seg.duration)
            positions.append(pos)
            attitudes.append(q)
            temperatures.append(temp if seg.temperature is None else seg.temperature)
        self._starts = np.array(starts)
        self._positions = np.array(positions)
        self._attitudes = np.array(attitudes)
        self._temperatures = np.array(temperatures)

    @staticmethod
    def _rotated(q0: np.ndarray, axis: np.ndarray, angle: np.ndarray, frame: str) -> np.ndarray:
        s, c = _libm(math.sin, angle / 2), _libm(math.cos, angle / 2)
        turn = np.column_stack([c, s[:, None] * axis])
        # about a fixed fixture axis the turn applies on the navigation side, about a body
        # axis on the sensor side
        return quat_multiply(turn, q0) if frame == "nav" else quat_multiply(q0, turn)

    @property
    def duration(self) -> float:
        return float(self._starts[-1])

    def samples(self, rate_hz: float) -> int:
        """Number of samples at rate_hz: instants k / rate_hz inside [0, duration)."""
        return math.ceil(self.duration * rate_hz - 1e-9)

    def evaluate(self, t, index=None) -> Truth:
        """Truth at arbitrary instants t (s). Before 0 and after the end the fixture rests."""
        t = np.asarray(t, dtype=float).reshape(-1)
        n = len(t)
        index = np.arange(n, dtype=np.int64) if index is None else np.asarray(index, np.int64)
        seg_of = np.clip(np.searchsorted(self._starts, t, side="right") - 1,
                         0, len(self.segments) - 1)
        pos = self._positions[seg_of].copy()
        vel = np.zeros((n, 3))
        acc = np.zeros((n, 3))
        quat = self._attitudes[seg_of].copy()
        rate_fixture = np.zeros((n, 3))
        temp = np.empty(n)
        for i in np.unique(seg_of).tolist():
            seg = self.segments[i]
            sel = np.flatnonzero(seg_of == i)
            u = np.clip((t[sel] - self._starts[i]) / seg.duration, 0.0, 1.0)
            t0, t1 = self._temperatures[i], self._temperatures[i + 1]
            temp[sel] = t0 + (t1 - t0) * u
            if seg.kind == "still":
                continue
            s, ds, dds = _min_jerk(u)
            axis = np.array(seg.axis)
            big_t = seg.duration
            if seg.kind == "translate":
                pos[sel] += np.outer(s, axis) * seg.amount
                vel[sel] = np.outer(ds, axis) * (seg.amount / big_t)
                acc[sel] = np.outer(dds, axis) * (seg.amount / big_t**2)
            else:
                quat[sel] = self._rotated(self._attitudes[i], axis, s * seg.amount, seg.frame)
                # a turn about a fixed axis keeps that axis fixed, so in body axes it is the
                # start attitude's view of it
                body_axis = axis if seg.frame == "body" else quat_rotate(
                    quat_conjugate(self._attitudes[i]), axis)
                rate_fixture[sel] = np.outer(ds, body_axis) * (seg.amount / big_t)
        quat_sensor = quat_multiply(quat, self.mount)
        rate = quat_rotate(quat_conjugate(self.mount), rate_fixture)
        gravity = np.array([0.0, 0.0, -self.gravity])
        specific_force = quat_rotate(quat_conjugate(quat_sensor), acc - gravity)
        return Truth(index=index, t=t, pos=pos, vel=vel, acc=acc, quat=quat_sensor,
                     rpy=euler_from_quat(quat_sensor), rate=rate,
                     specific_force=specific_force, temperature=temp, segment=seg_of)

    def truth(self, rate_hz: float = 1000) -> Truth:
        """Truth on the nominal grid t_k = k / rate_hz over the whole profile."""
        n = self.samples(rate_hz)
        k = np.arange(n, dtype=np.int64)
        return self.evaluate(k / rate_hz, k)

    def truth_chunks(self, rate_hz: float = 1000, chunk: int = 1000) -> Iterator[Truth]:
        """The same truth as truth(rate_hz), in consecutive pieces of at most `chunk` samples."""
        if chunk < 1:
            raise RigError(f"truth chunk size {chunk} must be at least 1 sample")
        n = self.samples(rate_hz)
        for start in range(0, n, chunk):
            k = np.arange(start, min(start + chunk, n), dtype=np.int64)
            yield self.evaluate(k / rate_hz, k)


# ---- loading and validation -------------------------------------------------------------

def load(name_or_path: str | Path) -> Profile:
    """A built-in profile by name (fixtures/profiles/NAME.toml) or a TOML file by path."""
    data, path = paths.load_fixture(name_or_path, paths.PROFILES, "profile",
                                    hint="; see docs/profiles.md")
    return from_dict(data, source=str(path), name=path.stem)


def builtin_names() -> list[str]:
    return sorted(p.stem for p in paths.PROFILES.glob("*.toml"))


def from_dict(data, source: str = "<profile>", name: str | None = None) -> Profile:
    """Validate a parsed profile; every problem is a RigError naming source, segment and key."""
    if not isinstance(data, dict):
        raise RigError(f"{source}: a profile is a table of keys, got {type(data).__name__}")
    no_unknown_keys(data, _PROFILE_KEYS, source)
    where = source
    gravity = _number(data, "gravity", where, default=STANDARD_GRAVITY, low=9.7, high=9.9)
    temperature = _number(data, "temperature", where, default=DEFAULT_TEMPERATURE_C,
                          low=-40.0, high=85.0)
    attitude = _angles(data, "attitude", where, limit=180.0)
    mount = _angles(data, "mount", where, limit=10.0)
    segments_data = data.get("segments")
    if not isinstance(segments_data, list) or not segments_data:
        raise RigError(f"{source}: needs a non-empty list of [[segments]]; "
                       "see docs/profiles.md")
    segments = [_segment(raw, f"{source}: segment {i}", i)
                for i, raw in enumerate(segments_data)]
    profile_name = data.get("name", name or "profile")
    description = data.get("description", "")
    for key, value in (("name", profile_name), ("description", description)):
        if not isinstance(value, str):
            raise RigError(f"{source}: `{key}` must be a string")
    profile = Profile(profile_name, segments, description=description, gravity=gravity,
                      temperature=temperature, attitude=attitude, mount=mount)
    _check_rail(profile, source)
    return profile




def _number(table: dict, key: str, where: str, *, default=None, low=-math.inf,
            high=math.inf) -> float:
    if key not in table:
        if default is None:
            raise RigError(f"{where}: missing `{key}`")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RigError(f"{where}: `{key}` must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise RigError(f"{where}: `{key}` = {value!r} must be a finite number")
    if not low <= value <= high:
        raise RigError(f"{where}: `{key}` = {value!r} is outside {low:g}..{high:g}")
    return value


def _angles(data: dict, key: str, where: str, limit: float) -> np.ndarray | None:
    if key not in data:
        return None
    table = data[key]
    if not isinstance(table, dict):
        raise RigError(f"{where}: `{key}` must be a table with roll, pitch, yaw in degrees")
    no_unknown_keys(table, _ANGLE_KEYS, f"{where}: [{key}]")
    r, p, y = (math.radians(_number(table, a, f"{where}: [{key}]", default=0.0,
                                    low=-limit, high=limit)) for a in ("roll", "pitch", "yaw"))
    return quat_from_euler(r, p, y)


def _axis(raw: dict, where: str) -> tuple[float, float, float]:
    if "axis" not in raw:
        raise RigError(f"{where}: missing `axis` (\"x\", \"-y\", ... or [x, y, z])")
    value = raw["axis"]
    if isinstance(value, str):
        sign = -1.0 if value.startswith("-") else 1.0
        base = _AXES.get(value.lstrip("+-"))
        if base is None or value.count("-") + value.count("+") > 1:
            raise RigError(f"{where}: `axis` = {value!r}; use x, y, z, -x, -y, -z or [x, y, z]")
        return tuple(sign * c for c in base)
    if isinstance(value, list) and len(value) == 3 and all(
            isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c)
            and abs(c) <= 1e6 for c in value):
        norm = math.sqrt(sum(float(c) * float(c) for c in value))
        if norm > 1e-6:
            return tuple(float(c) / norm for c in value)
    raise RigError(f"{where}: `axis` = {value!r}; use x, y, z, -x, -y, -z or a non-zero "
                   "[x, y, z] of numbers")


def _segment(raw, where: str, index: int) -> Segment:
    if not isinstance(raw, dict):
        raise RigError(f"{where}: a segment is a table with a `type`, got {raw!r}")
    kind = raw.get("type")
    if not isinstance(kind, str) or kind not in _SEGMENT_KEYS:
        raise RigError(f"{where}: unknown segment type {kind!r}; "
                       f"use one of {', '.join(sorted(_SEGMENT_KEYS))}")
    where = f"{where} ({kind})"
    no_unknown_keys(raw, _SEGMENT_KEYS[kind], where)
    if "duration" not in raw:
        raise RigError(f"{where}: missing `duration` (seconds)")
    duration = _number(raw, "duration", where)
    if not 0.0 < duration <= MAX_SEGMENT_S:
        raise RigError(f"{where}: `duration` = {duration!r} must be positive (seconds), "
                       f"at most {MAX_SEGMENT_S:g}")
    temperature = None
    if "temperature" in raw:
        temperature = _number(raw, "temperature", where, low=-40.0, high=85.0)
    if kind in ("still", "hold"):
        return Segment("still", duration, temperature=temperature)
    axis = _axis(raw, where)
    if kind == "translate":
        distance = _number(raw, "distance", where, low=-RAIL_USABLE_M, high=RAIL_USABLE_M)
        peak_acc = MIN_JERK_PEAK_ACC * abs(distance) / duration**2
        peak_jerk = MIN_JERK_PEAK_JERK * abs(distance) / duration**3
        if peak_acc > MAX_ACCEL:
            raise RigError(f"{where}: `duration` {duration:g} s is too short for "
                           f"{distance:g} m: peak acceleration {peak_acc:.3g} m/s² exceeds "
                           f"{MAX_ACCEL:.3g} m/s²; lengthen the push")
        if peak_jerk > MAX_JERK:
            raise RigError(f"{where}: `duration` {duration:g} s is too short for "
                           f"{distance:g} m: peak jerk {peak_jerk:.3g} m/s³ exceeds "
                           f"{MAX_JERK:g} m/s³; lengthen the push")
        return Segment("translate", duration, axis, distance, temperature=temperature)
    frame = raw.get("frame", "nav")
    if frame not in ("nav", "body"):
        raise RigError(f"{where}: `frame` = {frame!r}; use \"nav\" (the fixture's fixed axis, "
                       "default) or \"body\" (the sensor's own axis)")
    angle = _number(raw, "angle", where, low=-3600.0, high=3600.0)
    peak_rate = MIN_JERK_PEAK_VEL * abs(angle) / duration
    peak_ang_acc = MIN_JERK_PEAK_ACC * abs(angle) / duration**2
    if peak_rate > MAX_RATE_DPS:
        raise RigError(f"{where}: `duration` {duration:g} s is too short for {angle:g}°: peak "
                       f"rate {peak_rate:.4g} °/s exceeds {MAX_RATE_DPS:g} °/s")
    if peak_ang_acc > MAX_ANGULAR_ACCEL_DPS2:
        raise RigError(f"{where}: `duration` {duration:g} s is too short for {angle:g}°: peak "
                       f"angular acceleration {peak_ang_acc:.4g} °/s² exceeds "
                       f"{MAX_ANGULAR_ACCEL_DPS2:g} °/s²")
    return Segment("rotate", duration, axis, math.radians(angle), frame, temperature)


def _check_rail(profile: Profile, source: str):
    """All translations share the rail: the path's extent on each axis must fit its travel.

    Min-jerk moves are monotone, so the extent is reached at segment boundaries.
    """
    low = np.zeros(3)
    high = np.zeros(3)
    for i, pos in enumerate(profile._positions[1:]):
        low, high = np.minimum(low, pos), np.maximum(high, pos)
        extent = float(np.max(high - low))
        if extent > RAIL_USABLE_M + 1e-9:
            raise RigError(f"{source}: segment {i} ({profile.segments[i].kind}): the path now "
                           f"spans {extent:.3g} m, more than the rail's usable "
                           f"{RAIL_USABLE_M:g} m (of {RAIL_LENGTH_M:g} m); shorten `distance`")
