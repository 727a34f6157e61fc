"""`rig live`: a live plot of acceleration, attitude and position from a running rig, what the
thesis did in MATLAB. The emulated Uno runs a profile at real time; a real one is read from its
port. With --save the plot is drawn off screen and written as a PNG; without a display --save is
needed."""

import collections
import threading
import time
from contextlib import contextmanager

import numpy as np

from rig import RigError, analysis
from rig.mavlink import dialect
from rig.mavlink.link import Link, LinkClosed
from rig.mavlink.messages import FIRMWARE_COMPONENT, FIRMWARE_SYSTEM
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
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    with _source(args) as link:
        traces = Traces(sample_rate(link))
        reader = threading.Thread(target=read, args=(link, traces, stop), daemon=True)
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


@contextmanager
def _source(args):
    """The link to watch: the emulated Uno (at real time, the profile on a loop) or a port."""
    if args.rig.startswith("labgrid:"):
        with Place(args.rig, **cli_options(args)) as place, \
                Link(place.port, baud=args.baud) as link:
            yield link
        return
    if args.rig != "sim":
        with Link(args.rig.split(":", 1)[1], baud=args.baud) as link:
            yield link
        return
    with looping_uno(args.profile, args.imu, args.seed,
                     firmware=args.firmware) as harness, Link(harness.url) as link:
        yield link
