"""The emulator's two instruments: every sample's RIG_SAMPLE fields read from the firmware's
memory (probes, the default), and the records it sends (uart). The probes cost the firmware
nothing, so an emulated run measures it as it runs in service."""

import numpy as np
import pytest

from rig.model import motion
from rig.procedures.session import BOOT_S, still_profile, with_still_lead
from rig.procedures.units import calibrated_unit, private_copy
from rig.targets.base import CYCLES_PER_SAMPLE, Plan

FIELDS = ("acc", "gyro", "acc_f", "vel", "pos", "up", "compute_cycles", "latency_cycles",
          "flags")

pytestmark = pytest.mark.sim_only  # a board's memory is out of reach


def test_one_run_read_through_both_instruments_gives_the_same_values_bit_for_bit(rig):
    """One session with a record per sample (TLM_DIV 1) and the probes reading beside it: the
    rail's push, its holds and the attitude blocks' ends (their work after the sample, which
    the record sees) give the same values in every field."""
    unit, _ = calibrated_unit(rig, "typical", 1)
    plan = Plan(with_still_lead(motion.load("rail"), BOOT_S))
    with private_copy(unit) as u:
        capture = rig.execute(plan, u, instrument="probes")
    records = capture.of_type("RIG_SAMPLE")
    probed = capture.samples
    at = {int(i): k for k, i in enumerate(probed["sample"])}
    assert len(at) == len(probed["sample"])   # each sample read once
    assert len(records) > 0.99 * len(probed["sample"]) > 10_000
    rows = np.array([at[r.sample] for r in records])   # every record's sample was read
    for name in FIELDS:
        sent = np.array([getattr(r, name) for r in records])
        np.testing.assert_array_equal(probed[name][rows], sent, err_msg=name)
    assert np.ptp(probed["pos"], axis=0).max() > 1_000_000   # it moved: 1.2 m in um


def test_an_emulated_run_observes_every_sample_of_the_firmware_in_service(run_profile, limits):
    """The default: the firmware's records thinned as in service, every sample observed."""
    result = run_profile("rail", seed=1, rate_hz=1000)
    samples = result.metrics["samples"]
    assert samples["instrument"] == "probes" and samples["record_every"] == 1
    assert samples["received"] == samples["sent"] == samples["due"]
    assert samples["lost"] == 0 and samples["overruns"] == 0
    msgs = result.capture.messages
    since = next(i for i, m in enumerate(msgs) if m.get_type() == "PARAM_VALUE"
                 and m.param_id == "TLM_DIV" and m.param_value == 255)
    records = sum(m.get_type() == "RIG_SAMPLE" for m in msgs[since:])
    assert abs(records - samples["sent"] / 255) < 5   # a record in 255 from the setting on
    assert result.metrics["latency"]["cpu_duty"] <= limits["latency"]["cpu_duty_max"]
    assert result.error is None


def test_samples_read_after_a_restart_are_kept_apart_as_records_are(run_profile):
    """A watchdog reset mid-run: the probes' samples after it (the firmware counts from 0
    again) are no part of the run, as records after a restart are not, and the run says so."""
    result = run_profile(still_profile(1.0), calibrate=False, faults=["wdt-reset@0.5"],
                         instrument="probes")
    assert result.metrics["samples"]["instrument"] == "probes"
    assert "the firmware restarted during the run" in result.error
    reset = result.capture.events.resets[1][0] // CYCLES_PER_SAMPLE  # the emulator saw it
    stim = result.capture.sample_stim
    assert (stim[stim >= 0] < reset).all()
    assert (stim >= 0).sum() > 400 and (stim < 0).sum() > 100
