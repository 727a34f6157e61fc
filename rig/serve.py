"""`rig sim serve`: an emulated Uno for standard MAVLink tools, on TCP and UDP.

The harness talks to one private loopback socket; this process owns the public sockets and
relays between them, so ground stations can connect, disconnect and reconnect, several at a
time, without disturbing the emulator. While nobody listens the output is dropped.

The unit runs as in service: at real time (a ground station expects a vehicle's clock;
`--speed` runs it faster) and without the rig's instrument stream (per-sample RIG_SAMPLE
records and the per-second RIG_TIMING), which stock dialects cannot decode: each such frame
looks to them like a lost one. `--records` keeps that stream for the rig's own dialect.
"""

import ipaddress
import os
import selectors
import socket
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from rig import RigError
from rig.mavlink import dialect
from rig.mavlink.link import HOST_COMPONENT, HOST_SYSTEM, Parser
from rig.mavlink.messages import command
from rig.model import description as describe
from rig.model import imu, motion
from rig.procedures import foreign
from rig.procedures.units import calibrated_unit, private_copy
from rig.sim import CPU_HZ, CYCLES_PER_SAMPLE, Harness, realtime_priority
from rig.targets.base import CHUNK, Unit
from rig.targets.sim import SimTarget

CLIENT_STALL_S = 2.0  # a ground station that takes no bytes this long is dropped
LOOP_HOURS = 24  # the profile repeats for this long: a day of a ground station's attention
PACE_SAMPLES = 10  # stimulus samples released at a time: the pacing's granularity (10 ms)
_STX, _HEADER, _CRC, _SIGNATURE = 0xFD, 10, 2, 13


def _host_port(text: str) -> tuple[str, int] | None:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        return None
    if host.startswith("[") and host.endswith("]"):  # an IPv6 address, as in a URL
        host = host[1:-1]
    return host, int(port)


def resolve(option: str, host: str, port: int, kind=socket.SOCK_STREAM) -> tuple:
    """(family, address) of HOST:PORT, or RigError naming the option and the host."""
    try:
        family, _, _, _, address = socket.getaddrinfo(host, port, type=kind)[0]
    except (socket.gaierror, UnicodeError) as e:
        raise RigError(f"{option} {host}:{port}: {host!r} is not an address this machine can "
                       f"resolve ({e}); give an IP address such as 127.0.0.1 or ::1") from None
    return family, address


def check_exposure(address: tuple, expose: bool) -> None:
    """Listening beyond loopback serves an unauthenticated endpoint that takes parameter
    changes and calibration commands: only when asked for (--expose), and then said."""
    if ipaddress.ip_address(address[0]).is_loopback:
        return
    where = f"{address[0]}:{address[1]}"
    if not expose:
        raise RigError(f"--tcp {where} listens beyond this machine, with no authentication, "
                       "for commands that change parameters and calibrate: give 127.0.0.1 or "
                       "::1, or add --expose if that is what you mean")
    print(f"rig: warning: {where} is open to the network; anyone who reaches it can change "
          "the unit's parameters and calibration", file=sys.stderr, flush=True)


def parse_address(text: str) -> tuple[str, int]:
    if (address := _host_port(text)) is None:
        raise RigError(f"--tcp {text!r}: give HOST:PORT, e.g. 127.0.0.1:5760")
    return address


def parse_out(text: str) -> tuple[str, int]:
    """`udp:HOST:PORT`, where a ground station listens (QGroundControl: 127.0.0.1:14550)."""
    kind, _, rest = text.partition(":")
    address = _host_port(rest) if kind == "udp" else None
    if address is None or address[1] == 0:
        raise RigError(f"--out {text!r}: give udp:HOST:PORT, the port a ground station listens "
                       "on, e.g. udp:127.0.0.1:14550")
    return address


def looped(profile: motion.Profile, hours: float = LOOP_HOURS) -> motion.Profile:
    """The profile repeated back to back for `hours` (its motion must end where it began to
    be seamless; a one-way push simply restarts from the rail's end)."""
    repeats = max(1, int(hours * 3600 / profile.duration))
    return motion.Profile(profile.name, profile.segments * repeats,
                          description=profile.description, gravity=profile.gravity,
                          temperature=float(profile.evaluate([0.0]).temperature[0]),
                          attitude=profile.attitude, mount=profile.mount)


def listen(host: str, port: int, expose: bool = False) -> socket.socket:
    family, address = resolve("--tcp", host, port)
    check_exposure(address, expose)
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as e:
        sock.close()
        raise RigError(f"cannot listen on {host}:{port} ({e.strerror}); is another `rig sim "
                       "serve` running? choose another port with --tcp HOST:PORT") from None
    sock.listen(4)
    return sock


def udp_out(host: str, port: int) -> socket.socket:
    """A UDP socket sending to a station's port and taking what comes back from there."""
    family, address = resolve("--out udp:", host, port, socket.SOCK_DGRAM)
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.connect(address)
    except OSError as e:
        sock.close()
        raise RigError(f"--out udp:{host}:{port}: {e.strerror}") from None
    sock.setblocking(False)
    return sock


class Framer:
    """Whole MAVLink 2 frames out of a client's byte stream, by their length (any message id:
    the firmware judges them), so that two clients' commands never interleave mid-frame."""

    def __init__(self):
        self._buf = bytearray()

    def feed(self, data: bytes) -> bytes:
        buf = self._buf
        buf += data
        out = bytearray()
        while True:
            j = buf.find(_STX)
            if j < 0:
                buf.clear()
                break
            del buf[:j]
            if len(buf) < 3:
                break
            n = buf[1] + _HEADER + _CRC + (_SIGNATURE if buf[2] & 1 else 0)
            if len(buf) < n:
                break
            out += buf[:n]
            del buf[:n]
        return bytes(out)


class Relay:
    """Bytes between the harness's UART socket and any number of ground stations: TCP clients
    of the listening sockets, and UDP stations given with --out."""

    def __init__(self, upstream: socket.socket, servers: list[socket.socket],
                 outs: list[socket.socket] = (), log=print):
        self.upstream, self.log = upstream, log
        self.clients: dict[socket.socket, Framer] = {}
        self.outs = {s: Framer() for s in outs}
        # The upstream's frames: stations get whole frames only, so that one joining at any
        # moment starts at a frame's start (pymavlink skips a bad frame's whole claimed length).
        self.frames = Parser()
        self.pending = bytearray()  # upstream bytes after the last whole frame
        self.sel = selectors.DefaultSelector()
        self.sel.register(upstream, selectors.EVENT_READ, "up")
        for s in servers:
            self.sel.register(s, selectors.EVENT_READ, "accept")
        for s in self.outs:
            self.sel.register(s, selectors.EVENT_READ, "udp")

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            for key, _ in self.sel.select(timeout=0.2):
                if key.data == "accept":
                    self._accept(key.fileobj)
                elif key.data == "up":
                    data = self.upstream.recv(65536)
                    if not data:
                        self.log("the emulator closed its UART")
                        return
                    self._to_stations(data)
                elif key.data == "udp":
                    self._from_udp(key.fileobj)
                elif key.fileobj in self.clients:  # not one dropped earlier in this round
                    self._from_client(key.fileobj)

    def _accept(self, server: socket.socket) -> None:
        try:
            conn, addr = server.accept()
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            return  # it gave up before we took it
        conn.settimeout(CLIENT_STALL_S)  # one that stops reading must not stall the emulator
        self.clients[conn] = Framer()
        self.sel.register(conn, selectors.EVENT_READ, "client")
        self.log(f"client {addr[0]}:{addr[1]} connected")

    def _drop_client(self, conn: socket.socket) -> None:
        self.sel.unregister(conn)
        del self.clients[conn]
        conn.close()
        self.log("a client disconnected")

    def _to_stations(self, data: bytes) -> None:
        """The upstream chunk up to its last whole frame to every TCP client (a station that
        reads paces the emulator; one that takes nothing for CLIENT_STALL_S is let go), and
        each frame as a datagram to every UDP station."""
        msgs = self.frames.feed(data)
        self.pending += data
        if not msgs:
            return
        start = self.frames.stats.bytes_received - len(self.pending)
        end = msgs[-1]._stream_end - start
        chunk = bytes(self.pending[:end])
        del self.pending[:end]
        for conn in list(self.clients):
            try:
                conn.sendall(chunk)
            except OSError:  # closed, reset, or timed out
                self._drop_client(conn)
        for sock in self.outs:
            for m in msgs:
                try:
                    sock.send(m.get_msgbuf())
                except OSError:  # nobody listens there (yet): the datagram is dropped
                    pass

    def _from_client(self, conn: socket.socket) -> None:
        try:
            data = conn.recv(65536)
        except OSError:
            data = b""
        if not data:
            self._drop_client(conn)
            return
        self.upstream.sendall(self.clients[conn].feed(data))

    def _from_udp(self, sock: socket.socket) -> None:
        try:
            data = sock.recv(65536)
        except OSError:  # the station's port refused an earlier datagram
            return
        self.upstream.sendall(self.outs[sock].feed(data))


def instrument_off() -> bytes:
    """MAV_CMD_RIG_STREAM 0 from the rig's ids: the unit as in service, no instrument stream."""
    mod = dialect.module()
    mav = mod.MAVLink(None, srcSystem=HOST_SYSTEM, srcComponent=HOST_COMPONENT)
    return command(mod.MAV_CMD_RIG_STREAM, 0).pack(mav)


@contextmanager
def looping_uno(profile_name: str, preset: str, seed: int, *, speed: float = 1.0,
                records: bool = True, firmware=None, uart: str = "tcp", uno: bool = False,
                blank: bool = False, flash: Path | None = None,
                reset_on_open: bool | None = None):
    """An emulated, calibrated Uno whose fixture loops the profile until the block ends: the
    harness, fed from a thread at `speed` times real time. Without `records` it runs without
    the instrument stream (MAV_CMD_RIG_STREAM 0 before its first sample). uno: it boots
    through Optiboot, and the port's open resets it (reset_on_open); blank: Optiboot only, as
    fresh from a bootloader burn; flash: the file its flash lives in (as the last session left
    it when it exists, else burned now)."""

    profile = looped(motion.load(profile_name))
    own = firmware is None or foreign.is_ours(Path(firmware))
    if own:
        target = SimTarget(firmware)
        unit, _ = calibrated_unit(target, preset, seed)
    else:  # another firmware: an uncalibrated unit of this preset and seed, erased EEPROM
        unit = Unit(preset=preset, seed=seed)
    sensor = imu.Sensor(preset, seed)
    stop = threading.Event()
    keep_flash = flash is not None and Path(flash).exists()
    workdir = tempfile.TemporaryDirectory(prefix="rig-serve-")
    image = target.elf if own else foreign.firmware_elf(Path(firmware), Path(workdir.name))[0]
    elf = None if blank or keep_flash else image
    sample_s = CYCLES_PER_SAMPLE / CPU_HZ
    # At real time the harness paces each sample itself (--realtime); at another speed the
    # feed does, PACE_SAMPLES at a time: lockstep, the emulator never passes the newest sample
    # sent, so releasing sample k at k / speed ms of wall time paces it (alone it runs ~2x).
    realtime = speed == 1
    # a copy: what a client stores stays in this session, not in the cached unit
    with workdir, private_copy(unit) as session_unit, \
            Harness(elf, eeprom=session_unit.eeprom, realtime=realtime, uart=uart,
                    accel_factory=sensor.chip.accel_factory_offsets, uno=uno, blank=blank,
                    flash=flash, reset_on_open=reset_on_open) as harness:
        if not records and own:
            harness.send_uart(instrument_off())

        def produce():
            if realtime:
                realtime_priority()
            t0, sent = time.monotonic(), 0
            for _, inputs in sensor.stream(profile, chunk=CHUNK if realtime else PACE_SAMPLES):
                wait = 0 if realtime else t0 + sent * sample_s / speed - time.monotonic()
                if stop.wait(max(wait, 0)):
                    return
                stimulus = inputs.stimulus()
                harness.send_samples(stimulus)
                sent += len(stimulus)

        threading.Thread(target=produce, name="rig-loop-stimulus", daemon=True).start()
        try:
            yield harness
        finally:
            stop.set()
            harness.power_off()  # its flash file keeps what was flashed


@contextmanager
def pty_link(link: Path, target: str):
    """LINK a symbolic link to the pty `target` while the block runs (as socat's link=); an
    existing LINK that is not a symbolic link is refused, never replaced."""
    if link.exists() and not link.is_symlink():
        raise RigError(f"--pty {link}: exists and is not a symbolic link; give a new path")
    tmp = link.with_name(f".{link.name}.{os.getpid()}")
    try:
        os.symlink(target, tmp)
        os.replace(tmp, link)
    except OSError as e:
        raise RigError(f"--pty {link}: cannot make the link ({e.strerror})") from None
    try:
        yield
    finally:
        if link.is_symlink() and os.readlink(link) == target:
            link.unlink()


def serve_pty(args) -> int:
    """The Uno on a pty for any serial tool, avrdude included: each open of it resets the
    board (Optiboot waits ~1.4 s, then the firmware boots with its own defaults, the
    instrument stream on, as a flashed Uno does). Real time: avrdude must meet Optiboot's
    window."""
    what = f"an emulated Uno ({'blank' if args.blank else args.profile}, seed {args.seed})"
    with looping_uno(args.profile, args.imu, args.seed, uart="pty", uno=True,
                     blank=args.blank, flash=args.flash,
                     firmware=args.firmware) as harness, \
            pty_link(args.pty, harness.url):
        print(f"rig: {what} is on {args.pty} ({harness.url}); each open of it resets the "
              "board; Ctrl-C stops", flush=True)
        try:
            harness.wait(timeout=None)
        except KeyboardInterrupt:
            pass
    return 0


def _check_firmware(args) -> None:
    """The TCP and UDP relay carries MAVLink frames; a firmware that speaks otherwise (or whose
    speech no description tells) is served on a pty, which carries any bytes."""
    if args.firmware is not None and args.blank:
        raise RigError("--firmware and --blank exclude each other: a blank board has no "
                       "application (flash one with `rig flash`)")
    if args.pty is not None:
        return
    desc = describe.load(args.describe) if args.describe else \
        foreign.default_description(args.firmware)
    if desc is None:
        raise RigError(f"--firmware {args.firmware}: the network relay carries MAVLink only; "
                       "say that it speaks MAVLink with --describe FILE.toml, or serve it on a "
                       "pty (--pty LINK), which carries any bytes")
    if desc.protocol == "text":
        raise RigError(f"{desc.source} describes text output, which the MAVLink relay does not "
                       "carry; serve it on a pty (--pty LINK)")


def serve(args) -> int:
    if not 0 < args.speed <= 100:  # nan fails too
        raise RigError(f"--speed {args.speed:g}: give a factor of real time above 0 and up to "
                       "100, e.g. 2")
    _check_firmware(args)
    if args.pty is not None:
        if args.tcp or args.out:
            raise RigError("--pty serves the Uno on a pty, --tcp and --out on the network: "
                           "give one of them")
        return serve_pty(args)
    tcp = [parse_address(t) for t in args.tcp or ["127.0.0.1:5760"]]
    outs = [parse_out(o) for o in args.out]
    servers, udp = [], []
    try:
        servers = [listen(h, p, args.expose) for h, p in tcp]
        udp = [udp_out(h, p) for h, p in outs]
        stop = threading.Event()
        # boots through Optiboot; a connection does not reset it (several stations share it,
        # and the unit stays in service: docs/uno-boot.md)
        with looping_uno(args.profile, args.imu, args.seed, speed=args.speed,
                         records=args.records, uno=True, blank=args.blank, flash=args.flash,
                         reset_on_open=False, firmware=args.firmware) as harness:
            up_host, up_port = harness.url.removeprefix("socket://").rsplit(":", 1)
            upstream = socket.create_connection((up_host, int(up_port)))
            where = [f"tcp:{a[0]}:{a[1]}" for a in (s.getsockname() for s in servers)]
            where += [f"udp:{h}:{p} (out)" for h, p in outs]
            print(f"rig: an emulated Uno ({args.profile}, seed {args.seed}) serves MAVLink on "
                  f"{', '.join(where)} at {args.speed:g}x real time; Ctrl-C stops", flush=True)
            try:
                relay = Relay(upstream, servers, udp,
                              log=lambda m: print(f"rig: {m}", flush=True))
                relay.run(stop)
            except KeyboardInterrupt:
                pass
            finally:
                stop.set()
                upstream.close()
    finally:
        for s in servers + udp:
            s.close()
    return 0
