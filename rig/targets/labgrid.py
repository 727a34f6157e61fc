"""rig on a labgrid farm: `--rig=labgrid:PLACE`, or `--rig=labgrid:TAG=VALUE,...` for any
place whose tags describe the unit wanted (docs/board-farm.md).

rig stays the test runner and labgrid the lab: rig asks labgrid's coordinator (LG_COORDINATOR,
as labgrid-client does) for a place through a reservation, as `labgrid-client reserve --wait`
would, so that waiting sessions are served in turn; it acquires the place, opens its serial
port (a NetworkSerialPort, served by the exporter's ser2net over RFC2217), flashes through the
exporter's local device when asked and the exporter is this host, runs the bench path
(rig.targets.board.SerialTarget) and releases the place and the reservation when the session ends,
however it ends. labgrid keeps an acquisition when its client goes away, so the release is
rig's to make: on an error, on Ctrl-C and on SIGTERM alike.
"""

import asyncio
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from rig import RigError
from rig.targets.avrdude import flash as flash_board
from rig.targets.board import SerialTarget

DEFAULT_COORDINATOR = "127.0.0.1:20408"
PROGRESS_EVERY_S = 5.0
POLL_S = 0.5
PORT_READY_S = 30.0
"""How long the exporter may take to start ser2net for an acquired place (it polls its
resources about once a second)."""


@dataclass(frozen=True)
class Request:
    """What a `labgrid:` spec asks for: a place by name, or any place with these tags."""

    spec: str
    filters: dict

    @property
    def wanted(self) -> str:
        if set(self.filters) == {"name"}:
            return f"place {self.filters['name']}"
        return "a place tagged " + ", ".join(f"{k}={v}" for k, v in sorted(self.filters.items()))


def parse(spec: str) -> Request:
    """`labgrid:PLACE` or `labgrid:TAG=VALUE[,TAG=VALUE...]` (RigError saying what is wrong)."""
    from labgrid.remote.common import TAG_KEY
    body = spec.split(":", 1)[1] if spec.startswith("labgrid:") else ""
    if not body:
        raise RigError(f"--rig {spec!r}: name a place, labgrid:PLACE, or its tags, "
                       "labgrid:TAG=VALUE,...")
    if "=" not in body:
        return Request(spec, {"name": body})
    filters = {}
    for pair in body.split(","):
        key, sep, value = pair.partition("=")
        if not sep or not value or not TAG_KEY.fullmatch(key):
            raise RigError(f"--rig {spec!r}: {pair!r} is no TAG=VALUE (a tag is lower case "
                           "letters, digits and _, starting with a letter, as labgrid's)")
        filters[key] = value
    return Request(spec, filters)


def cli_options(args) -> dict:
    """open_target's labgrid options from the rig command's: --rig-wait, progress on stderr."""
    if not args.rig.startswith("labgrid:"):
        return {}
    return {"wait_s": args.rig_wait,
            "progress": lambda text: print(f"rig: {text}", file=sys.stderr, flush=True)}


def coordinator_address() -> str:
    return os.environ.get("LG_COORDINATOR", DEFAULT_COORDINATOR)


_loop = None
_loop_lock = threading.Lock()


def _event_loop() -> asyncio.AbstractEventLoop:
    """The one event loop of labgrid's sessions in this process, on a thread of its own, so
    that their streams to the coordinator (place updates, keepalives) stay served while rig
    runs a profile (gRPC's asyncio layer serves one loop per process)."""
    global _loop
    with _loop_lock:
        if _loop is None:
            _loop = asyncio.new_event_loop()
            threading.Thread(target=_loop.run_forever, name="rig-labgrid", daemon=True).start()
        return _loop


class _Session:
    """labgrid's ClientSession, on rig's labgrid event loop: one per coordinator in a process
    (`_Session.open`), shared by the places it holds, as the coordinator knows a client by
    its connection and gRPC gives one process one connection to an address."""

    _open: dict = {}
    _lock = threading.Lock()

    @classmethod
    def open(cls, address: str) -> "_Session":
        with cls._lock:
            session = cls._open.get(address)
            if session is None:
                session = cls._open[address] = cls(address)
            session.users += 1
            return session

    def __init__(self, address: str):
        self.users = 0
        from labgrid.remote.client import ClientSession, Error
        self.address = address
        self.loop = _event_loop()

        async def start():
            session = ClientSession(address, self.loop)
            await session.start()
            return session
        try:
            self.client = self.call(start(), timeout=30)
        except (Error, OSError, TimeoutError) as e:
            raise RigError(f"no labgrid coordinator answers at {address} ({e}): start one "
                           "with `labgrid-coordinator` or set LG_COORDINATOR=HOST:PORT") from None

    def call(self, coro, timeout: float = 30.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def rpc(self, name: str, request, timeout: float = 30.0):
        """A coordinator call; its refusal becomes RigError with the coordinator's words."""
        import grpc

        async def go():
            response = await getattr(self.client.stub, name)(request)
            await self.client.sync_with_coordinator()  # the place updates it caused are in
            return response
        try:
            return self.call(go(), timeout)
        except grpc.aio.AioRpcError as e:
            raise RigError(f"the labgrid coordinator at {self.address} refused {name}: "
                           f"{e.details()}") from None

    def sync(self) -> None:
        self.call(self.client.sync_with_coordinator())

    @property
    def name(self) -> str:
        """Who this session is to the coordinator: labgrid's HOST/USER (LG_HOSTNAME,
        LG_USERNAME)."""
        return f"{self.client.gethostname()}/{self.client.getuser()}"

    def close(self) -> None:
        """One user fewer; the last closes the session."""
        with self._lock:
            self.users -= 1
            if self.users > 0:
                return
            del self._open[self.address]

        async def stop():
            await self.client.stop()
            await self.client.close()
        try:
            self.call(stop(), timeout=10)
        except Exception:  # the coordinator went first: nothing left to close
            pass


def _holders(places) -> str:
    """Who holds these places, for a sentence: `uno-1 (by host/alice)`."""
    return ", ".join(f"{p.name} (by {p.acquired or 'a reservation'})" for p in places)


class Place:
    """One acquired place, as a context manager: acquired on entry (waiting up to wait_s for
    it, reporting through progress), released with its reservation on exit.

    port: the RFC2217 URL of its serial port; local_port: the exporter's device when the
    exporter is this host (else None)."""

    def __init__(self, spec: str, *, wait_s: float = 0.0, progress=None):
        self.request = parse(spec)
        if not wait_s >= 0:
            raise RigError(f"--rig-wait {wait_s}: give the seconds to wait for a held place, "
                           "0 or more")
        self.wait_s = wait_s
        self.progress = progress or (lambda text: None)
        self.name = None
        self.port = None
        self.local_port = None
        self.acquire_s = None
        """Seconds from asking the coordinator to the place acquired and its port served."""
        self._session = None
        self._token = None
        self._previous_sigterm = None

    def __enter__(self):
        self._catch_sigterm()
        started = time.monotonic()
        try:
            self._session = _Session.open(coordinator_address())
            self._reserve(started)
            self._session.rpc("AcquirePlace", self._pb2().AcquirePlaceRequest(
                placename=self.name))
            self._serial_port()
        except BaseException:
            self.release()
            raise
        self.acquire_s = time.monotonic() - started
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    @staticmethod
    def _pb2():
        from labgrid.remote.generated import labgrid_coordinator_pb2
        return labgrid_coordinator_pb2

    def _matching(self) -> list:
        filters = self.request.filters
        places = self._session.client.places.values()
        return sorted((p for p in places
                       if all((p.name if k == "name" else p.tags.get(k)) == v
                              for k, v in filters.items())), key=lambda p: p.name)

    def _reserve(self, started: float) -> None:
        """A reservation for the request, waited on until the coordinator allocates a place
        (labgrid's scheduler serves waiting reservations by priority, then age)."""
        from labgrid.remote.common import Reservation, ReservationState
        pb2 = self._pb2()
        session = self._session
        matching = self._matching()
        if not matching:
            raise RigError(f"--rig {self.request.spec}: no place on the coordinator at "
                           f"{session.address} is {self.request.wanted.removeprefix('place ')}"
                           "; `labgrid-client places` lists them")
        mine = [p for p in matching if p.acquired == session.name]
        if mine and len(mine) == len(matching):
            raise RigError(f"{self.request.wanted} is already held by {session.name}, this "
                           f"host and user, in another session ({_holders(mine)}); end it, or "
                           f"`labgrid-client -p {mine[0].name} release`")
        response = session.rpc("CreateReservation", pb2.CreateReservationRequest(
            filters={"main": pb2.Reservation.Filter(filter=self.request.filters)}, prio=0))
        self._token = response.reservation.token
        told = started
        while True:
            res = Reservation.from_pb2(session.rpc("PollReservation", pb2.PollReservationRequest(
                token=self._token)).reservation)
            if res.state in (ReservationState.allocated, ReservationState.acquired):
                self.name = res.allocations["main"][0]
                return
            if res.state is not ReservationState.waiting:
                raise RigError(f"the labgrid reservation for {self.request.wanted} ended "
                               f"{res.state.name} before a place was free; try again")
            waited = time.monotonic() - started
            held = _holders(self._matching())
            if waited >= self.wait_s:
                if self.wait_s == 0:
                    raise RigError(f"{self.request.wanted} is held: {held}; wait for it with "
                                   "--rig-wait SECONDS, or choose another place")
                raise RigError(f"{self.request.wanted} is still held after {waited:.0f} s of "
                               f"waiting: {held}; try later, or choose another place")
            if time.monotonic() - told >= PROGRESS_EVERY_S:
                told = time.monotonic()
                self.progress(f"waiting for {self.request.wanted}, held: {held} "
                              f"({waited:.0f} of {self.wait_s:.0f} s)")
            time.sleep(POLL_S)

    def _serial_port(self) -> None:
        """The place's serial port, once its exporter serves it (ser2net is started when the
        place is acquired)."""
        session = self._session
        deadline = time.monotonic() + PORT_READY_S
        while True:
            session.sync()
            place = session.client.places[self.name]
            ports = []
            for exporter, group, cls, name in place.acquired_resources:
                entry = session.client.resources.get(exporter, {}).get(group, {}).get(name)
                if cls == "NetworkSerialPort" and entry is not None:
                    ports.append(entry)
            ready = [e for e in ports if e.avail and e.params.get("port")]
            if ready:
                break
            if time.monotonic() > deadline:
                what = "no serial port (NetworkSerialPort)" if not ports else \
                    "a serial port that its exporter did not start serving"
                raise RigError(f"labgrid place {self.name} has {what} within "
                               f"{PORT_READY_S:g} s; `labgrid-client -p {self.name} show` "
                               "tells what it matches")
            time.sleep(POLL_S)
        params = ready[0].params
        host = params["host"]
        # as labgrid's SerialDriver: ser2net acknowledges no modem-control change on a device
        # without those lines (a pty), and a board's DTR is no business of the link's
        self.port = f"rfc2217://{_url_host(host)}:{params['port']}?ign_set_control"
        path = params.get("extra", {}).get("path")
        if path and _is_this_host(host) and Path(path).exists():
            self.local_port = path

    def release(self) -> None:
        """Release the place and cancel the reservation (idempotent): a reservation left
        behind would keep the place for this user for another minute."""
        session, self._session = self._session, None
        try:
            if session is not None:
                pb2 = self._pb2()
                try:
                    if self.name is not None and \
                            session.client.places[self.name].acquired == session.name:
                        session.rpc("ReleasePlace", pb2.ReleasePlaceRequest(placename=self.name))
                finally:
                    if self._token is not None:
                        try:
                            session.rpc("CancelReservation",
                                        pb2.CancelReservationRequest(token=self._token))
                        except RigError:
                            pass  # it had expired: nothing holds the place any more
                        self._token = None
                    session.close()
        finally:
            self._restore_sigterm()

    def _catch_sigterm(self) -> None:
        """SIGTERM unwinds like Ctrl-C (KeyboardInterrupt) while the place is held, so that
        it is released; a handler someone else set (the rig command's) is left alone."""
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._previous_sigterm = signal.signal(signal.SIGTERM, _interrupt)

    def _restore_sigterm(self) -> None:
        if self._previous_sigterm is not None:
            signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _is_this_host(host: str) -> bool:
    if host in ("localhost", socket.gethostname(), socket.getfqdn()):
        return True
    try:
        return any(info[4][0].startswith("127.") or info[4][0] == "::1"
                   for info in socket.getaddrinfo(host, None))
    except OSError:
        return False


class LabgridTarget:
    """A board on a labgrid place: the place held for the target's life, its port opened
    as rig.targets.board.SerialTarget, flashed first when asked (avrdude speaks no RFC2217, so
    through the exporter's device, which only this host can reach)."""

    emulated = False

    def __init__(self, spec: str, *, baud: int = 1_000_000, firmware=None, mode: str = "inject",
                 flash: bool = False, wait_s: float = 0.0, progress=None):
        self.place = Place(spec, wait_s=wait_s, progress=progress).__enter__()
        try:
            if flash:
                if self.place.local_port is None:
                    raise RigError(f"--rig-flash: labgrid place {self.place.name}'s port is "
                                   "exported from another host, and avrdude speaks no RFC2217; "
                                   "flash it there with `rig flash --port DEVICE`")
                flashed = flash_board(self.place.local_port)
                if progress is not None:
                    progress(flashed)
            started = time.monotonic()
            self.serial = SerialTarget(self.place.port, baud=baud, firmware=firmware, mode=mode)
            self.open_s = time.monotonic() - started
            """Seconds from opening the port to the firmware's boot info (the board resets
            when ser2net opens its device, as a Uno does at DTR)."""
            if progress is not None:
                progress(f"labgrid place {self.place.name} acquired in "
                         f"{self.place.acquire_s:.2f} s; its port {self.place.port} open, the "
                         f"board booted, in {self.open_s:.2f} s")
        except BaseException:
            self.place.release()
            raise
        self.name = f"labgrid:{self.place.name}"

    def __getattr__(self, attr):
        # the rest of the bench path's interface (execute, reboot, boot, max_rate_hz ...)
        if attr == "serial":
            raise AttributeError(attr)
        return getattr(self.serial, attr)

    def close(self) -> None:
        try:
            self.serial.close()
        finally:
            self.place.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
