"""Firmware cycles per stage at 1 kHz on `rail`: the default pipeline beside the thesis's
(the seed configuration). Stage figures come from the firmware's RIG_TIMING (its own cycle
counter), per-sample compute from RIG_SAMPLE and CPU duty from the debug pin the emulator
timed; all are exact simulated cycles."""

import numpy as np

from bench import common
from rig import runner
from rig.target import SimTarget

STAGES = ("bus read", "filter", "fusion", "integration", "telemetry", "total")
PROFILE = "rail"


def measure(target, **config) -> dict:
    res = runner.run_profile(target, runner.RunOptions(PROFILE, seed=1, rate_hz=1000, **config))
    timing = res.capture.of_type("RIG_TIMING")
    if not timing:
        raise RuntimeError("the firmware sent no RIG_TIMING")
    means = np.array([t.stage_mean for t in timing], dtype=float)
    maxes = np.array([t.stage_max for t in timing], dtype=float)
    lat = res.metrics["latency"]
    return {
        "stage_mean": dict(zip(STAGES, means.mean(axis=0).tolist(), strict=True)),
        "stage_max": dict(zip(STAGES, maxes.max(axis=0).tolist(), strict=True)),
        "timing_messages": len(timing),
        "compute_cycles_p50": lat["compute_cycles_p50"],
        "compute_cycles_p99": lat["compute_cycles_p99"],
        "compute_cycles_max": lat["compute_cycles_max"],
        "cpu_duty": lat["cpu_duty"],
        "overruns": res.metrics["samples"]["overruns"],
        "samples_received": res.metrics["samples"]["received"],
        "samples_sent": res.metrics["samples"]["sent"],
    }


def run() -> dict:
    common.need_firmware()
    target = SimTarget()
    default = measure(target)
    seed = measure(target, **common.SEED_CONFIG)
    ratio = {s: seed["stage_mean"][s] / default["stage_mean"][s]
             if default["stage_mean"][s] else None for s in STAGES}
    return {"profile": PROFILE, "rate_hz": 1000, "budget_cycles": 16000,
            "default": default, "seed": seed, "seed_over_default_mean": ratio,
            "seed_over_default_p50": seed["compute_cycles_p50"] / default["compute_cycles_p50"]}
