"""The estimation core alone on the emulated ATmega328P (bench/avr/core_cycles.c): cycles per
stage of the default pipeline and of the thesis's, on the same counts. The Uno image leaves
the thesis's pipeline out (it does not fit beside ours), so this is where its cycles come
from. Same compiler and flags as the firmware image."""

import struct
import subprocess

import numpy as np

from bench import common
from rig import RigError, paths
from rig.sim import Harness

SOURCE = common.HERE / "avr" / "core_cycles.c"
ELF = paths.BUILD / "bench" / "core_cycles.elf"
STAGES = ("filter", "fusion", "integration", "output")
PIPELINES = ("default", "seed")
MAX_SAMPLE_MS = 20  # simulated time allowed per sample before the run is called hung


def build() -> None:
    core = sorted((paths.ROOT / "firmware" / "core").glob("*.c"))
    sources = [SOURCE, *core]
    if ELF.exists() and all(s.stat().st_mtime < ELF.stat().st_mtime for s in sources):
        return
    ELF.parent.mkdir(parents=True, exist_ok=True)
    cmd = ["avr-gcc", "-mmcu=atmega328p", "-DF_CPU=16000000UL", "-Os", "-std=gnu11", "-Wall",
           "-Wextra", "-Werror", "-ffunction-sections", "-fdata-sections", "-flto", "-mrelax",
           "-mcall-prologues", f"-I{paths.ROOT / 'firmware' / 'core'}", *map(str, sources),
           "-Wl,--gc-sections", "-lm", "-o", str(ELF)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RigError(f"building {ELF.name} failed:\n{r.stderr.strip()}")


def cycles(acc: np.ndarray, gyro: np.ndarray, acc_residual, gyro_residual) -> dict:
    """Per-sample cycles, {pipeline: {stage: (N,) array}}, for counts (N, 3) each."""
    build()
    n = len(acc)
    counts = np.hstack([acc, gyro]).astype("<i2")
    data = struct.pack("<6fH", *acc_residual, *gyro_residual, n) + counts.tobytes()
    need = n * len(PIPELINES) * len(STAGES) * 2
    still = np.tile([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0, 25.0], (100, 1))
    with Harness(ELF) as h:
        h.capture_uart()
        h.send_uart(data)
        sent_ms = 0
        while len(h.uart_bytes) < need:
            if sent_ms > n * MAX_SAMPLE_MS:
                raise RigError(f"{ELF.name} produced {len(h.uart_bytes)} of {need} bytes in "
                               f"{sent_ms} simulated ms: hung or crashed")
            h.send_samples(still)  # lockstep: simulated time runs as samples arrive
            sent_ms += len(still)
        h.end()
        h.wait(timeout=120)
        raw = np.frombuffer(h.uart_bytes[:need], "<u2").reshape(n, len(PIPELINES), len(STAGES))
    return {p: {s: raw[:, i, j].astype(np.int64) for j, s in enumerate(STAGES)}
            for i, p in enumerate(PIPELINES)}
