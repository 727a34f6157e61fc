"""The estimation core alone on the emulated ATmega328P (benchmarks/avr/core_cycles.c): cycles per
stage of the default pipeline and of the thesis's, on the same counts, one image each. The Uno
image leaves the thesis's pipeline out (it does not fit beside ours), so this is where its
cycles come from. Same compiler and flags as the firmware image."""

import struct
import subprocess
from pathlib import Path

import numpy as np

from benchmarks import common
from rig import RigError, paths
from rig.sim import Harness

SOURCE = common.HERE / "avr" / "core_cycles.c"
STAGES = ("filter", "fusion", "integration", "update", "output")
PIPELINES = ("default", "seed")
MAX_SAMPLE_MS = 20  # simulated time allowed per sample before the run is called hung
# The firmware image's code generation flags (Makefile, $(BUILD)/firmware/ins.elf); the default
# pipeline's image leaves the seed out as the firmware does (INS_NO_SEED), so its code is the
# firmware's, and the seed's image is the same with the seed pipeline in.
FIRMWARE_FLAGS = ["-mmcu=atmega328p", "-DF_CPU=16000000UL", "-Os", "-std=gnu11", "-Wall",
                  "-Wextra", "-Werror", "-ffunction-sections", "-fdata-sections", "-flto",
                  "-mrelax", "-mcall-prologues", "-mstrict-X", "-fno-move-loop-invariants"]


def elf(pipeline: str):
    return paths.BUILD / "bench" / f"core_cycles_{pipeline}.elf"


def build(pipeline: str) -> None:
    core = sorted((paths.ROOT / "firmware" / "core").glob("*.c"))
    sources = [SOURCE, *core, Path(__file__)]
    out = elf(pipeline)
    if out.exists() and all(s.stat().st_mtime < out.stat().st_mtime for s in sources):
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    defines = ["-DBENCH_PIPELINE=INS_PIPELINE_DEFAULT", "-DINS_NO_SEED"] \
        if pipeline == "default" else ["-DBENCH_PIPELINE=INS_PIPELINE_SEED"]
    cmd = ["avr-gcc", *FIRMWARE_FLAGS, *defines, f"-I{paths.ROOT / 'firmware' / 'core'}",
           *map(str, sources[:-1]), "-Wl,--gc-sections", "-lm", "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RigError(f"building {out.name} failed:\n{r.stderr.strip()}")


def cycles(acc: np.ndarray, gyro: np.ndarray, acc_residual, gyro_residual) -> dict:
    """Per-sample cycles, {pipeline: {stage: (N,) array}}, for counts (N, 3) each."""
    return {p: _run(p, acc, gyro, acc_residual, gyro_residual) for p in PIPELINES}


def _run(pipeline: str, acc, gyro, acc_residual, gyro_residual) -> dict:
    build(pipeline)
    n = len(acc)
    counts = np.hstack([acc, gyro]).astype("<i2")
    data = struct.pack("<6fH", *acc_residual, *gyro_residual, n) + counts.tobytes()
    need = n * len(STAGES) * 2
    still = np.tile([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0, 25.0], (100, 1))
    name = elf(pipeline).name
    with Harness(elf(pipeline), extra_args=["--uart-flow"]) as h:   # it polls between samples
        h.capture_uart()
        h.send_uart(data)
        sent_ms = 0
        while len(h.uart_bytes) < need:
            if sent_ms > n * MAX_SAMPLE_MS:
                raise RigError(f"{name} produced {len(h.uart_bytes)} of {need} bytes in "
                               f"{sent_ms} simulated ms: hung or crashed")
            h.send_samples(still)  # lockstep: simulated time runs as samples arrive
            sent_ms += len(still)
        h.end()
        h.wait(timeout=120)
        raw = np.frombuffer(h.uart_bytes[:need], "<u2").reshape(n, len(STAGES))
    return {s: raw[:, j].astype(np.int64) for j, s in enumerate(STAGES)}
