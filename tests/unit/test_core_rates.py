"""The default pipeline at every sample rate the firmware offers (100 to 1000 Hz): the
fixed-point scales change with the rate, and the windows that were tuned in samples at 1 kHz
(the stillness low-pass, the attitude blocks, the start-up pull) are bounded in time. So a
1.2 m push must still come out as 1.2 m, the stillness detector must let go of a move and
catch its end as soon at every rate, and neither a push nor a turn may lean the tilt."""

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import core_reference as ref  # noqa: E402

from rig.analysis.core import Core, shared
from rig.model import imu, motion, mpu6050

RATES = [1000, 500, 250, 200, 100]
STILL_S = 0.25   # ins_config_default's still_ms
SETTLE_S = 0.15  # and the DLPF and the stillness low-pass (tau <= 40 ms) letting go of a move


@pytest.fixture(scope="module")
def push():
    sensor = imu.Sensor("ideal", 1)
    truth, inputs = sensor.run(motion.load("rail"))
    return sensor, truth, inputs


@pytest.mark.parametrize("rate_hz", RATES)
def test_rail_push_is_measured_at_every_rate(push, rate_hz):
    sensor, truth, inputs = push
    q = mpu6050.Quantiser(mpu6050.ChipSettings(
        dlpf_cfg=3, smplrt_div=1000 // rate_hz - 1,
        accel_offsets=sensor.chip.accel_factory_offsets))
    raw = q.push(inputs.accel, inputs.gyro, inputs.temperature)
    core = Core()
    out = core.pipeline(core.config(rate_hz=rate_hz)).run(raw.accel, raw.gyro)
    np.testing.assert_allclose(out["pos_m"][-1], truth.pos[-1], atol=0.003)


def decimated(rate_hz, *counts):
    """The chip's sample-rate divider: every (1000 / rate)-th output of its 1 kHz DLPF."""
    k = 1000 // rate_hz
    return [c[::k] for c in counts]


@pytest.mark.parametrize("rate_hz", RATES)
@settings(max_examples=6, deadline=None)
@given(st.floats(0.8, 1.5), st.floats(1.5, 2.5), st.integers(0, 10_000))
def test_stillness_follows_a_push_in_time_and_the_tilt_holds(rate_hz, distance, duration,
                                                             seed):
    """A min-jerk push along x on a level rail (datasheet noise, 44 Hz DLPF), 2 s still on
    either side: the detector lets go within 0.15 s of the start, is never still during the
    move, is still again within its window (plus the settling) of the end and stays so; the
    push does not leak into the gravity estimate (at 100 Hz the start-up pull once took
    1.7 deg of it, and stillness never came back); the ZUPT ends within 2 % of the distance."""
    rng = np.random.default_rng(seed)
    still = 2.0
    a, d, _ = ref.rail(rng, distance=distance, duration=duration, still=still, hold=2.0)
    a, d = decimated(rate_hz, a, d)
    r = shared().pipeline(shared().config(rate_hz=rate_hz)).run(a, d)
    t = np.arange(len(a)) / rate_hz
    is_still = r["still"].astype(bool)
    start, end = still, still + duration
    let_go = t[(t > start) & ~is_still][0] - start
    back = t[(t > end) & is_still][0] - end
    assert let_go < 0.15
    assert not is_still[(t > start + let_go) & (t < end)].any()
    assert back < STILL_S + SETTLE_S
    assert is_still[t >= end + back].all()
    tilt = ref.angle_deg(r["up"], np.array([[0.0, 0.0, 1.0]]))
    assert tilt[t > 1.5].max() < 0.2
    assert tilt[t > t[-1] - 0.5].mean() < 0.1
    assert abs(r["pos_m"][-1, 0] - distance) < 0.02 * distance


@pytest.mark.parametrize("rate_hz", RATES)
@settings(max_examples=4, deadline=None)
@given(st.sampled_from([(0, 1), (0, -1), (1, 1), (1, -1)]), st.integers(0, 10_000))
def test_rotation_is_tracked_and_settles_at_every_rate(rate_hz, axis_sign, seed):
    """90 deg about x or y in 1 s, either way: the gyro carries the tilt through the turn (the
    output's lead takes the half sample the gyro integration leads by: at 100 Hz that is 5 ms,
    0.9 deg at the turn's peak rate), stillness is back within its window of the end, and the
    accelerometer then holds the tilt within 0.05 deg."""
    axis, sign = axis_sign
    rng = np.random.default_rng(seed)
    a, d, up = ref.tilt(rng, angle=sign * np.pi / 2, axis=axis, still=1.5, hold=2.5)
    a, d, up = decimated(rate_hz, a, d, up)
    r = shared().pipeline(shared().config(rate_hz=rate_hz)).run(a, d)
    t = np.arange(len(a)) / rate_hz
    err = ref.angle_deg(r["up"], up)
    is_still = r["still"].astype(bool)
    back = t[(t > 2.5) & is_still][0] - 2.5
    assert err[(t >= 1.5) & (t < 2.5)].max() < 0.25
    assert back < STILL_S + SETTLE_S
    assert is_still[t >= 2.5 + back].all()
    assert err[t >= 3.5].mean() < 0.05
