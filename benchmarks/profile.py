"""`python -m benchmarks.profile [PROFILE] [--rate HZ] [--top N] [--elf F --lines]`: where the
firmware's cycles go.

Runs one emulated session with the harness counting the cycles of every instruction at its
flash address (rig-harness --profile), folds the addresses into the ELF's functions
(avr-nm) and prints cycles per processed sample for the busiest functions. Interrupt entry
is counted at the interrupted instruction, sleeps at the sleep instruction ("(asleep)").
With --lines (and an ELF built with -g) the cycles are folded into source lines instead.
Exact, like every emulated cycle count; a tool for finding the next thing to make faster,
not a section of the benchmark results.
"""

import argparse
import bisect
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from rig import RigError, paths
from rig.procedures.run import RunOptions, run_profile
from rig.targets.sim import SimTarget

CPU_HZ = 16_000_000


def functions(elf: Path) -> tuple[list[int], list[str]]:
    """Start addresses (sorted) and names of the ELF's code symbols."""
    out = subprocess.run(["avr-nm", "-n", "--defined-only", str(elf)], capture_output=True,
                         text=True, check=True).stdout
    starts, names = [], []
    for line in out.splitlines():
        addr, kind, name = line.split(maxsplit=2)
        if kind.lower() == "t" and not name.startswith("."):
            starts.append(int(addr, 16))
            names.append(name)
    return starts, names


def source_lines(elf: Path) -> dict[int, str]:
    """Address -> "function file:line" from the ELF's line table (built with -g)."""
    out = subprocess.run(["avr-objdump", "-d", "-l", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    where, fn, line = {}, "?", "?"
    for text in out.splitlines():
        m = re.match(r"^[0-9a-f]+ <(.+)>:", text)
        if m:
            fn = m.group(1)
        elif text.startswith("/"):
            line = text.split("/")[-1].split(" ")[0]
        else:
            m = re.match(r"^\s+([0-9a-f]+):", text)
            if m:
                where[int(m.group(1), 16)] = f"{fn} {line}"
    return where


def sleep_addresses(elf: Path) -> set[int]:
    """Addresses of the instruction after each `sleep`, where simavr counts the sleep."""
    out = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    found = set()
    for line in out.splitlines():
        parts = line.split("\t")
        if len(parts) >= 3 and parts[2].strip().startswith("sleep"):
            addr = int(parts[0].strip().rstrip(":"), 16)
            found.update((addr, addr + 2))
    return found


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.profile",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("profile", nargs="?", default="still")
    ap.add_argument("--rate", type=int, default=1000)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--no-calibrate", action="store_true")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--from-s", type=float, default=2.0,
                    help="count from this simulated second on (after boot and set-up)")
    ap.add_argument("--elf", type=Path, help="firmware ELF (default: the built one)")
    ap.add_argument("--lines", action="store_true", help="fold into source lines (needs -g)")
    args = ap.parse_args(argv)
    elf = args.elf or paths.built(paths.FIRMWARE_ELF)
    with tempfile.TemporaryDirectory() as tmp:
        prof = Path(tmp) / "profile.txt"
        target = SimTarget(elf, harness_args=["--profile", str(prof), "--profile-from",
                                              str(int(args.from_s * CPU_HZ))])
        res = run_profile(target, RunOptions(
            args.profile, seed=1, rate_hz=args.rate, calibrate=not args.no_calibrate,
            params=dict(_param(ap, p) for p in args.param)))
        rows = [line.split() for line in prof.read_text().splitlines()]
    periods = (res.metrics["sim"]["sim_s"] - args.from_s) * args.rate
    starts, names = functions(elf)
    lines = source_lines(elf) if args.lines else {}
    asleep = sleep_addresses(elf)
    per_fn: dict[str, int] = {}
    total = 0
    for addr_s, cyc_s in rows:
        addr, cyc = int(addr_s, 16), int(cyc_s)
        if addr in asleep and cyc > 100:
            name = "(asleep)"
        else:
            i = bisect.bisect_right(starts, addr) - 1
            name = lines.get(addr) or (names[i] if i >= 0 else "?")
        per_fn[name] = per_fn.get(name, 0) + cyc
        total += cyc
    awake = total - per_fn.get("(asleep)", 0)
    print(f"{args.profile} at {args.rate} Hz from {args.from_s:g} s: cycles per sample period "
          f"({CPU_HZ // args.rate:,}), {awake / periods:,.0f} awake "
          f"({res.metrics['samples']['overruns']} overruns in the run)")
    for name, cyc in sorted(per_fn.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"{cyc / periods:10,.0f}  {100 * cyc / total:5.1f} %  {name}")
    return 0


def _param(ap: argparse.ArgumentParser, text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    try:
        return name, float(value)
    except ValueError:
        ap.error(f"--param {text}: give NAME=VALUE with a number, e.g. TLM_DIV=4")


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except RigError as err:   # a refused parameter, an unknown profile, an unbuilt firmware
        print(f"benchmarks.profile: {err}", file=sys.stderr)
        sys.exit(2)
