"""Shared by the sections: the machine, timing, and the sessions every section runs."""

import os
import platform
import resource
import subprocess
import time
from contextlib import contextmanager
from datetime import UTC, datetime

from rig import paths

ROOT = paths.ROOT
HERE = ROOT / "benchmarks"
SEEDS = tuple(range(1, 11))
"""The ten units every accuracy figure is judged on (issue 5's 'each of 10 seeds')."""
SEED_FILTER = "kalman"
"""The thesis's float pipeline is the core's seed configuration with this noise filter."""


def machine() -> dict:
    """Where and when the figures were taken."""
    cpu = "unknown"
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True).stdout.strip()
    fw_hash = paths.FIRMWARE_HASH.read_text().strip() if paths.FIRMWARE_HASH.exists() else None
    return {"date_utc": datetime.now(UTC).strftime("%Y-%m-%d %H:%M"), "nproc": os.cpu_count(),
            "cpu": cpu, "python": platform.python_version(), "git": rev,
            "firmware_hash": fw_hash}


def children_cpu_s() -> float:
    """CPU seconds (user + system) of all reaped child processes so far."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


@contextmanager
def stopwatch():
    """Wall and CPU time of a block: this process's (all threads) and its reaped children's."""
    t = {}
    wall, cpu, child = time.perf_counter(), time.process_time(), children_cpu_s()
    try:
        yield t
    finally:
        t["wall_s"] = time.perf_counter() - wall
        t["host_cpu_s"] = time.process_time() - cpu
        t["child_cpu_s"] = children_cpu_s() - child


def firmware_built() -> bool:
    return paths.FIRMWARE_ELF.is_file()


def need_firmware() -> None:
    from rig import RigError
    if not firmware_built():
        raise RigError(f"{paths.FIRMWARE_ELF.relative_to(ROOT)} is not built (`make firmware`)")
