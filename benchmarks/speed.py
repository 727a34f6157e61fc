"""Emulator speed: simulated seconds per wall second, and where the wall time goes.

Idle: the `idle` test firmware (sleeps) under a still stimulus, so the figure is simavr plus
the harness's chip model with no firmware work. Full: the real firmware on `rail` at each
rate with every sample observed (the metrics' sim.rtf): read by the emulator's probes with the
firmware as in service (the default), and at 1 kHz also through a RIG_SAMPLE per sample
(--instrument uart, the firmware twice as loaded). At 1 kHz the default run is then split by
process and thread (CPU seconds per simulated second) and profiled.
"""

import cProfile
import io
import os
import pstats
import threading
import time
from contextlib import contextmanager

import numpy as np

from benchmarks import common
from rig.mavlink.link import Parser
from rig.model import imu, motion
from rig.procedures.run import RunOptions, run_profile
from rig.procedures.session import BOOT_S, with_still_lead
from rig.procedures.units import calibrated_unit
from rig.sim import Harness, fw_elf
from rig.targets.base import CHUNK
from rig.targets.sim import SimTarget

CPU_HZ = 16_000_000
IDLE_SIM_S = 60
RATES = (100, 500, 1000)
TARGET_RTF = 10.0
PROFILE = "rail"
TOP = 10


def idle() -> dict:
    still = np.tile([0.0, 0.0, motion.STANDARD_GRAVITY, 0.0, 0.0, 0.0, 25.0], (1000, 1))
    with common.stopwatch() as t, Harness(fw_elf("idle")) as h:
        h.capture_uart()  # the harness starts once a UART client is connected
        for _ in range(IDLE_SIM_S):
            h.send_samples(still)
        h.end()
        h.wait(timeout=600)
    sim_s = IDLE_SIM_S + h.drain_ms / 1000
    return {"sim_s": sim_s, **t, "rtf": sim_s / t["wall_s"],
            "harness_cpu_per_sim_s": t["child_cpu_s"] / sim_s}


@contextmanager
def per_thread(profile: bool):
    """CPU seconds per thread started inside the block (by thread name) plus the calling
    thread's; with profile=True, one cProfile per thread on that thread's CPU clock (so time
    spent blocked in select or on a lock does not count), merged at the end."""
    cpu, profs = {}, []
    original = threading.Thread.run

    def run(self):
        prof = cProfile.Profile(time.thread_time) if profile else None
        start = time.thread_time()
        if prof:
            profs.append(prof)
            prof.enable()
        try:
            original(self)
        finally:
            if prof:
                prof.disable()
            cpu[self.name] = cpu.get(self.name, 0.0) + time.thread_time() - start

    threading.Thread.run = run
    main = cProfile.Profile(time.thread_time) if profile else None
    start = time.thread_time()
    if main:
        profs.append(main)
        main.enable()
    out = {"cpu": cpu, "profiles": profs}
    try:
        yield out
    finally:
        if main:
            main.disable()
        cpu["main (link + decode)"] = time.thread_time() - start
        threading.Thread.run = original


def full(rate_hz: int, profile: bool = False, instrument: str | None = None) -> dict:
    target = SimTarget()
    calibrated_unit(target, "typical", 1)  # cached before timing: not part of a run
    target.rig_samples()  # the ELF's symbols and DWARF read once per target, not per run
    with common.stopwatch() as t, per_thread(profile) as threads:
        res = run_profile(target, RunOptions(PROFILE, seed=1, rate_hz=rate_hz,
                                                           instrument=instrument))
    sim = res.metrics["sim"]
    out = {"rate_hz": rate_hz, "sim_s": sim["sim_s"], "wall_s": sim["wall_s"], "rtf": sim["rtf"],
           "instrument": res.metrics["samples"]["instrument"],
           "cpu_duty": res.metrics["latency"]["cpu_duty"],
           "samples_received": res.metrics["samples"]["received"],
           "samples_sent": res.metrics["samples"]["sent"],
           "frames": res.metrics["link"]["frames"],
           "bytes": res.metrics["link"]["bytes_received"],
           "harness_cpu_s": t["child_cpu_s"], "host_cpu_s": t["host_cpu_s"],
           # harness and host run side by side on the 2 cores: the busier one bounds the run
           # when nothing else wants the cores
           "rtf_cpu_bound": sim["sim_s"] / max(t["child_cpu_s"], t["host_cpu_s"]),
           "load_average_1min": os.getloadavg()[0],
           "thread_cpu_s": dict(threads["cpu"])}
    if profile:
        merged = pstats.Stats(*threads["profiles"], stream=io.StringIO())
        out["top_tottime"] = _top(merged)
    return out, res


def _top(stats: pstats.Stats) -> list[dict]:
    rows = []
    for (file, line, fn), (_cc, calls, tottime, cumtime, _) in stats.stats.items():
        rows.append({"function": f"{file.rsplit('/', 2)[-1] if '/' in file else file}:{line}"
                                 f"({fn})", "calls": calls, "tottime_s": tottime,
                     "cumtime_s": cumtime})
    rows.sort(key=lambda r: -r["tottime_s"])
    return rows[:TOP]


def components(res) -> dict:
    """The host's two jobs timed alone, per simulated second: generating the stimulus of the
    same session (error model, truth, encoding) and parsing the bytes it received."""
    profile = with_still_lead(motion.load(PROFILE), BOOT_S)
    from rig.sim import encode_samples
    start = time.perf_counter()
    for _truth, inputs in imu.Sensor("typical", 1).stream(profile, chunk=CHUNK):
        encode_samples(inputs.stimulus())
    stim_s = time.perf_counter() - start
    data = b"".join(bytes(m.get_msgbuf()) for m in res.capture.messages)
    chunks = [data[i:i + 4096] for i in range(0, len(data), 4096)]
    start = time.perf_counter()
    parser = Parser()
    for c in chunks:
        parser.feed(c)
    parse_s = time.perf_counter() - start
    sim_s = res.capture.sim_s
    return {"stimulus_generation_s_per_sim_s": stim_s / sim_s,
            "link_parsing_s_per_sim_s": parse_s / sim_s}


def run() -> dict:
    out = {"target_rtf": TARGET_RTF, "idle": idle()}
    if not common.firmware_built():
        out["firmware"] = "not measured: build/firmware/ins.elf is not built"
        return out
    for rate in RATES:
        out[f"full_{rate}hz"], res = full(rate)
    out["full_1000hz"]["meets_target"] = out["full_1000hz"]["rtf"] >= TARGET_RTF
    out["full_1000hz_uart"], _ = full(1000, instrument="uart")
    prof, res = full(1000, profile=True)
    sim_s = prof["sim_s"]
    costs = {"harness process (simavr + chip model)": prof["harness_cpu_s"] / sim_s,
             **{f"host thread {k}": v / sim_s for k, v in prof["thread_cpu_s"].items()}}
    out["profile_1000hz"] = {
        "note": "CPU s per simulated s under cProfile (host threads inflated by it); "
                "harness from the reaped child's rusage; functions by own CPU time",
        "cpu_s_per_sim_s": costs,
        "alone_s_per_sim_s": components(res),
        "top_tottime": prof["top_tottime"],
        "rtf_under_profiler": prof["rtf"]}
    # Attribution from the unprofiled 1 kHz run, so the profiler's overhead does not decide it.
    plain = out["full_1000hz"]
    shares = {"harness process (simavr + chip model)": plain["harness_cpu_s"],
              **{f"host thread {k}": v for k, v in plain["thread_cpu_s"].items()}}
    biggest = max(shares, key=shares.get)
    out["biggest_cost"] = {"what": biggest, "cpu_s_per_sim_s": shares[biggest] / plain["sim_s"],
                           "wall_s_per_sim_s": 1 / plain["rtf"],
                           "all_cpu_s_per_sim_s": sum(shares.values()) / plain["sim_s"],
                           # the idle firmware's harness: chip model and stream handling only
                           "harness_idle_cpu_s_per_sim_s": out["idle"]["harness_cpu_per_sim_s"],
                           "simulated_mcycles_per_harness_cpu_s":
                               CPU_HZ / 1e6 * plain["sim_s"] / plain["harness_cpu_s"],
                           "load_average_1min": plain["load_average_1min"]}
    return out
