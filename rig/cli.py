"""The `rig` command: acceptance check, profile runs, an emulated Uno for ground stations."""

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path

from rig import SEED_MAX, RigError, live, report, serve
from rig.mavlink import dialect
from rig.model import description as describe
from rig.procedures import accept, foreign, foreign_bench
from rig.procedures.run import RunOptions, prepare, run_profile
from rig.targets import capabilities, open_target
from rig.targets.avrdude import flash
from rig.targets.labgrid import cli_options
from rig.targets.ports import describe_ports

EXIT_PASS, EXIT_FAIL, EXIT_ERROR = 0, 1, 2
FLOAT32_MAX = 3.4028234663852886e38


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--param {text!r} is not NAME=VALUE (e.g. ACC_FS=8)")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--param {name}: {value!r} is not a number") from None
    # a MAVLink parameter travels as a float32
    if not math.isfinite(number) or abs(number) > FLOAT32_MAX:
        raise argparse.ArgumentTypeError(
            f"--param {name}={value}: give a finite number (a parameter is a float32, up to "
            f"{FLOAT32_MAX:.3g})")
    return name.strip().upper(), number


def seed_option(text: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if not 0 <= seed <= SEED_MAX:
        raise argparse.ArgumentTypeError(
            f"--seed {text}: give an integer from 0 to {SEED_MAX}")
    return seed


def _seconds(text: str) -> float:
    try:
        seconds = float(text)
    except ValueError:
        seconds = 0.0
    if not 0 < seconds < float("inf"):  # nan fails too
        raise argparse.ArgumentTypeError(f"--seconds {text}: give a positive number of seconds")
    return seconds


def _baud(text: str) -> int:
    # the firmware's UART runs at these two only (firmware/uart.c, uart_baud_valid)
    if text not in ("115200", "1000000"):
        raise argparse.ArgumentTypeError(
            f"--baud {text}: the firmware speaks 1000000 (its default) or 115200")
    return int(text)


def _rig_spec(text: str) -> str:
    if text == "sim" or any(text.startswith(kind) and len(text) > len(kind)
                            for kind in ("serial:", "labgrid:")):
        return text
    raise argparse.ArgumentTypeError(
        f"--rig {text!r}: use `sim` (the emulator), `serial:PORT` (e.g. serial:/dev/ttyACM0) "
        "or `labgrid:PLACE`")


def _add_target_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", type=_rig_spec, default="sim",
                   help="sim (emulated Uno, default), serial:PORT (a real Uno) or labgrid:PLACE "
                   "(a Uno on a labgrid farm, or labgrid:TAG=VALUE,...; coordinator "
                   "LG_COORDINATOR)")
    p.add_argument("--rig-wait", type=float, default=0.0, metavar="SECONDS",
                   help="labgrid: wait up to SECONDS for a place someone holds (default 0: "
                   "refuse at once, naming the holder)")
    p.add_argument("--baud", type=_baud, default=1_000_000,
                   help="serial baud rate of a board: 1000000 (default) or 115200")
    p.add_argument("--seed", type=seed_option, default=1,
                   help=f"seed of the emulated unit and its noise, 0..{SEED_MAX} (default 1)")
    p.add_argument("--imu", default="typical",
                   help="sensor error preset of fixtures/imu (ideal, typical, worst)")
    p.add_argument("--firmware", type=Path, default=None,
                   help="firmware to run: an ELF or an Intel HEX (default "
                   "build/firmware/ins.elf)")
    p.add_argument("--describe", type=Path, default=None, metavar="FILE.toml",
                   help="how to read the firmware: its output protocol, columns, probes "
                   "(docs/any-firmware.md; ours, firmware/ins.toml, is the default for our ELF)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rig", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("accept", help="calibration acceptance check of one unit",
                       description="Calibrate one unit on the still fixture (and, on the tilt "
                       "table, its scale and sample clock) and verify it against "
                       "fixtures/limits.toml. A board (--rig serial:PORT) is checked with its own "
                       "sensor: you are asked on the terminal to put it on the still fixture (and "
                       "to turn the tilt table through its orientations). Exit 0 pass, 1 fail, 2 "
                       "could not test.")
    _add_target_options(p)
    p.add_argument("--unit-id", default=None, help="unit identifier written into the record")
    p.add_argument("--fixture", default="still",
                   help="profile the fixture performs during the check (default still); "
                   "six-position, the tilt table, adds the scale calibration (on a board you "
                   "turn the table when asked)")
    p.add_argument("--store", action="store_true",
                   help="save the calibration to EEPROM, reboot (emulator: power-cycle), and "
                   "re-measure")
    p.add_argument("--json", type=Path, help="write the acceptance record as JSON")
    p.add_argument("--report", type=Path, help="write an HTML report with plots into DIR")

    p = sub.add_parser("run", help="run a motion profile and print its metrics",
                       description="Run a built-in profile (still, rail, tilt, tilt-roll, ...) "
                       "or a profile file, and print the metrics.")
    p.add_argument("profile", help="built-in profile name or path to a .toml profile")
    _add_target_options(p)
    p.add_argument("--rate", type=int, default=None, help="sample rate in Hz (100..1000)")
    p.add_argument("--filter", default=None, help="accel noise filter: none, kalman, noise, sma")
    p.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                   help="set a firmware parameter for this run (repeatable)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault (emulator only), e.g. nack@2.0")
    p.add_argument("--mode", choices=("inject", "physical"), default="inject",
                   help="a board: inject the profile as raw counts (rig's firmware), or a "
                   "person moves the unit on the fixtures, prompted on the terminal, while its "
                   "firmware reads its own sensor (compared at the fixtures' stops)")
    p.add_argument("--no-calibrate", action="store_true",
                   help="skip the unit's calibration (offsets and scale) before the run")
    p.add_argument("--instrument", choices=("probes", "uart"), default=None,
                   help="how each sample's outputs are read: probes (the emulator's default: "
                   "from the firmware's memory, the firmware as in service) or uart (its "
                   "RIG_SAMPLE records, one a sample; a board's only one)")
    p.add_argument("--json", type=Path, help="write the metrics JSON here")
    p.add_argument("--tlog", type=Path, help="record the MAVLink stream as a .tlog here")
    p.add_argument("--report", type=Path, help="write plots and the metrics into DIR")

    p = sub.add_parser("sim", help="the emulated Uno")
    simsub = p.add_subparsers(dest="sim_command", required=True, metavar="SIMCOMMAND")
    s = simsub.add_parser("serve", help="serve an emulated Uno to ground stations (TCP, UDP), "
                          "or on a pty for any serial tool",
                          description="An emulated Uno that boots through Optiboot, as a Uno "
                          "on USB does; on a pty each open of it resets it.")
    s.add_argument("--tcp", action="append", default=None, metavar="HOST:PORT",
                   help="address to listen on, several clients at a time (repeatable; default "
                   "127.0.0.1:5760)")
    s.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                   help="also send to a UDP station there, e.g. udp:127.0.0.1:14550 "
                   "(QGroundControl's default; repeatable)")
    s.add_argument("--pty", type=Path, default=None, metavar="LINK",
                   help="serve on a pty instead, LINK a symbolic link to it (real time; each "
                   "open resets the board)")
    s.add_argument("--blank", action="store_true",
                   help="Optiboot and an empty application area: flash it with `rig flash`")
    s.add_argument("--flash", type=Path, default=None, metavar="FILE",
                   help="keep the board's flash in FILE (loaded when it exists), so that a "
                   "flashed board stays flashed")
    s.add_argument("--bootloader", type=Path, default=None, metavar="HEX",
                   help="the boot section's image (default Optiboot for the ATmega328P, built "
                   "from Debian's arduino-core-avr)")
    s.add_argument("--firmware", type=Path, default=None,
                   help="firmware to serve: an ELF or an Intel HEX (default "
                   "build/firmware/ins.elf)")
    s.add_argument("--describe", type=Path, default=None, metavar="FILE.toml",
                   help="how the firmware speaks (docs/any-firmware.md): a text firmware is "
                   "served on --pty, a MAVLink one also on --tcp/--out")
    s.add_argument("--profile", default="still", help="profile streamed in a loop (default still)")
    s.add_argument("--seed", type=seed_option, default=1,
                   help=f"seed of the emulated unit, 0..{SEED_MAX} (default 1)")
    s.add_argument("--imu", default="typical", help="sensor error preset")
    s.add_argument("--expose", action="store_true",
                   help="allow --tcp on an address beyond loopback (no authentication: anyone "
                   "who reaches it can change parameters and calibrate)")
    s.add_argument("--speed", type=float, default=1.0, metavar="X",
                   help="run at X times real time (default 1; the emulator tops out near 2)")
    s.add_argument("--records", action="store_true",
                   help="keep the rig's instrument stream (a RIG_SAMPLE per sample, RIG_TIMING), "
                   "which stock dialects count as lost frames")

    p = sub.add_parser("dialect", help="the rig MAVLink dialect for stock tools",
                       description="Print where the generated pymavlink dialect is, or install "
                       "it into this environment's pymavlink as dialect `rig`, so that stock "
                       "tools decode rig's own messages: MAVLINK20=1 mavlogdump.py --dialect rig "
                       "FILE.tlog (also MAVExplorer, mavproxy.py --dialect rig).")
    p.add_argument("--install", action="store_true",
                   help="copy it into pymavlink/dialects/v20/rig.py (rerun after a rebuild)")

    p = sub.add_parser("flash", help="flash the firmware onto a Uno with avrdude")
    p.add_argument("--port", required=True, help="serial port of the Uno, e.g. /dev/ttyACM0")
    p.add_argument("--hex", type=Path, default=None, help="image (default build/firmware/ins.hex)")

    sub.add_parser("ports", help="list serial ports and guess which are Unos")

    p = sub.add_parser("live", help="live plot of acceleration, attitude and position",
                       description="Plot a running rig live: the emulated Uno at real time "
                       "(default) or a Uno on --rig serial:PORT.")
    _add_target_options(p)
    p.add_argument("--profile", default="still", help="profile the emulated fixture loops")
    p.add_argument("--seconds", type=_seconds, default=None,
                   help="stop after this long (default: when the plot window is closed)")
    p.add_argument("--save", type=Path, default=None,
                   help="draw off screen and write the plot as a PNG (no display needed)")
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that everything unwinds as on Ctrl-C: emulator
    processes killed, temporary folders removed, what was received kept."""


def _terminate(signum, frame):
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _command(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _command(args) -> int:
    try:
        if args.command == "ports":
            for line in describe_ports():
                print(line)
            return EXIT_PASS
        if args.command == "flash":
            print(f"rig: {flash(args.port, args.hex)}")
            return EXIT_PASS
        if args.command == "run":
            return _run(args)
        if args.command == "accept":
            return _accept(args)
        if args.command == "live":
            _check_outputs(args)
            return live.live(args)
        if args.command == "dialect":
            return dialect.command(args)
        if args.command == "sim":
            return serve.serve(args)
    except RigError as err:
        print(f"rig: {err}", file=sys.stderr)
        return EXIT_ERROR
    except (KeyboardInterrupt, Terminated) as stop:
        print(f"rig: {'terminated' if isinstance(stop, Terminated) else 'interrupted'}",
              file=sys.stderr)
        return EXIT_ERROR
    return EXIT_ERROR


def _check_outputs(args) -> None:
    """Where results go is checked before the run, so that a long run never ends in a write
    error (--report DIR may be new, its parent must exist)."""
    for option in ("json", "tlog", "report", "save"):
        path = getattr(args, option, None)
        if path is None:
            continue
        if option == "report" and path.exists() and not path.is_dir():
            raise RigError(f"--report {path}: is a file; give a directory (it may be new)")
        if option != "report" and path.is_dir():
            raise RigError(f"--{option} {path}: is a directory; give a file name")
        where = path if option == "report" and path.is_dir() else path.parent
        if not where.is_dir() or not os.access(where, os.W_OK):
            raise RigError(f"--{option} {path}: {where} is not a writable directory")


def _write_outputs(args, record: dict, write_report, show) -> None:
    """--json and --report, then the result on the terminal (`show`), which is shown even if a
    write fails (a disk filled or a directory removed during the run)."""
    try:
        if args.json:
            args.json.write_text(json.dumps(record, indent=2) + "\n")
        if args.report:
            write_report()
    except OSError as err:
        show()
        raise RigError(f"the result above was not saved: {err}") from None
    show()


def _run(args) -> int:
    _check_outputs(args)
    options = RunOptions(
        profile=args.profile, seed=args.seed, imu=args.imu, rate_hz=args.rate,
        filter=args.filter, params=dict(args.param), faults=args.fault,
        calibrate=not args.no_calibrate, tlog=args.tlog, firmware=args.firmware,
        instrument=args.instrument)
    if args.mode == "physical" and args.rig == "sim":
        raise RigError("--mode physical: a person moves a board on the fixtures; give --rig "
                       "serial:PORT")
    prepare(options, **capabilities(args.rig, args.mode))  # what cannot work, before opening
    foreign = _foreign_description(args)
    if foreign is not None:
        return _run_foreign(args, foreign)
    try:
        with open_target(args.rig, baud=args.baud, firmware=args.firmware, mode=args.mode,
                         **cli_options(args)) as target:
            result = run_profile(target, options, progress=sys.stdout.isatty())
    except (KeyboardInterrupt, Terminated):
        # the .tlog holds what arrived; a --json there is an earlier run's, not this one's
        if args.json is not None and args.json.is_file():
            args.json.unlink()
            print(f"rig: {args.json} (an earlier run's) removed: this run was not measured",
                  file=sys.stderr)
        raise

    def show():
        report.print_metrics(result.metrics)
        if result.error:
            print(f"rig: {result.error}", file=sys.stderr)
    _write_outputs(args, result.metrics, lambda: report.write_run(args.report, result), show)
    return EXIT_FAIL if result.error else EXIT_PASS


def _foreign_description(args):
    """The description of a firmware other than ours (read by rig.procedures.foreign), or
    None for ours (read through the rig protocol by rig.procedures.run)."""
    desc = describe.load(args.describe) if args.describe else \
        foreign.default_description(args.firmware)
    if desc is not None and desc.protocol == "rig":
        return None
    if args.rig.startswith("labgrid:"):
        raise RigError(f"--rig {args.rig}: a firmware other than rig's runs on the emulator "
                       "(--rig sim) or a board on its port (--rig serial:PORT --mode physical)")
    if args.rig != "sim":
        if args.mode != "physical":
            raise RigError(f"--rig {args.rig}: a firmware other than rig's takes no injected "
                           "samples; it reads its own sensor while you move the unit: add "
                           "--mode physical")
        if desc is None:
            raise RigError(f"--rig {args.rig}: say how the board's firmware speaks with "
                           "--describe FILE.toml (docs/any-firmware.md)")
        return desc
    if args.firmware is None:
        raise RigError(f"--describe {args.describe} describes a firmware of another protocol "
                       f"than rig's: give that firmware with --firmware FILE")
    return desc or False


def _run_foreign(args, desc) -> int:
    unsupported = [o for o, v in (("--rate", args.rate), ("--filter", args.filter),
                                  ("--param", args.param), ("--fault", args.fault),
                                  ("--instrument", args.instrument), ("--tlog", args.tlog),
                                  ("--report", args.report)) if v]
    if unsupported:
        raise RigError(f"{', '.join(unsupported)}: rig's own firmware only; a described "
                       "firmware sets its own rate and filter")
    if args.rig.startswith("serial:"):
        metrics, error = foreign_bench.run(args.rig.split(":", 1)[1], desc, args.profile,
                                           firmware=args.firmware)
    else:
        metrics, error = foreign.run(args.firmware, desc or None, args.profile,
                                     seed=args.seed, preset=args.imu)

    def show():
        report.print_metrics(metrics)
        if error:
            print(f"rig: {error}", file=sys.stderr)
    _write_outputs(args, metrics, lambda: None, show)
    return EXIT_FAIL if error else EXIT_PASS


def _accept(args) -> int:
    _check_outputs(args)
    try:
        with accept.open_unit(args) as unit:
            record = accept.accept(unit, unit_id=args.unit_id, store=args.store)
    except KeyboardInterrupt:  # the operator's Ctrl-C, at a prompt or during a rest
        raise RigError("the check was interrupted: the unit is not judged and no record was "
                       "written") from None
    _write_outputs(args, record, lambda: report.write_accept(args.report, record),
                   lambda: report.print_accept(record))
    return EXIT_PASS if record["passed"] else EXIT_FAIL
