"""The emulator harness's one build recipe (gcc against Debian's libsimavr): the Makefile's
`harness` target runs it in a checkout, and an installed rig runs it on first use into the
per-user cache (rig.paths.BUILD).
"""

import os
import subprocess
import sys
from pathlib import Path

from rig import RigError
from rig.paths import DATA

SOURCES = Path(__file__).resolve().parent / "harness"
REGISTERS = DATA / "firmware"
"""The chip's registers, firmware/mpu6050_regs.h, are the firmware driver's (the wheel carries
a copy in rig/data/firmware)."""
CFLAGS = ["-O2", "-std=gnu11", "-Wall", "-Wextra", "-ffp-contract=off", f"-I{REGISTERS}"]


def build_harness(out: Path) -> None:
    """Compile the harness into `out` (through a temporary file: a running one is not hit)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    simavr = subprocess.run(["pkg-config", "--cflags", "--libs", "simavr"], capture_output=True,
                            text=True)
    if simavr.returncode != 0:
        raise RigError("pkg-config does not know simavr; install Debian's libsimavr-dev, "
                       "libelf-dev and pkg-config")
    tmp = out.with_name(f".{out.name}.{os.getpid()}")
    cmd = ["gcc", *CFLAGS, "-o", str(tmp), *sorted(str(p) for p in SOURCES.glob("*.c")),
           *simavr.stdout.split(), "-lelf", "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RigError(f"building the emulator harness failed; fix the errors gcc gives:\n"
                       f"{r.stderr.strip()}")
    os.replace(tmp, out)


def main() -> None:
    """The Makefile's entry: the output path is the one argument. (Not `python -m`: rig.sim
    imports this module, which -m would then run a second time.)"""
    try:
        build_harness(Path(sys.argv[1]))
    except (RigError, IndexError) as err:
        print(f"rig.sim.build: {err or 'give the output path'}", file=sys.stderr)
        sys.exit(2)
