"""Host link throughput: frames/s through rig.mavlink.link.Parser.feed against pymavlink's own
MAVLink.parse_buffer, on the same bytes cut into the same chunks."""

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import common
from rig.mavlink import dialect
from rig.mavlink.link import Parser

N_FRAMES = 50_000
CHUNK = 4096  # a typical socket read at 1 Mbaud: a few tens of frames
REPEATS = 5  # best of: the machine is shared, the minimum is the parser's own cost


def synthetic_frames(n: int = N_FRAMES) -> bytes:
    """n RIG_SAMPLE frames with noisy, varying fields (sequence numbers wrap as on the wire)."""
    m = dialect.module()
    mav = m.MAVLink(None, 1, 1)
    rng = np.random.default_rng(0)
    acc = rng.integers(-300, 300, (n, 3)) + [0, 0, 16384]
    gyro = rng.integers(-50, 50, (n, 3))
    out = bytearray()
    for i in range(n):
        msg = m.MAVLink_rig_sample_message(
            i, acc[i].tolist(), gyro[i].tolist(), acc[i].tolist(), [i % 100, 0, -3],
            [i * 7, i, -i], [i % 50, -(i % 70), 16380], 3000 + i % 200, 3400, 0)
        out += msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
    return bytes(out)


def recorded_frames() -> bytes | None:
    """The raw frames of a .tlog of the real firmware on the `rail` profile (one short
    emulated session), or None when the firmware is not built."""
    if not common.firmware_built():
        return None
    from rig.procedures.run import RunOptions, run_profile
    from rig.targets.sim import SimTarget
    with tempfile.TemporaryDirectory(prefix="rig-bench-") as tmp:
        tlog = Path(tmp) / "rail.tlog"
        run_profile(SimTarget(), RunOptions("rail", seed=1, tlog=tlog))
        data = tlog.read_bytes()
    frames, i = bytearray(), 0
    while i < len(data):  # [8-byte stamp][frame], frame length from its header
        i += 8
        n = data[i + 1] + 12 + (13 if data[i + 2] & 1 else 0)
        frames += data[i:i + n]
        i += n
    return bytes(frames)


def _chunks(data: bytes) -> list[bytes]:
    return [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)]


def _rig_parser(chunks) -> int:
    p = Parser()
    return sum(len(p.feed(c)) for c in chunks)


def _pymavlink(chunks) -> int:
    mav = dialect.module().MAVLink(None)
    return sum(len(mav.parse_buffer(c) or ()) for c in chunks)


def measure(data: bytes) -> dict:
    """Best of REPEATS for each parser, the two alternating so both see the same load from
    other processes; both must decode every frame."""
    chunks = _chunks(data)
    parsers = {"rig_parser": _rig_parser, "pymavlink_parse_buffer": _pymavlink}
    best, frames = dict.fromkeys(parsers, float("inf")), {}
    for _ in range(REPEATS):
        for name, fn in parsers.items():
            t = time.perf_counter()
            frames[name] = fn(chunks)
            best[name] = min(best[name], time.perf_counter() - t)
    out = {"bytes": len(data)}
    for name in parsers:
        out[name] = {"frames": frames[name], "s": best[name],
                     "frames_per_s": frames[name] / best[name],
                     "mb_per_s": len(data) / best[name] / 1e6}
    out["ratio"] = out["rig_parser"]["frames_per_s"] / out["pymavlink_parse_buffer"]["frames_per_s"]
    return out


def run() -> dict:
    result = {"chunk_bytes": CHUNK, "repeats": REPEATS,
              "synthetic_rig_sample": measure(synthetic_frames())}
    recorded = recorded_frames()
    result["recorded_rail_tlog"] = measure(recorded) if recorded else None
    return result
