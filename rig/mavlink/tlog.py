"""The .tlog writer: [8-byte big-endian microseconds][raw MAVLink frame] per frame.

This is the layout MAVProxy writes and `pymavlink.mavutil.mavlink_connection(path)`,
mavlogdump.py and MAVExplorer read. The timestamp comes from a caller-supplied clock so that
emulated runs can stamp simulated time and give byte-identical logs.
"""

import struct
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from rig import RigError

Clock = Callable[[object], int]
"""Microseconds to stamp a received message with (the message is the argument)."""

_STAMP = struct.Struct(">Q")


def wall_clock_us(_msg=None) -> int:
    """Wall-clock time in microseconds since the Unix epoch: the stamp for a real board."""
    return time.time_ns() // 1000


EMULATED_EPOCH_US = 1_767_225_600_000_000
"""Simulated time 0 of an emulated run in a .tlog: 2026-01-01T00:00:00Z. Fixed, so that logs
stay byte-reproducible; not 0, so that stock tools show a date that reads as one, not 1970."""


class SampleClock:
    """Provisional stamps for emulated runs while they run, from the firmware's own sample
    index: a RIG_SAMPLE is stamped start_us + sample / rate_hz; any other message gets the
    stamp of the last RIG_SAMPLE before it (start_us before the first). Once the harness has
    ended, `restamp` gives every frame the simulated time of its last byte."""

    def __init__(self, rate_hz: float, start_us: int = EMULATED_EPOCH_US):
        self.rate_hz = rate_hz
        self.now_us = start_us
        self._start_us = start_us

    def __call__(self, msg) -> int:
        if msg.get_type() == "RIG_SAMPLE":
            self.now_us = self._start_us + round(msg.sample * 1e6 / self.rate_hz)
        return self.now_us


def records(data: bytes) -> list[tuple[int, bytes]]:
    """(offset of its stamp, raw frame) of each record of a .tlog's bytes."""
    out, i = [], 0
    while i + _STAMP.size + 2 < len(data):
        start = i + _STAMP.size
        end = start + data[start + 1] + 12 + (13 if data[start + 2] & 1 else 0)  # v2, signed?
        out.append((i, bytes(data[start:end])))
        i = end
    return out


def restamp(path: str | Path, stamps_us: list[int]) -> None:
    """Give the frames of a .tlog new stamps, in place and in order (an emulated run's own
    simulated time, known once its harness has ended); RigError if the counts differ."""
    path = Path(path)
    data = bytearray(path.read_bytes())
    at = [offset for offset, _ in records(data)]
    if len(at) != len(stamps_us):
        raise RigError(f"{path}: {len(at)} frames, {len(stamps_us)} stamps to give them")
    for offset, us in zip(at, stamps_us, strict=True):
        _STAMP.pack_into(data, offset, us)
    path.write_bytes(data)


class TlogWriter:
    """Appends frames to a .tlog file, flushed after every batch so a crash loses nothing."""

    def __init__(self, path: str | Path, clock: Clock = wall_clock_us):
        self.path = Path(path)
        self.clock = clock
        try:
            self._file = open(self.path, "wb")
        except OSError as e:
            raise RigError(
                f"cannot write the .tlog {self.path}: {e.strerror}; choose a writable path"
            ) from e
        self.frames = 0

    def write(self, msgs: Iterable) -> None:
        """Log messages (their raw received frames), then flush to the OS."""
        parts = []
        for msg in msgs:
            us = self.clock(msg)
            if not 0 <= us < 1 << 64:
                raise RigError(f".tlog clock returned {us} µs for {msg.get_type()}: out of range")
            parts.append(_STAMP.pack(us))
            parts.append(msg.get_msgbuf())
        if parts:
            self._file.write(b"".join(parts))
            # Flushed per batch, not per process exit: what was received is on disk even if
            # the run crashes right after.
            self._file.flush()
            self.frames += len(parts) // 2

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self._file.closed:
            self._file.close()
