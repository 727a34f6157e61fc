"""Scaling: wall time of the HIL suite (`pytest -m hil`) with pytest-xdist at 1 and 2 workers,
each a subprocess. Runs last: with 2 workers it uses both cores. The emulated units' cached
calibrations (build/sim/units) are already there from the other sections, so both runs see
the same warm cache."""

import re
import subprocess
import sys
import time

from benchmarks import common

WORKERS = (1, 2)
TIMEOUT_S = 1500


def suite(workers: int) -> dict:
    # tests/hil named so that a unit test being edited elsewhere cannot break collection
    cmd = [sys.executable, "-m", "pytest", "-m", "hil", "-q", "-n", str(workers), "tests/hil"]
    start = time.perf_counter()
    r = subprocess.run(cmd, cwd=common.ROOT, capture_output=True, text=True, timeout=TIMEOUT_S)
    wall = time.perf_counter() - start
    summary = next((line.strip("= ") for line in reversed(r.stdout.splitlines())
                    if re.search(r"\d+ (passed|failed|error)", line)), r.stdout[-200:])
    return {"workers": workers, "wall_s": wall, "exit_status": r.returncode,
            "summary": summary}


def run() -> dict:
    common.need_firmware()
    out = {f"n{w}": suite(w) for w in WORKERS}
    out["speedup_n2_over_n1"] = out["n1"]["wall_s"] / out["n2"]["wall_s"]
    return out
