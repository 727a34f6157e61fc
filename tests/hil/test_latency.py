"""Per-sample compute and CPU duty at 1 kHz; nothing lost, no overruns.

The duty budget is the firmware's load in service: the sample, the bus, the 10 Hz ground-station
messages, HEARTBEAT, RIG_TIMING and the link, with the rig's per-sample records thinned to one
in 255 (TLM_DIV). A record per sample, the rig's instrument, costs ~48 points more; its runs
are judged on keeping real time (limits: samples), not on the budget (fixtures/limits.toml)."""

import numpy as np
import pytest

SERVICE = {"TLM_DIV": 255}


def test_compute_per_sample_within_its_budget_at_1khz(run_profile, within_limits, limits):
    """The estimation's cycles per sample (RIG_SAMPLE.compute_cycles), at the firmware's rate,
    with a record per sample: every record received, no sample late."""
    metrics = run_profile("rail", seed=1, rate_hz=1000, instrument="uart").metrics
    assert metrics["rate_hz"] == 1000
    assert metrics["samples"]["received"] >= metrics["samples"]["sent"] - 1
    within_limits(metrics, "samples")
    p99 = metrics["latency"]["compute_cycles_p99"]
    assert p99 <= limits["latency"]["compute_cycles_p99_max"], p99


@pytest.mark.parametrize("profile", ["rail", "tilt-roll", "still"])
def test_cpu_duty_in_service_within_its_budget_at_1khz(run_profile, limits, profile):
    """Through the push, the turn and the rest alike. (In the emulator the chip's clock paces
    the AVR's; on a real Uno a chip 1 % fast, the datasheet's tolerance, brings 1 % more
    samples a second, and the duty grows by that 1 % of itself.)"""
    metrics = run_profile(profile, seed=1, rate_hz=1000, params=SERVICE).metrics
    assert metrics["samples"]["overruns"] == 0
    duty = metrics["latency"]["cpu_duty"]
    assert duty <= limits["latency"]["cpu_duty_max"], duty


@pytest.mark.sim_only  # on a bench the metrics' duty is RIG_TIMING's own
@pytest.mark.parametrize("tlm_div", [1, 255])
def test_the_firmware_counts_its_own_duty_as_the_emulator_does(run_profile, tlm_div):
    """RIG_TIMING.duty_permille, the only duty figure a board has, against the emulator's count
    of the cycles the AVR slept (the metrics' cpu_duty), with a record per sample and without:
    the interrupt that ends a sleep counts from the cycle it woke at, not from its stamp."""
    result = run_profile("rail", seed=1, rate_hz=1000, params={"TLM_DIV": tlm_div})
    duty = result.metrics["latency"]["cpu_duty"]
    # every window but the first, which holds the boot
    own = [m.duty_permille / 1000 for m in result.capture.of_type("RIG_TIMING")[1:]]
    assert len(own) >= 5
    assert max(abs(d - duty) for d in own) <= 0.005, (duty, own)


def test_nothing_lost_and_no_overruns_at_500hz(run_profile, within_limits):
    """Half the firmware's rate: a record per sample, every one sent."""
    metrics = run_profile("rail", seed=1, rate_hz=500, instrument="uart").metrics
    assert metrics["samples"]["received"] >= metrics["samples"]["sent"] - 1
    within_limits(metrics, "samples")


@pytest.mark.sim_only  # the load is the bus read's: injected samples load the loop otherwise
def test_the_thesis_configuration_keeps_heartbeat_and_timing_at_1khz(run_profile):
    """The thesis's noise filter at its ±8 g (FILTER 2, ACC_FS 8) at 1 kHz with a record per
    sample: the loop's longer pieces of work get a turn only just after a record. HEARTBEAT and
    RIG_TIMING go first in those turns: no HEARTBEAT is missed twice in a row (a ground station
    takes four or five missed for a lost link; behind the 10 Hz messages it once went 4.6 s
    without a turn here), every window has its RIG_TIMING, and no sample is late for them."""
    result = run_profile("rail", seed=1, rate_hz=1000, params={"FILTER": 2, "ACC_FS": 8},
                         instrument="uart")
    assert result.metrics["filter"] == "noise"   # named from what the firmware reported
    # a message's time: the sample index of the record before it (a sample a millisecond)
    at, times = 0, {"HEARTBEAT": [], "RIG_TIMING": []}
    for m in result.capture.messages:
        if m.get_type() == "RIG_SAMPLE":
            at = m.sample
        elif m.get_type() in times:
            times[m.get_type()].append(at)
    beats, windows = np.array(times["HEARTBEAT"]), np.array(times["RIG_TIMING"])
    assert len(beats) >= 9 and np.diff(beats).max() < 2000, beats
    assert len(windows) >= 9 and np.diff(windows).max() < 1100, windows  # 1,024 samples each
    samples = result.metrics["samples"]
    assert samples["overruns"] == 0 and samples["lost"] == 0
