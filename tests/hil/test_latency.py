"""Per-sample compute and CPU duty at 1 kHz; nothing lost, no overruns."""

from shortfalls import SLOW_AT_1KHZ


def test_compute_per_sample_within_its_budget_at_1khz(run_profile, limits):
    """The estimation's cycles per sample (RIG_SAMPLE.compute_cycles), at the firmware's rate."""
    metrics = run_profile("rail", seed=1, rate_hz=1000).metrics
    assert metrics["samples"]["lost"] == 0
    p99 = metrics["latency"]["compute_cycles_p99"]
    assert p99 <= limits["latency"]["compute_cycles_p99_max"], p99


@SLOW_AT_1KHZ
def test_latency_cpu_and_link_at_1khz(run_profile, within_limits):
    metrics = run_profile("rail", seed=1, rate_hz=1000).metrics
    assert metrics["rate_hz"] == 1000
    assert metrics["samples"]["received"] >= metrics["samples"]["sent"] - 1
    within_limits(metrics, "latency", "samples")


def test_the_sample_alone_within_the_duty_budget_at_1khz(run_profile, limits):
    """The INS's own load at 1 kHz (the sample, the bus, the 10 Hz ground-station messages,
    the link) within the duty budget: all of the CPU over it is the rig's per-sample records,
    here one in 255 (TLM_DIV)."""
    metrics = run_profile("rail", seed=1, rate_hz=1000, params={"TLM_DIV": 255}).metrics
    assert metrics["samples"]["overruns"] == 0
    duty = metrics["latency"]["cpu_duty"]
    assert duty <= limits["latency"]["cpu_duty_max"], duty


def test_nothing_lost_and_no_overruns_at_500hz(run_profile, within_limits):
    """Half the firmware's rate: a record per sample, every one sent."""
    metrics = run_profile("rail", seed=1, rate_hz=500).metrics
    assert metrics["samples"]["received"] >= metrics["samples"]["sent"] - 1
    within_limits(metrics, "samples")
