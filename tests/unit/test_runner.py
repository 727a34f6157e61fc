"""The session and run plan building (rig.procedures.session, rig.procedures.run): parameters,
prefixes, the messages it sends."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import RigError
from rig.analysis.calibration import calibration_metrics
from rig.mavlink.messages import calibrate_command, param_set, store_command
from rig.model import motion
from rig.procedures.run import RunOptions, filter_name, firmware_params, incomplete
from rig.procedures.session import BOOT_S, RATES, still_profile, with_still_lead


def test_rate_filter_and_params_become_firmware_parameters():
    opts = RunOptions("rail", rate_hz=500, filter="kalman", params={"ACC_FS": 8.0})
    assert firmware_params(opts) == {"RATE_HZ": 500, "FILTER": 1, "ACC_FS": 8.0}


@pytest.mark.parametrize("opts, named", [
    (RunOptions("rail", rate_hz=300), "--rate 300"),
    (RunOptions("rail", filter="median"), "--filter 'median'"),
    (RunOptions("rail", rate_hz=1000, params={"RATE_HZ": 500.0}),
     "--rate and --param RATE_HZ=500 disagree"),
    (RunOptions("rail", filter="sma", params={"FILTER": 1.0}),
     "--filter and --param FILTER=1 disagree"),
])
def test_bad_run_options_are_named(opts, named):
    with pytest.raises(RigError, match=named):
        firmware_params(opts)


def test_an_option_and_a_param_that_agree_are_one_setting():
    opts = RunOptions("rail", rate_hz=500, filter="noise",
                             params={"RATE_HZ": 500.0, "FILTER": 2.0})
    assert firmware_params(opts) == {"RATE_HZ": 500, "FILTER": 2}


@pytest.mark.parametrize("params, named", [({}, "default"), ({"FILTER": 2.0}, "noise"),
                                           ({"FILTER": 0.0}, "none")])
def test_the_filter_is_named_from_the_parameters_the_firmware_reported(params, named):
    assert filter_name(params) == named


def test_prefix_delays_the_profile_by_exactly_the_boot_time():
    rail = motion.load("rail")
    session = with_still_lead(rail, BOOT_S)
    assert session.duration == pytest.approx(rail.duration + BOOT_S)
    t = np.linspace(0, rail.duration - 1e-3, 500)
    a, b = rail.evaluate(t), session.evaluate(t + BOOT_S)
    np.testing.assert_allclose(b.pos, a.pos, atol=1e-9)
    np.testing.assert_allclose(b.specific_force, a.specific_force, atol=1e-9)
    np.testing.assert_allclose(b.quat, a.quat, atol=1e-12)


def test_still_fixture_keeps_the_templates_attitude():
    tilt = motion.load("tilt")
    still = still_profile(1.0, tilt)
    np.testing.assert_allclose(still.evaluate([0.5]).quat, tilt.evaluate([0.0]).quat, atol=1e-12)
    assert np.linalg.norm(still.evaluate([0.5]).vel) == 0


def test_host_messages_are_addressed_to_the_firmware_and_pack():
    from rig.mavlink import dialect
    m = dialect.module()
    mav = m.MAVLink(None, 255, 190)
    for msg in (param_set("RATE_HZ", 500), calibrate_command(),
                store_command()):
        assert (msg.target_system, msg.target_component) == (1, 1)
        frame = msg.pack(mav)
        assert mav.decode(bytearray(frame)).get_type() == msg.get_type()
    assert calibrate_command().command == m.MAV_CMD_PREFLIGHT_CALIBRATION


def test_calibration_still_time_is_in_the_firmwares_samples():
    """RIG_CAL_STATUS.samples count the firmware's samples: at 500 Hz, 2900 are 5.8 s."""
    from rig.mavlink import dialect
    from rig.targets.base import Capture

    mod = dialect.module()
    status = mod.MAVLink_rig_cal_status_message(
        mod.RIG_CAL_CONVERGED, 0, 2, 2900, [0.0] * 3, [0.0] * 3, [0] * 3, [0] * 3, [0.0] * 3,
        [0.0] * 3, 63)
    rate = mod.MAVLink_param_value_message(b"RATE_HZ", 500.0, mod.MAV_PARAM_TYPE_REAL32, 1, 0)
    for msgs, want in (([rate, status], 5.8), ([status], 2.9)):
        cap = Capture(msgs, None, np.zeros(0, np.int64), {}, None, 0.0, 0.0)
        assert calibration_metrics(cap, 1e9)["still_s"] == pytest.approx(want)


# --- what a run must have measured (incomplete) --------------------------------------

def _records(t, every=1, rate=1000, sent=None):
    """The run's record times t (s of the profile) and its samples block."""
    sent = sent if sent is not None else 3000
    due = sent // every
    run = None if t is None else type("Run", (), {"t": np.asarray(t, float)})()
    received = 0 if t is None else len(t)
    return run, {"sent": sent, "due": due, "record_every": every, "received": received,
                 "lost": max(0, due - received)}


def test_a_complete_run_is_complete():
    run, samples = _records(np.arange(3000) / 1000)
    assert incomplete(run, samples, 1000, 0.3) is None


def test_records_thinned_every_255th_sample_are_complete():
    run, samples = _records(np.arange(0, 3000, 255) / 1000, every=255)
    assert incomplete(run, samples, 1000, 0.3) is None


@given(stop=st.floats(0.0, 2.3), rate=st.sampled_from(RATES))
def test_records_that_stop_early_fail_saying_when(stop, rate):
    sent = 3 * rate
    t = np.arange(int(stop * rate)) / rate
    run, samples = _records(t, rate=rate, sent=sent)
    why = incomplete(run if len(t) else None, samples, rate, 0.3)
    assert why is not None
    if len(t):
        assert "went silent" in why or "lost" in why


@given(gap_from=st.floats(0.1, 2.0), gap_s=st.floats(0.6, 0.9))
def test_a_silence_in_the_middle_is_named_with_its_times(gap_from, gap_s):
    t = np.arange(3000) / 1000
    t = t[(t < gap_from) | (t >= gap_from + gap_s)]
    run, samples = _records(t)
    why = incomplete(run, samples, 1000, 0.3)
    assert why is not None and ("was silent from" in why or "went silent" in why)


def test_a_profile_too_short_for_a_record_measured_nothing():
    run, samples = _records([], sent=0)
    assert "nothing was measured" in incomplete(run, samples, 1000, 0.3)
