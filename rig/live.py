"""`rig live`: a live plot of acceleration, attitude and position from a running rig, what the
thesis did in MATLAB. The emulated Uno runs a profile at real time; a real one is read from its
port. With --save the plot is drawn off screen and written as a PNG; without a display --save is
needed."""

import collections
import threading
import time
from contextlib import contextmanager

import numpy as np
import serial

from rig import RigError, analysis
from rig.mavlink import dialect
from rig.mavlink.link import Link, LinkClosed
from rig.mavlink.messages import FIRMWARE_COMPONENT, FIRMWARE_SYSTEM
from rig.model import description as describe
from rig.procedures import foreign
from rig.serve import looping_uno
from rig.targets.labgrid import Place, cli_options

WINDOW_S = 10.0  # seconds of history on screen


class Traces:
    """The newest WINDOW_S of RIG_SAMPLE records, filled by a reader thread."""

    def __init__(self, rate_hz: int = 1000):
        n = int(WINDOW_S * rate_hz)
        self.rows = collections.deque(maxlen=n)
        self.lock = threading.Lock()
        self.rate_hz = rate_hz

    def add(self, msg) -> None:
        with self.lock:
            roll, pitch = analysis.roll_pitch_from_up(np.array(msg.up, dtype=float))
            self.rows.append((msg.sample / self.rate_hz, *msg.acc_f, roll, pitch,
                              *(p * 1e-6 for p in msg.pos)))

    def add_attitude(self, t: float, roll: float, pitch: float) -> None:
        """One output of a described firmware: its roll and pitch (rad) only."""
        with self.lock:
            self.rows.append((t, *[np.nan] * 3, roll, pitch, *[np.nan] * 3))

    def arrays(self) -> np.ndarray:
        with self.lock:
            return np.array(self.rows, dtype=float).reshape(-1, 9)


def read(link: Link, traces: Traces, stop: threading.Event) -> None:
    try:
        while not stop.is_set():
            for msg in link.recv(0.1):
                if msg.get_type() == "RIG_SAMPLE":
                    traces.add(msg)
    except LinkClosed:
        stop.set()


def read_described(stream, desc, traces: Traces, stop: threading.Event) -> None:
    """A described firmware's roll and pitch as its text lines or MAVLink frames arrive, on
    the wall clock (its own time is not known)."""
    mav = foreign._mavlink() if desc.protocol == "mavlink" else None
    t0, pending = time.monotonic(), b""
    try:
        while not stop.is_set():
            chunk = stream.read(4096)
            now = time.monotonic() - t0
            if mav is not None:
                outputs = [(m.to_dict(), m.get_type()) for m in mav.parse_buffer(chunk) or []]
            else:
                *lines, pending = (pending + chunk).split(b"\n")
                outputs = [(foreign.parse_line(ln.decode("ascii", "replace").strip(), desc),
                            "line") for ln in lines]
            for values, kind in outputs:
                rp = foreign.roll_pitch(values, kind, desc) if values is not None else None
                if rp is not None:
                    traces.add_attitude(now, *rp)
    except (OSError, serial.SerialException):
        stop.set()


def draw(traces: Traces, fig, axes) -> None:
    a = traces.arrays()
    for ax in axes:
        ax.cla()
    if len(a):
        t = a[:, 0]
        axes[0].plot(t, a[:, 1:4], lw=0.7)
        axes[0].set(ylabel="accel counts", title="filtered acceleration x y z")
        axes[1].plot(t, np.degrees(a[:, 4:6]), lw=0.8)
        axes[1].set(ylabel="deg", title="roll, pitch")
        axes[2].plot(t, a[:, 6:9], lw=0.8)
        axes[2].set(xlabel="s", ylabel="m", title="position x y z")
    fig.tight_layout()


def live(args) -> int:
    import matplotlib
    if args.save:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends import BackendFilter, backend_registry

    if not args.save and plt.get_backend().lower() not in backend_registry.list_builtin(
            BackendFilter.INTERACTIVE):
        raise RigError("no display to plot on (matplotlib fell back to drawing off screen): give "
                       "--save FILE.png to write the plot there")
    stop = threading.Event()
    desc = _description(args)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    with _source(args, desc) as (link, stream):
        if desc is None:
            traces = Traces(sample_rate(link))
            reader = threading.Thread(target=read, args=(link, traces, stop), daemon=True)
        else:
            traces = Traces()
            reader = threading.Thread(target=read_described, args=(stream, desc, traces, stop),
                                      daemon=True)
        reader.start()
        deadline = time.monotonic() + args.seconds if args.seconds else None
        interactive = not args.save
        if interactive:
            plt.show(block=False)
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            draw(traces, fig, axes)
            if interactive:
                if not plt.fignum_exists(fig.number):
                    break
                plt.pause(0.1)
            else:
                time.sleep(0.1)
        stop.set()
        reader.join(timeout=2)
    draw(traces, fig, axes)
    if args.save:
        fig.savefig(args.save, dpi=90)
        print(f"rig: {len(traces.arrays())} samples plotted into {args.save}")
    return 0


def sample_rate(link: Link) -> int:
    """The firmware's RATE_HZ, the unit of the records' sample index (a board keeps the one it
    stored)."""
    link.send(dialect.module().MAVLink_param_request_read_message(
        FIRMWARE_SYSTEM, FIRMWARE_COMPONENT, b"RATE_HZ", -1))
    value = link.wait_for("PARAM_VALUE", timeout=2.0, condition=lambda m: m.param_id == "RATE_HZ")
    return int(value.param_value)


def _description(args):
    """A described firmware's description (--describe, or none for ours: None)."""
    desc = describe.load(args.describe) if args.describe else \
        foreign.default_description(args.firmware)
    if desc is None:
        raise RigError(f"--firmware {args.firmware} is not rig's: say how it speaks with "
                       "--describe FILE.toml (docs/any-firmware.md)")
    return None if desc.protocol == "rig" else desc


@contextmanager
def _source(args, desc):
    """What to watch, (link, None) for ours and (None, a byte stream) for a described
    firmware: the emulated Uno (at real time, the profile on a loop), a port or a labgrid
    place (ours only)."""
    port = args.rig.split(":", 1)[1] if args.rig.startswith("serial:") else None
    if desc is not None:
        if args.rig.startswith("labgrid:"):
            raise RigError(f"--rig {args.rig}: a described firmware is watched on the emulator "
                           "or a serial port for now")
        if port is not None:
            with serial.Serial(port, desc.baud, timeout=0.1) as stream:
                yield None, stream
            return
        with looping_uno(args.profile, args.imu, args.seed, firmware=args.firmware) as harness, \
                serial.serial_for_url(harness.url, timeout=0.1) as stream:
            yield None, stream
        return
    if args.rig.startswith("labgrid:"):
        with Place(args.rig, **cli_options(args)) as place, \
                Link(place.port, baud=args.baud) as link:
            yield link, None
        return
    if port is not None:
        with Link(port, baud=args.baud) as link:
            yield link, None
        return
    with looping_uno(args.profile, args.imu, args.seed,
                     firmware=args.firmware) as harness, Link(harness.url) as link:
        yield link, None
