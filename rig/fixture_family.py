"""Real-fixture profiles: the built-in rail and tilt runs with the geometry of a real bench.

A real bench is not ideal: the sensor sits a few degrees off on the carriage, the fixture
stands at any heading, the rail slopes, a person pushes fast or slow, stops part-way, comes
back, and the die warms after power-on. Each variation draws its own from a seed and is kept
as data in fixtures/profiles/real/VARIATION/seedN.toml (`python -m rig.fixture_family` writes
them; tests/unit/test_fixture_family.py checks the kept files are what the draw gives).
"""

import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from rig import RigError, paths
from rig.model import motion

KEPT_DIR = paths.FIXTURES / "profiles" / "real"
KEPT_SEEDS = range(1, 11)

RAIL_M = 1.2  # the built-in push
MOUNT_DEG = 5.0  # the sensor's misalignment on the carriage or table, per axis
SLOPE_DEG = 3.0  # the rail's slope
PUSH_S = (0.8, 6.0)  # a shove to a slow push (1.2 m in 0.8 s: 10.8 m/s², 141 m/s³)
WARMUP_C = 10.0  # the die's warm-up over the first minute after power-on, at most
WARMUP_S = 60.0


def _rail(distance_s: list[tuple[float, float]], rest_s: list[float]) -> list[dict]:
    """3 s still, then each (distance m, duration s) push followed by its rest."""
    segments = [{"type": "still", "duration": 3.0}]
    for (distance, duration), rest in zip(distance_s, rest_s, strict=True):
        segments.append({"type": "translate", "axis": "x", "distance": distance,
                         "duration": duration})
        segments.append({"type": "still", "duration": rest})
    return segments


def _mount(rng) -> dict:
    return {k: _r(rng.uniform(-MOUNT_DEG, MOUNT_DEG)) for k in ("roll", "pitch", "yaw")}


def _r(v: float) -> float:
    """Drawn values to 0.001 (°, m, s, °C): what the kept files hold, exactly."""
    return round(float(v), 3)


def _mount_rail(rng):
    return "the 1.2 m push, the sensor mounted off by up to 5° about each axis", \
        {"mount": _mount(rng), "segments": _rail([(RAIL_M, 2.5)], [5.0])}


def _heading_rail(rng):
    # the push runs along the rail, the fixture's x
    yaw = _r(rng.uniform(-180.0, 180.0))
    segments = _rail([(RAIL_M, 2.5)], [5.0])
    segments[1]["axis"] = [math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0]
    return "the 1.2 m push, the fixture at any heading on the bench", \
        {"attitude": {"yaw": yaw}, "segments": segments}


def _sloped_rail(rng):
    # the rail's x is the fixture's: the push runs along it, up or down the slope
    slope, yaw = _r(rng.uniform(-SLOPE_DEG, SLOPE_DEG)), _r(rng.uniform(-180.0, 180.0))
    p, y = math.radians(slope), math.radians(yaw)
    axis = [math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)]
    segments = _rail([(RAIL_M, 2.5)], [5.0])
    segments[1]["axis"] = axis
    return "the 1.2 m push on a rail sloped by up to 3°, at any heading", \
        {"attitude": {"pitch": slope, "yaw": yaw}, "segments": segments}


def _push_speed(rng):
    return "the 1.2 m push in 0.8 s (a shove) to 6 s (slow), the sensor mounted off", \
        {"mount": _mount(rng), "segments": _rail([(RAIL_M, _r(rng.uniform(*PUSH_S)))], [5.0])}


def _paused_push(rng):
    first = _r(rng.uniform(0.4, 0.8))
    second = _r(rng.uniform(0.4, RAIL_M - first))
    pushes = [(first, _r(rng.uniform(1.0, 2.5))), (second, _r(rng.uniform(1.0, 2.5)))]
    return "a push stopped part-way for 0.8-2 s, then on, the sensor mounted off", \
        {"mount": _mount(rng), "segments": _rail(pushes, [_r(rng.uniform(0.8, 2.0)), 5.0])}


def _out_and_back(rng):
    out = _r(rng.uniform(0.6, RAIL_M))
    pushes = [(out, _r(rng.uniform(1.2, 3.0))), (-out, _r(rng.uniform(1.2, 3.0)))]
    return "out along the rail and back to the start, the sensor mounted off", \
        {"mount": _mount(rng), "segments": _rail(pushes, [_r(rng.uniform(1.0, 3.0)), 5.0])}


def _warm_up(rng):
    start = _r(rng.uniform(20.0, 30.0))
    warm = _r(start + rng.uniform(0.3, 1.0) * WARMUP_C)
    segments = _rail([(RAIL_M, 2.5)], [5.0])
    segments[0] = {"type": "still", "duration": WARMUP_S, "temperature": warm}
    return "the die warming by up to 10 °C over the first minute, then the 1.2 m push", \
        {"temperature": start, "mount": _mount(rng), "segments": segments}


def _turn(rng):
    axis = str(rng.choice(["x", "y"]))
    angle = float(rng.choice([-90.0, 90.0]))
    return "a 90° turn of the tilt table, the sensor mounted off by up to 5°", \
        {"mount": _mount(rng), "segments": [
            {"type": "still", "duration": 3.0},
            {"type": "rotate", "axis": axis, "angle": angle,
             "duration": _r(rng.uniform(1.0, 1.5))},
            {"type": "hold", "duration": 5.0}]}


VARIATIONS = {
    "mount": _mount_rail, "heading": _heading_rail, "slope": _sloped_rail,
    "push-speed": _push_speed, "pause": _paused_push, "out-and-back": _out_and_back,
    "warm-up": _warm_up, "turn": _turn,
}
RAIL_VARIATIONS = tuple(v for v in VARIATIONS if v != "turn")


def draw(variation: str, seed: int) -> dict:
    """The profile (as its TOML data) of `variation` for `seed`: the same every time."""
    if variation not in VARIATIONS:
        raise RigError(f"unknown fixture variation '{variation}'; known: "
                       f"{', '.join(VARIATIONS)}")
    rng = np.random.default_rng([24, list(VARIATIONS).index(variation), seed])
    description, data = VARIATIONS[variation](rng)
    return {"name": f"{variation}-seed{seed}", "description": description, **data}


def kept_path(variation: str, seed: int) -> Path:
    return KEPT_DIR / variation / f"seed{seed}.toml"


def load(variation: str, seed: int) -> motion.Profile:
    """The kept profile of `variation` and `seed` (drawn for a seed not kept)."""
    path = kept_path(variation, seed)
    if path.exists():
        return motion.load(path)
    return motion.from_dict(draw(variation, seed), source=f"{variation} seed {seed}")


def to_toml(data: dict) -> str:
    """TOML text for a profile's data: top-level numbers and strings, tables of numbers, and
    the `segments` array of tables (what `draw` gives; tomllib reads it back equal)."""
    lines, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append(f"\n[{key}]\n" + "".join(f"{k} = {_value(v)}\n"
                                                   for k, v in value.items()))
        elif isinstance(value, list):
            tables.extend(f"\n[[{key}]]\n" + "".join(f"{k} = {_value(v)}\n"
                                                     for k, v in item.items())
                          for item in value)
        else:
            lines.append(f"{key} = {_value(value)}\n")
    return "".join(lines) + "".join(tables)


def _value(v) -> str:
    if isinstance(v, str):  # a TOML basic string: backslash, quote and controls escaped
        return '"' + "".join(f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F
                             else "\\" + c if c in '\\"' else c for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise RigError(f"to_toml: {v!r} is not a string, a finite number or a list of them")
    return repr(float(v))


def write_kept(seeds=KEPT_SEEDS) -> list[Path]:
    """Writes every variation's profiles for `seeds`, each checked to load and read back
    equal; returns the paths."""
    written = []
    for variation in VARIATIONS:
        for seed in seeds:
            data = draw(variation, seed)
            text = to_toml(data)
            if tomllib.loads(text) != data:
                raise RigError(f"{variation} seed {seed}: its TOML does not read back equal")
            motion.from_dict(data, source=f"{variation} seed {seed}")
            path = kept_path(variation, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(f"# drawn by rig.fixture_family: {variation}, seed {seed}\n" + text)
            written.append(path)
    return written


if __name__ == "__main__":
    for p in write_kept():
        print(p.relative_to(paths.ROOT) if p.is_relative_to(paths.ROOT) else p, file=sys.stdout)
