"""The host end of the MAVLink v2 link to the firmware: a real Uno or the emulated one.

`Link` opens any pyserial URL (`/dev/ttyACM0`, `socket://127.0.0.1:PORT`, `loop://`) through
`serial.serial_for_url`, so the emulator and a board share one code path. Bytes are parsed in
whatever chunks the port returns by `Parser`, a MAVLink v2 framer around the generated dialect's
`MAVLink.decode`. Garbage never raises: it is counted in `Stats`. Good frames can be recorded to
a .tlog (`rig.mavlink.tlog`).

Why not `MAVLink.parse_buffer`: after a frame fails its CRC, pymavlink skips the whole length
the damaged header claimed, so one flipped length byte or a stray 0xFD in line noise swallows
up to 280 bytes of good frames behind it (and without `robust_parsing` it raises). `Parser`
instead drops only the start byte of a rejected frame and rescans, so it resynchronises on the
very next good frame.
"""

import errno
import fcntl
import os
import select
import socket
import struct
import termios
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import serial
from serial.urlhandler import protocol_socket

from rig import RigError
from rig.mavlink import dialect, rfc2217
from rig.mavlink.tlog import Clock, TlogWriter, wall_clock_us

HOST_SYSTEM = 255
HOST_COMPONENT = 190
DEFAULT_BAUD = 1_000_000

_MAGIC = 0xFD  # MAVLink v2 start byte; v1 frames (0xFE) are not used on this link
_HEADER = 10
_CRC = 2
_SIGNATURE = 13
_READ_MAX = 1 << 16
_POLL_S = 0.001  # a port without a file descriptor is polled this often: 115 bytes at 1 Mbaud
_FIONREAD = struct.Struct("i")

LOCK_DIR = Path("/run/lock") if os.access("/run/lock", os.W_OK) else Path("/tmp")


class LinkClosed(RigError):
    """The other end closed the link (socket closed, board unplugged, emulator exited)."""


@dataclass
class Stats:
    """Counters of one link. Every received byte ends up in a good frame or in bytes_discarded
    (or is still pending in the parser)."""

    bytes_received: int = 0
    frames: int = 0
    """Good frames: complete, known message id, CRC correct."""
    crc_errors: int = 0
    """Complete frames of a dialect message whose CRC (or signature) failed: damaged frames."""
    unknown: int = 0
    """Complete frames with an id outside the dialect, rejected as unverifiable. Line noise
    produces a few; many point at a firmware built with another dialect."""
    bytes_discarded: int = 0
    lost: int = 0
    """Frames missing according to the MAVLink v2 sequence numbers (exact while fewer than 256
    consecutive frames of one sender are lost)."""
    gaps: int = 0
    """Number of sequence discontinuities (each loses `lost` / `gaps` frames on average)."""
    by_type: Counter = field(default_factory=Counter)
    """Good frames per message name."""
    lost_by_sender: Counter = field(default_factory=Counter)
    """Lost frames per (system id, component id)."""
    frames_sent: int = 0
    bytes_sent: int = 0
    last_seq: dict = field(default_factory=dict, repr=False)
    """Last sequence number seen per (system id, component id)."""

    def as_dict(self) -> dict:
        """The counters as plain JSON-ready values."""
        return {
            "bytes_received": self.bytes_received,
            "frames": self.frames,
            "crc_errors": self.crc_errors,
            "unknown": self.unknown,
            "bytes_discarded": self.bytes_discarded,
            "lost": self.lost,
            "gaps": self.gaps,
            "by_type": dict(sorted(self.by_type.items())),
            "lost_by_sender": {f"{s}/{c}": n for (s, c), n in sorted(self.lost_by_sender.items())},
            "frames_sent": self.frames_sent,
            "bytes_sent": self.bytes_sent,
        }


class Parser:
    """MAVLink v2 framer: bytes in (any chunking), decoded dialect messages out.

    A candidate frame is accepted only if it is complete, has a dialect message id and a correct
    CRC; otherwise its start byte is discarded and the scan resumes at the next byte. The result
    does not depend on how the stream is cut into chunks (barring a 2^-16 CRC coincidence in
    noise), which keeps emulated logs reproducible.
    """

    def __init__(self, mav=None, stats: Stats | None = None):
        mod = dialect.module()
        self.mav = mav if mav is not None else mod.MAVLink(None)
        self.stats = stats if stats is not None else Stats()
        self._buf = bytearray()
        self._unknown_type = mod.MAVLink_unknown
        self._error = mod.MAVError

    @property
    def pending(self) -> int:
        """Bytes held back as the possible start of a frame."""
        return len(self._buf)

    def feed(self, data: bytes) -> list:
        """Parse a chunk; returns the good messages completed by it, in order."""
        st = self.stats
        st.bytes_received += len(data)
        buf = self._buf
        buf += data
        n = len(buf)
        base = st.bytes_received - n  # stream offset of buf[0]
        i = 0
        out = []
        while i < n:
            j = buf.find(_MAGIC, i)
            if j < 0:
                st.bytes_discarded += n - i
                i = n
                break
            st.bytes_discarded += j - i
            i = j
            if n - j < 3:
                break
            flags = buf[j + 2]
            if flags > 1:  # an incompat flag other than "signed": not a frame we can read
                st.bytes_discarded += 1
                i = j + 1
                continue
            flen = buf[j + 1] + _HEADER + _CRC + (_SIGNATURE if flags else 0)
            if n - j < flen:
                # Incomplete: wait for more bytes, unless a good frame already starts inside the
                # claimed span, which proves this start byte was noise (no stall behind it).
                if self._good_frame_within(j + 1, n):
                    st.bytes_discarded += 1
                    i = j + 1
                    continue
                break
            m = self._decode(buf, j, flen)
            if m is None:
                st.bytes_discarded += 1
                i = j + 1
                continue
            seq = buf[j + 4]
            sender = (buf[j + 5], buf[j + 6])
            last = st.last_seq.get(sender)
            if last is not None:
                gap = (seq - last - 1) & 0xFF
                if gap:
                    st.lost += gap
                    st.gaps += 1
                    st.lost_by_sender[sender] += gap
            st.last_seq[sender] = seq
            st.frames += 1
            st.by_type[m._type] += 1
            m._stream_end = base + j + flen  # bytes of the stream up to this frame's end
            out.append(m)
            i = j + flen
        del buf[:i]
        return out

    def flush(self) -> None:
        """End of stream: whatever is pending can never complete, count it as discarded."""
        self.stats.bytes_discarded += len(self._buf)
        self._buf.clear()

    def _decode(self, buf: bytearray, j: int, flen: int):
        """The message of the complete candidate at j, or None (counted) if rejected."""
        try:
            m = self.mav.decode(buf[j : j + flen])
        except self._error:
            self.stats.crc_errors += 1
            return None
        if isinstance(m, self._unknown_type):
            self.stats.unknown += 1
            return None
        return m

    def _good_frame_within(self, start: int, n: int) -> bool:
        """Does a complete, valid frame start in buf[start:n]? (No stats: a look-ahead.)"""
        buf = self._buf
        k = buf.find(_MAGIC, start)
        while 0 <= k <= n - 3:
            flags = buf[k + 2]
            flen = buf[k + 1] + _HEADER + _CRC + (_SIGNATURE if flags else 0)
            if flags <= 1 and n - k >= flen:
                try:
                    m = self.mav.decode(buf[k : k + flen])
                except self._error:
                    m = None
                if m is not None and not isinstance(m, self._unknown_type):
                    return True
            k = buf.find(_MAGIC, k + 1)
        return False


class _PortLock:
    """An flock on LOCK_DIR/rig-<port>.lock holding our pid: one rig run per board."""

    def __init__(self, port: str):
        dev = os.path.realpath(port)
        name = dev.removeprefix("/dev/").strip("/").replace("/", "-")
        self.path = LOCK_DIR / f"rig-{name}.lock"
        try:
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except PermissionError:
            # Another user's lock file in a sticky directory: a read-only fd can still flock.
            self._fd = os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            raise RigError(
                f"{port} is in use by another rig run (pid {holder}, lock {self.path}); "
                "close that run first, or use another board"
            ) from None
        try:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:
            pass  # read-only fd: the lock holds, only the pid hint is missing

    def release(self) -> None:
        """Drop the lock. The file stays: unlinking it would race with a waiting opener."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _open_error(url: str, e: Exception) -> RigError:
    """A SerialException from opening `url`, as an error naming the port and the fix."""
    code = getattr(e, "errno", None) or getattr(e.__context__, "errno", None)
    text = str(e)
    if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
        return RigError(f"serial port {url} does not exist: is the board plugged in? "
                        "`rig ports` lists the serial ports")
    if code in (errno.EACCES, errno.EPERM):
        return RigError(f"permission denied opening {url}: add yourself to the dialout group "
                        "(`sudo usermod -aG dialout $USER`, then log in again)")
    if code in (errno.EBUSY, errno.EAGAIN):
        return RigError(f"serial port {url} is busy: another program has it open (another rig "
                        "run, MAVProxy, a serial monitor, ModemManager); close it and retry")
    if code == errno.ECONNREFUSED:
        return RigError(f"nothing is listening at {url}: start the emulator "
                        "(`rig sim serve`) or check the port number")
    if "Inappropriate ioctl" in text:
        return RigError(f"{url} is not a serial port; `rig ports` lists the serial ports")
    return RigError(f"cannot open {url}: {text}; `rig ports` lists the serial ports")


class _Out:
    """The file object the generated MAVLink sends through (its `*_send` helpers)."""

    def __init__(self, link: "Link"):
        self._link = link

    def write(self, buf: bytes) -> None:
        self._link.stats.frames_sent += 1
        self._link.stats.bytes_sent += len(buf)
        self._link._writer(buf)


class Link:
    """A MAVLink v2 link to the firmware over a pyserial URL, with stats and a .tlog.

    url:    `/dev/ttyACM0` (opened exclusively and locked against other rig runs),
            `socket://127.0.0.1:PORT` (the emulator), `loop://` (tests), any pyserial URL.
    baud:   line rate for real ports (ignored by sockets).
    tlog:   path of a .tlog to record every good received frame to, or None.
    clock:  microseconds to stamp a message with in the .tlog; wall clock by default, the
            simulated time for emulated runs (byte-identical logs).
    writer: where host->firmware bytes go; the port by default. The emulator harness takes
            them in its stimulus stream instead, so it passes its own.
    Messages are sent as system 255, component 190 (`link.mav` is the generated MAVLink object:
    `link.mav.command_long_send(...)` works too).

    Receive from one thread; sending from another is fine. Opening a Uno's USB port pulses DTR
    and resets the board: bytes sent before its bootloader hands over (~1 s) are lost, so wait
    for RIG_BOOT_INFO or a HEARTBEAT first. On a pty, Linux discards input not yet read when
    the other end closes; over TCP everything sent before the close is delivered.
    """

    def __init__(self, url: str, *, baud: int = DEFAULT_BAUD, tlog: str | Path | None = None,
                 clock: Clock = wall_clock_us, writer: Callable[[bytes], None] | None = None):
        self.url = url
        self.stats = Stats()
        self.mav = dialect.module().MAVLink(_Out(self), HOST_SYSTEM, HOST_COMPONENT)
        self._parser = Parser(self.mav, self.stats)
        self._backlog = []  # received but not yet returned (kept while wait_for looked past)
        self._closed_by_peer = None
        self._lock = None
        self._tlog = None
        self.port = None
        local = "://" not in url
        if local and not os.path.exists(url):
            raise _open_error(url, OSError(errno.ENOENT, "no such file"))
        if local:
            self._lock = _PortLock(url)
        try:
            kwargs = {"baudrate": baud, "timeout": 0}  # never blocks: waits are done here
            if local:
                kwargs["exclusive"] = True
            if url.startswith("rfc2217://"):  # a labgrid place's port, through ser2net
                self.port = rfc2217.Serial(url, **kwargs)
            else:
                self.port = serial.serial_for_url(url, **kwargs)
        except serial.SerialException as e:
            self._release()
            raise _open_error(url, e) from e
        except ValueError as e:  # unknown URL scheme, bad baud rate
            self._release()
            raise RigError(f"cannot open {url}: {e}") from e
        # Ports backed by a file descriptor (a tty, the emulator's socket) are waited on with
        # select and sized with FIONREAD: pyserial's socket in_waiting is only "readable or
        # not", and changing a tty's timeout per call would reprogram the port (tcsetattr).
        fd_backed = type(self.port) in (serial.Serial, protocol_socket.Serial)
        self._fd = self.port.fileno() if fd_backed else None
        if type(self.port) is protocol_socket.Serial:
            # Each frame at once: pyserial leaves Nagle's algorithm on, which held the host's
            # frames until the peer's acknowledgement and sent them together (injected samples
            # back to back, more than the firmware's receive ring holds).
            with socket.fromfd(self._fd, socket.AF_INET, socket.SOCK_STREAM) as sock:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._writer = writer if writer is not None else self._port_write
        if tlog is not None:
            try:
                self._tlog = TlogWriter(tlog, clock)
            except RigError:
                self.close()
                raise

    # -- sending ---------------------------------------------------------------------------

    def pack(self, msg) -> bytes:
        """The frame for msg (system 255, component 190, next sequence number), not written."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        self.stats.frames_sent += 1
        self.stats.bytes_sent += len(buf)
        return buf

    def send(self, msg) -> None:
        """Pack msg and hand it to the writer (the port unless another writer was given)."""
        self._writer(self.pack(msg))

    def _port_write(self, buf: bytes) -> None:
        try:
            self.port.write(buf)
        except (serial.SerialException, OSError) as e:
            self._peer_closed(e)
            raise self._closed_error() from e

    # -- receiving -------------------------------------------------------------------------

    def new_session(self) -> None:
        """Start a session: what arrived before it and is still queued is dropped, and it
        counts in fresh counters (after a reboot the board's sequence numbers start again at
        0, which the old counters would take for a gap)."""
        self._backlog = []
        self.stats = self._parser.stats = Stats()

    def recv(self, timeout: float = 0.1) -> list:
        """All messages received so far and not yet returned; waits up to timeout seconds for
        at least one. [] on timeout. Raises LinkClosed once everything before the close was
        returned."""
        if self._backlog:
            out, self._backlog = self._backlog, []
            return out
        deadline = time.monotonic() + timeout
        while True:
            msgs = self._pull(max(0.0, deadline - time.monotonic()))
            if msgs or time.monotonic() >= deadline:
                return msgs

    def messages(self, timeout: float | None = None) -> Iterator:
        """Yield messages as they come; stop after timeout seconds without one (None: never).
        Raises LinkClosed when the other end closes."""
        idle_since = time.monotonic()
        while True:
            wait = 0.1 if timeout is None else max(0.0, idle_since + timeout - time.monotonic())
            msgs = self.recv(min(wait, 0.1))
            if msgs:
                yield from msgs
                idle_since = time.monotonic()
            elif timeout is not None and time.monotonic() - idle_since >= timeout:
                return

    def __iter__(self) -> Iterator:
        return self.messages()

    def wait_for(self, type: str | Iterable[str], timeout: float = 5.0,
                 condition: Callable[[object], bool] | None = None):
        """The first message of the given type(s) (names, e.g. "COMMAND_ACK") for which
        condition(msg) is true. Other messages stay queued for recv(). RigError on timeout."""
        types = {type} if isinstance(type, str) else set(type)

        def match(m):
            return m._type in types and (condition is None or condition(m))

        for i, m in enumerate(self._backlog):
            if match(m):
                del self._backlog[i]
                return m
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                what = " or ".join(sorted(types)) + (" matching the condition" if condition else "")
                seen = ", ".join(f"{k} {v}" for k, v in sorted(self.stats.by_type.items()))
                raise RigError(
                    f"timed out after {timeout:g} s waiting for {what} on {self.url} "
                    f"(received so far: {seen or 'nothing'}; {self.stats.bytes_received} bytes); "
                    "check that the firmware runs, the baud rate and the port"
                )
            new = self._pull(remaining)
            for j, m in enumerate(new):
                if match(m):
                    self._backlog += new[:j] + new[j + 1 :]
                    return m
            self._backlog += new

    def _pull(self, timeout: float) -> list:
        """Read one chunk (waiting up to timeout for its first byte), parse and log it."""
        if self._closed_by_peer is not None:
            raise self._closed_error()
        if self.port is None:
            raise RigError(f"link {self.url} is closed; open a new Link")
        try:
            data = self._read(timeout)
        except (serial.SerialException, OSError) as e:
            self._peer_closed(e)
            raise self._closed_error() from e
        msgs = self._parser.feed(data) if data else []
        if self._tlog is not None and msgs:
            self._tlog.write(msgs)
        return msgs

    def _available(self) -> int:
        if self._fd is None:
            return self.port.in_waiting
        buf = fcntl.ioctl(self._fd, termios.FIONREAD, b"\0\0\0\0")
        return _FIONREAD.unpack(buf)[0]

    def _read(self, timeout: float) -> bytes:
        # Asks pyserial only for bytes already there: its read loop drops what it gathered
        # when the peer closes mid-call, and those bytes must reach the caller and the log.
        port = self.port
        n = self._available()
        if n:
            return port.read(min(n, _READ_MAX))
        if self._fd is None:
            # Polled: pyserial's timeout setter reconfigures the port, which over RFC2217 is a
            # round trip per setting and has ser2net reprogram the device, dropping its input.
            deadline = time.monotonic() + timeout
            while not n and time.monotonic() < deadline:
                time.sleep(_POLL_S)
                n = self._available()
            return port.read(min(n, _READ_MAX)) if n else b""
        if not select.select([self._fd], [], [], timeout)[0]:
            return b""
        # Readable with nothing to read is the end of the stream: pyserial's read raises its
        # disconnect error (unless bytes slipped in meanwhile).
        return port.read(max(1, min(self._available(), _READ_MAX)))

    def _peer_closed(self, e: Exception) -> None:
        self._closed_by_peer = str(e)
        self._parser.flush()

    def _closed_error(self) -> LinkClosed:
        logged = f", all in {self._tlog.path}" if self._tlog is not None else ""
        return LinkClosed(
            f"link closed by the other end ({self.url}: {self._closed_by_peer}); "
            f"{self.stats.frames} frames were received{logged}. Was the board unplugged or "
            "reset, or did the emulator exit? See its exit status"
        )

    # -- closing ---------------------------------------------------------------------------

    def close(self) -> None:
        """Close the port, the .tlog and the lock (idempotent)."""
        if self.port is not None:
            self.port.close()
            self.port = None
        if self._tlog is not None:
            self._tlog.close()
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def __enter__(self) -> "Link":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
