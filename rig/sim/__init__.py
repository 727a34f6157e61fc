"""rig.sim: the emulated Uno. Runs `build/sim/rig-harness` (simavr 1.6 + an emulated MPU6050)
on an ELF and talks to it through the seams in docs/interfaces.md: the stimulus stream on its
stdin, the UART as a pyserial URL, the events file.

The harness runs in lockstep with the stimulus: it blocks whenever it needs a sample the host
has not sent yet. So the stimulus is written by a background thread, and whoever reads the UART
must do so in another thread (or use `capture_uart`); writing the stream and then reading the
UART from one thread can deadlock once the buffers between them fill.
"""

from __future__ import annotations

import fcntl
import os
import queue
import select
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import threading
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import serial

from rig import RigError
from rig.paths import CHECKOUT, HARNESS, OPTIBOOT_HEX, ROOT, TESTFW
from rig.sim import probes
from rig.sim.build import REGISTERS, SOURCES, build_harness

CPU_HZ = 16_000_000
CYCLES_PER_SAMPLE = 16_000  # one stimulus sample: 1 ms of simulated time

REALTIME_NICE = -10
"""A real-time harness stands in for a board, which never waits for the host's other work:
where the system allows it (CAP_SYS_NICE, as root in CI), the harness and the threads that
feed it run at this nice, ahead of the machine's other processes; elsewhere as the caller."""


def realtime_priority(tid: int = 0) -> bool:
    """Run the thread or process `tid` (0: the calling thread) at REALTIME_NICE, where allowed."""
    try:
        os.setpriority(os.PRIO_PROCESS, tid, REALTIME_NICE)
    except OSError:  # not permitted here: the real-time parts run as everything else
        return False
    return True


HEADER = b"RIGS" + struct.pack("<HH", 1, 0)
_SAMPLE = np.dtype([("type", "u1"), ("v", "<f8", (7,))])

EXIT_MESSAGES = {
    2: "the harness rejected its arguments or the input",
    3: "the stimulus stream ended without an E record (call end())",
    4: "the firmware crashed",
    5: "the UART client disconnected before the stimulus ended",
}


def encode_samples(samples) -> bytes:
    """`S` records for an (N, 7) array: ax ay az (m/s²), wx wy wz (rad/s), T (°C) per row."""
    arr = np.asarray(samples, dtype=float).reshape(-1, 7)
    rec = np.empty(len(arr), dtype=_SAMPLE)
    rec["type"] = ord("S")
    rec["v"] = arr
    return rec.tobytes()


def encode_uart(data: bytes) -> bytes:
    """`U` records carrying bytes for the firmware's UART RX (split at 65535 bytes)."""
    out = bytearray()
    for i in range(0, len(data), 0xFFFF):
        chunk = data[i : i + 0xFFFF]
        out += b"U" + struct.pack("<H", len(chunk)) + chunk
    return bytes(out)


def encode_fault(fault: int, value: float) -> bytes:
    """An `F` record: fault id (rig/sim/faults.py) with its value, from now on."""
    return b"F" + struct.pack("<Bd", fault, value)


@dataclass
class Events:
    """The harness's side channel, parsed. Cycles are absolute simulated cycles (16 MHz)."""

    int_cycles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Cycle at which the MPU6050 asserted INT: at most one per latched sample, for the causes
    INT_ENABLE selects (data-ready: every sample; FIFO overflow; a DMP packet)."""
    int_sleep: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Cycles the AVR had slept in total at each data-ready: CPU duty from outside."""
    pin_cycles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Cycles of the debug pin (PB0) edges; `pin_levels` holds the level after each."""
    pin_levels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    resets: list[tuple[int, str]] = field(default_factory=list)
    """(cycle, cause): power-on, watchdog, brown-out or external."""
    faults: list[tuple[int, int, float]] = field(default_factory=list)
    """(cycle, fault id, value) as applied from the stimulus."""
    tx: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    """(cycle, bytes): UART bytes handed to the client by that cycle (after link faults), one
    row per chip tick at which the count changed: places received frames in simulated time."""
    rx_lost: int = 0
    """Bytes sent to the firmware that it did not read in time (lost as in the USART's data
    overrun)."""
    crash: tuple[int, int] | None = None
    """(cycle, program counter) if the firmware crashed."""
    sample_cycles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Cycle of each sample the chip latched (its data-ready, whatever INT_ENABLE says)."""
    reg_writes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    """(cycle, register, value): every register write the firmware made to the chip."""
    tx_bytes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    """(UDR write cycle, cycle its stop bit ends) of each UART byte sent, with tx_bytes=True."""
    exit_cycle: int | None = None
    exit_status: int | None = None

    @classmethod
    def parse(cls, text: str) -> Events:
        ints, pins, tx, ev = [], [], [], cls()
        latched, regs, txb = [], [], []
        lines = text.split("\n")[:-1]  # a killed harness may leave a cut last line
        for line in lines:
            kind, *f = line.split()
            if kind == "int":
                ints.append((int(f[0]), int(f[1])))
            elif kind == "pin":
                pins.append((int(f[0]), int(f[1])))
            elif kind == "reset":
                ev.resets.append((int(f[0]), f[1]))
            elif kind == "tx":
                tx.append((int(f[0]), int(f[1])))
            elif kind == "sample":
                latched.append(int(f[0]))
            elif kind == "reg":
                regs.append((int(f[0]), int(f[1]), int(f[2])))
            elif kind == "txb":
                txb.append((int(f[0]), int(f[1])))
            elif kind == "fault":
                ev.faults.append((int(f[0]), int(f[1]), float(f[2])))
            elif kind == "rxlost":
                ev.rx_lost = int(f[0])
            elif kind == "crash":
                ev.crash = (int(f[0]), int(f[1], 16))
            elif kind == "exit":
                ev.exit_cycle, ev.exit_status = int(f[0]), int(f[1])
        ia = np.array(ints, dtype=np.int64).reshape(-1, 2)
        ev.int_cycles, ev.int_sleep = ia[:, 0], ia[:, 1]
        ev.tx = np.array(tx, dtype=np.int64).reshape(-1, 2)
        ev.sample_cycles = np.array(latched, dtype=np.int64)
        ev.reg_writes = np.array(regs, dtype=np.int64).reshape(-1, 3)
        ev.tx_bytes = np.array(txb, dtype=np.int64).reshape(-1, 2)
        pa = np.array(pins, dtype=np.int64).reshape(-1, 2)
        ev.pin_cycles, ev.pin_levels = pa[:, 0], pa[:, 1].astype(np.int8)
        return ev


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def fw_elf(name: str) -> Path:
    """Path of a test firmware ELF (firmware/testfw/NAME.c), built on demand."""
    return TESTFW / f"{name}.elf"


def _sources_newer(target: Path, *globs: str) -> bool:
    if not target.exists():
        return True
    t = target.stat().st_mtime
    return any(p.stat().st_mtime > t for g in globs for p in ROOT.glob(g))


def ensure_built(optiboot: bool = False) -> None:
    """Build the harness and the test firmwares if they are missing or older than sources, and
    Optiboot if it is asked for and missing (only the Uno's boot path needs arduino-core-avr).
    An installed rig builds the harness alone, into the per-user cache."""
    if not CHECKOUT:
        if optiboot and not OPTIBOOT_HEX.exists():
            raise RigError("the Uno's boot path (Optiboot) is built from rig's repository "
                           "(`make optiboot` there); an installed rig runs firmware without it")
        newest = max(p.stat().st_mtime for p in [*SOURCES.iterdir(), *REGISTERS.iterdir()])
        HARNESS.parent.mkdir(parents=True, exist_ok=True)
        with open(HARNESS.parent / ".build.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # parallel test workers: one build at a time
            if not HARNESS.exists() or HARNESS.stat().st_mtime < newest:
                build_harness(HARNESS)
        return
    stale = _sources_newer(HARNESS, "rig/sim/harness/*.[ch]", "firmware/mpu6050_regs.h") or any(
        _sources_newer(fw_elf(src.stem), "firmware/testfw/*.[ch]")
        for src in (ROOT / "firmware" / "testfw").glob("*.c")
    )
    optiboot = optiboot and not OPTIBOOT_HEX.exists()
    if not (stale or optiboot):
        return
    HARNESS.parent.mkdir(parents=True, exist_ok=True)
    with open(HARNESS.parent / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # parallel test workers: one make at a time
        r = subprocess.run(["make", "-s", "-C", str(ROOT), "harness", "testfw",
                            *(["optiboot"] if optiboot else [])],
                           capture_output=True, text=True)
    if r.returncode != 0:
        raise RigError(f"building the emulator harness failed; run `make harness optiboot "
                       f"testfw` in {ROOT} and fix the errors:\n{r.stderr.strip()}")


class Harness:
    """One emulated Uno running `elf`, as a context manager that always reaps the process.

    Typical use::

        with Harness(elf) as h:
            h.capture_uart()              # or: serial.serial_for_url(h.url) in your own thread
            h.send_samples(samples)       # (N, 7): a[3] m/s², w[3] rad/s, T °C
            h.send_uart(b"...")           # reaches the firmware at the next sample, in order
            h.end()
            h.wait()                      # RigError on a non-zero exit
        h.events.int_cycles, h.uart_bytes, h.probe_records

    uart: "tcp" (127.0.0.1, a free port), "tcp:HOST:PORT" or "pty". eeprom: file the EEPROM is
    loaded from and saved to at exit (a power cycle keeps it). mpu_addr, who_am_i,
    accel_factory: the emulated chip (address 0x68/0x69, WHO_AM_I, XA/YA/ZA_OFFS reset values).
    realtime: pace simulated time to the wall clock; clock_ppm: the emulated chip's sample clock
    error, which in real time makes simulated time (the chip's samples pace the AVR) run that
    much faster than the wall clock. drain_ms: simulated time run after end().
    uno: boot as a Uno does, through Optiboot in the boot section (`bootloader`, Debian's by
    default), the port's open an external reset (reset_on_open, on by default with uno); flash:
    the file that keeps the whole flash across runs (loaded if it exists and elf is None);
    blank: Optiboot and an empty application area, elf None.
    """

    QUEUE_CHUNKS = 64
    """Stimulus chunks queued ahead of the harness: send_* blocks beyond, so long profiles
    stream instead of piling up in memory."""

    def __init__(self, elf, *, uart: str = "tcp", eeprom=None, mpu_addr: int = 0x68,
                 who_am_i: int = 0x68, accel_factory=None, realtime: bool = False,
                 clock_ppm: float = 0.0, drain_ms: int = 20, extra_args=(),
                 start_timeout: float = 10.0, probes=(), uno: bool = False,
                 bootloader=None, flash=None, blank: bool = False,
                 reset_on_open: bool | None = None, tx_bytes: bool = False):
        self.elf = Path(elf) if elf is not None else None
        self.uno, self.blank = uno or blank or flash is not None, blank
        self.bootloader = Path(bootloader) if bootloader else OPTIBOOT_HEX
        self.flash = Path(flash) if flash else None
        self.reset_on_open = self.uno if reset_on_open is None else reset_on_open
        self.uart = uart
        self.eeprom = Path(eeprom) if eeprom else None
        self.mpu_addr, self.who_am_i = mpu_addr, who_am_i
        self.accel_factory = accel_factory
        self.realtime, self.drain_ms = realtime, drain_ms
        self.clock_ppm = float(clock_ppm)
        self.extra_args = list(extra_args)
        self.tx_bytes = tx_bytes
        """Log each UART byte's cycles (Events.tx_bytes): output latency of any firmware."""
        self.start_timeout = start_timeout
        self.probes = list(probes)
        """rig.sim.probes.Probe: variables copied from the AVR's memory at their moments."""
        self.probe_records: list | None = None
        """One structured array per probe (rig.sim.probes.read), available after wait()."""
        self.url: str | None = None
        """The UART as a pyserial URL: socket://127.0.0.1:PORT, or a /dev/pts/N path."""
        self.events: Events | None = None
        """Parsed side channel, available after wait()."""
        self.returncode: int | None = None
        self.stderr = ""
        self._proc: subprocess.Popen | None = None
        self._tmp: str | None = None
        self._q: queue.Queue = queue.Queue(self.QUEUE_CHUNKS)
        self._feeder: threading.Thread | None = None
        self._uart_buf = bytearray()
        self._uart_thread: threading.Thread | None = None
        self._serial = None

    # --- life cycle ------------------------------------------------------------------------
    def __enter__(self) -> Harness:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def command(self) -> list[str]:
        """The harness command line this object runs."""
        cmd = [str(HARNESS), *(["--elf", str(self.elf)] if self.elf else []),
               "--events", self.events_path,
               "--drain-ms", str(self.drain_ms), "--mpu-addr", hex(self.mpu_addr),
               "--who-am-i", hex(self.who_am_i),
               "--uart", {"pty": "pty", "tcp": "tcp:127.0.0.1:0"}.get(self.uart, self.uart)]
        if self.eeprom:
            cmd += ["--eeprom", str(self.eeprom)]
        if self.uno:
            cmd += ["--uno", "--bootloader", str(self.bootloader)]
        if self.flash:
            cmd += ["--flash", str(self.flash)]
        if self.blank:
            cmd.append("--blank")
        if self.reset_on_open:
            cmd.append("--reset-on-open")
        if self.tx_bytes:
            cmd.append("--tx-bytes")
        if self.accel_factory is not None:
            cmd += ["--accel-factory", ",".join(str(int(v)) for v in self.accel_factory)]
        if self.probes:
            cmd += probes.harness_args(self.probes, os.path.join(self._tmp, "probes.bin"))
        if self.realtime:
            cmd.append("--realtime")
            if self.clock_ppm:
                cmd += ["--clock-ppm", repr(self.clock_ppm)]
        return cmd + self.extra_args

    @property
    def events_path(self) -> str:
        return os.path.join(self._tmp, "events.txt")

    def start(self) -> None:
        """Start the harness and wait for its `uart ...` line; self.url is then set."""
        ensure_built(optiboot=self.uno and self.bootloader == OPTIBOOT_HEX)
        self._tmp = tempfile.mkdtemp(prefix="rig-sim-")
        self._stderr_file = open(os.path.join(self._tmp, "stderr.txt"), "w+b")
        try:
            self._proc = subprocess.Popen(self.command(), stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=self._stderr_file,
                                          start_new_session=True)  # Ctrl-C is ours to handle
            # Even a Harness nobody closes is killed when it is collected or Python exits.
            self._finalizer = weakref.finalize(self, _kill, self._proc)
            if self.realtime:
                realtime_priority(self._proc.pid)
            ready, _, _ = select.select([self._proc.stdout], [], [], self.start_timeout)
            line = self._proc.stdout.readline().decode() if ready else ""
            if not line.startswith("uart "):
                try:
                    self._proc.wait(timeout=1)
                except subprocess.TimeoutExpired:
                    pass
                else:
                    self._raise_for_status()
                raise RigError(f"rig-harness did not announce its UART within "
                               f"{self.start_timeout} s; run `{' '.join(self.command())}` by hand")
            self.url = line.split(None, 1)[1].strip()
            self._q.put(HEADER)
            self._feeder = threading.Thread(target=self._feed, name="rig-sim-stimulus",
                                            daemon=True)
            self._feeder.start()
        except BaseException:
            self.close()
            raise

    def _feed(self) -> None:
        """Background writer: the harness reads stdin only as simulated time needs it."""
        stdin = self._proc.stdin
        if self.realtime:
            realtime_priority()
        try:
            while (chunk := self._q.get()) is not None:
                stdin.write(chunk)
                stdin.flush()  # a record left in the buffer would stall the lockstep
            stdin.close()
        except (BrokenPipeError, ValueError, OSError):
            # The harness has gone (wait() says why): keep draining so senders never block.
            while self._q.get() is not None:
                pass

    # --- stimulus ------------------------------------------------------------------------------
    def send_samples(self, samples) -> None:
        """Queue stimulus samples, (N, 7): a[3] m/s², w[3] rad/s, T °C; one row per 1 ms."""
        self._q.put(encode_samples(samples))

    def send_uart(self, data: bytes) -> None:
        """Queue bytes for the firmware's UART RX, in stream order with the samples: they are
        delivered from the start of the next sample sent after them."""
        self._q.put(encode_uart(bytes(data)))

    def send_fault(self, fault: int, value: float) -> None:
        """Queue a fault record (ids in rig/sim/faults.py)."""
        self._q.put(encode_fault(fault, value))

    def send_raw(self, data: bytes) -> None:
        """Queue raw stream bytes (for tests of the stream format itself)."""
        self._q.put(bytes(data))

    def end(self, *, close: bool = True) -> None:
        """End the stimulus (`E`); the harness drains --drain-ms, saves EEPROM and exits 0.
        close=False only closes stdin (no `E`), which the harness reports as exit 3."""
        if close:
            self._q.put(b"E")
        self._q.put(None)

    def press_reset(self) -> None:
        """An external reset (the reset button): at whatever simulated time the signal lands,
        so for interactive use, not for deterministic runs."""
        self._proc.send_signal(signal.SIGUSR1)

    # --- UART ----------------------------------------------------------------------------------
    def open_uart(self, timeout: float = 1.0):
        """A pyserial object connected to the firmware's UART (closed by close())."""

        self._serial = serial.serial_for_url(self.url, timeout=timeout)
        return self._serial

    def capture_uart(self) -> None:
        """Connect to the UART and collect everything the firmware sends, in a thread, until
        the harness closes it; read it as `uart_bytes` after wait(). (A plain socket or fd:
        pyserial's socket read drops the bytes it holds when the peer closes.)"""
        if self.url.startswith("socket://"):
            host, port = self.url[len("socket://"):].rsplit(":", 1)
            sock = socket.create_connection((host, int(port)))
            recv, done = (lambda: sock.recv(65536)), sock.close
        else:
            fd = os.open(self.url, os.O_RDONLY | os.O_NOCTTY)
            recv, done = (lambda: os.read(fd, 65536)), (lambda: os.close(fd))

        def reader():
            try:
                while chunk := recv():
                    self._uart_buf += chunk
            except OSError:
                pass  # connection reset or the pty gone: the harness ended
            finally:
                done()

        self._uart_thread = threading.Thread(target=reader, name="rig-sim-uart", daemon=True)
        self._uart_thread.start()

    @property
    def uart_bytes(self) -> bytes:
        """What the firmware sent on its UART (with capture_uart)."""
        return bytes(self._uart_buf)

    # --- ending -------------------------------------------------------------------------------
    def wait(self, timeout: float | None = 60.0) -> Events:
        """Wait for the harness to exit, parse the events; RigError on a non-zero status."""
        try:
            self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.close()
            raise RigError(f"rig-harness did not finish within {timeout} s; is the stimulus "
                           f"ended with end() and the UART read?") from None
        if self._uart_thread:
            self._uart_thread.join(timeout=5)
        self._raise_for_status()
        return self.events

    def _raise_for_status(self) -> None:
        self.returncode = self._proc.returncode
        self._stderr_file.seek(0)
        self.stderr = self._stderr_file.read().decode(errors="replace").strip()
        if os.path.exists(self.events_path):
            with open(self.events_path) as f:
                self.events = Events.parse(f.read())
        probe_file = os.path.join(self._tmp, "probes.bin")
        if self.probes and os.path.exists(probe_file):
            self.probe_records = probes.read(probe_file, self.probes)
        if self.returncode == 0:
            return
        what = EXIT_MESSAGES.get(self.returncode)
        if what is None and self.returncode < 0:
            what = f"rig-harness was killed by signal {signal.Signals(-self.returncode).name}"
        raise RigError(f"{what or f'rig-harness exited with {self.returncode}'}: "
                       f"{self.stderr or '(no message)'}")

    def power_off(self, timeout: float = 10.0) -> None:
        """Switch the board off: the harness ends on SIGTERM, saving its EEPROM and flash files
        as at any end of a run (close() kills it, saving nothing)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                pass  # close() kills it

    def close(self) -> None:
        """Kill the harness if it still runs, reap it, release its port and files."""
        if self._proc is not None:
            _kill(self._proc)
            if self._feeder and self._feeder.is_alive():
                self._q.put(None)  # it is writing (now failing) or waiting: either way it ends
                self._feeder.join(timeout=5)
            for f in (self._proc.stdin, self._proc.stdout):
                try:
                    f.close()
                except (BrokenPipeError, OSError):
                    pass
        if self._serial is not None:
            self._serial.close()
        if self._uart_thread:
            self._uart_thread.join(timeout=5)
        if self._tmp:
            self._stderr_file.close()
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None
