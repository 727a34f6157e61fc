"""The host's scale fit (rig.scale) on host-made counts: the fixture's poses from the truth,
the Q14 quantiser of RIG_CAL_SET, and the fit through the core's C against the chip's drawn
errors (rig.imu, quantised by rig.mpu6050 as the emulated chip does)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import RigError, dialect, imu, motion, scale
from rig.mpu6050 import ChipSettings, raw_counts

DEG = np.pi / 180


def test_six_position_poses_six_faces_and_a_turn_about_each_axis():
    holds, turns = scale.poses(motion.load("six-position").truth(1000))
    up = [tuple(np.rint(h.g_true).astype(int)) for h in holds]
    assert up == [(0, 0, 1), (0, 1, 0), (0, 0, -1), (0, -1, 0), (0, 0, 1), (1, 0, 0),
                  (-1, 0, 0), (0, 0, 1), (0, 0, 1)]
    assert [t.axis for t in turns] == [0, 0, 0, 0, 1, 1, 1, 2]
    np.testing.assert_allclose([t.angle_rad / DEG for t in turns],
                               [90, 90, 90, 90, -90, -180, -90, 90], atol=1e-9)
    for t in turns:  # integrated from inside the hold before to inside the hold after
        assert t.before.stop > t.start and t.stop < t.after.start


def test_a_push_along_the_rail_is_no_turn():
    holds, turns = scale.poses(motion.load("rail").truth(1000))
    assert len(holds) == 2 and turns == []


@given(st.lists(st.floats(-1.25, 1.25), min_size=9, max_size=9))
def test_q14_round_trip_is_within_half_an_lsb(values):
    m = np.array(values).reshape(3, 3)
    np.testing.assert_allclose(scale.dequantise(scale.quantise(m)), m,
                               atol=0.5 / scale.Q14 + 1e-12)


@given(st.one_of(st.floats(1.2501, 1e30), st.floats(-1e30, -1.2501),
                 st.sampled_from([np.nan, np.inf, -np.inf])), st.integers(0, 8))
def test_q14_refuses_what_the_firmware_would(bad, at):
    m = np.eye(3).ravel()
    m[at] = bad
    with pytest.raises(RigError, match="scale fit"):
        scale.quantise(m)


def test_cal_set_fits_the_firmwares_receive_buffer():
    """firmware/mav.c receives payloads up to RIG_CAL_SET's length (with the clock), no
    longer: the longest message it accepts."""
    mav = dialect.module()
    size = mav.MAVLink_rig_cal_set_message.unpacker.size
    assert size == 37 >= mav.MAVLink_command_long_message.unpacker.size
    msg = scale.cal_set_message(1, np.full((3, 3), -1.25), [1e9, -1e9, 3.5], -4613.9)
    decoded = mav.MAVLink(None).decode(bytearray(msg.pack(mav.MAVLink(None))))
    assert list(decoded.matrix) == [-scale.Q14_MAX] * 9 and decoded.sensor == 1
    assert decoded.clock_ppm == pytest.approx(-4613.9, abs=1e-3)


@pytest.mark.parametrize("chip", [6, 7])
def test_the_sample_clock_is_measured_within_one_sample_over_the_fixture(chip):
    """Seeds 6 and 7 draw the slowest and the fastest clocks of seeds 1-10."""
    sensor = imu.Sensor("typical", chip)
    fixture = motion.load("six-position")
    truth = sensor.run(fixture)[0]
    measured = scale.clock_ppm_from(len(truth), fixture.duration)
    assert 0 <= measured - sensor.chip.clock_ppm <= 1e6 / (fixture.duration * 1000)


@pytest.mark.parametrize("samples, span_s", [(1000, 0.0), (1060, 1.0), (940, 1.0)])
def test_an_implausible_clock_is_refused(samples, span_s):
    with pytest.raises(RigError, match="sample clock"):
        scale.clock_ppm_from(samples, span_s)


def synthetic(seed: int, profile: str = "six-position", rate_hz: int = 250):
    """Counts at rate_hz of one typical chip on the profile, and which stimulus sample each
    record is: what the firmware's RIG_SAMPLE carries in a capture."""
    sensor = imu.Sensor("typical", seed)
    truth, inputs = sensor.run(motion.load(profile))
    settings = ChipSettings(dlpf_cfg=3, smplrt_div=1000 // rate_hz - 1,
                            accel_offsets=tuple(sensor.chip.accel_factory_offsets))
    raw = raw_counts(inputs, settings)
    return sensor, truth, raw.index, raw.accel, raw.gyro


@pytest.mark.parametrize("chip", [1, 2, 3, 7])
def test_fit_recovers_the_chips_scale_and_cross_axis(chip):
    sensor, truth, stim, acc, gyro = synthetic(chip)
    clock_ppm = scale.clock_ppm_from(len(truth), motion.load("six-position").duration)
    result = scale.fit(truth, stim, acc, gyro, clock_ppm=clock_ppm)
    accel, rate = sensor.chip.accel, sensor.chip.gyro
    # the nonlinearity (x|x|, up to 0.5 % of 2 g) reads as up to 0.25 % of scale at 1 g
    np.testing.assert_allclose(result.acc_matrix,
                               np.linalg.inv(np.eye(3) + np.diag(accel.scale) + accel.cross),
                               atol=3e-3)
    # integrated at the measured sample period: the gyro's own scale, whatever the clock
    true_gyro = np.linalg.inv(np.eye(3) + np.diag(rate.scale) + rate.cross)
    np.testing.assert_allclose(result.gyro_matrix, true_gyro, atol=1.5e-3)
    assert result.gyro_axes == [0, 1, 2] and result.clock_ppm == pytest.approx(clock_ppm)
    assert max(result.fit_residual_mg) < 1.0
    # at the nominal period the clock's error would be part of the gain
    nominal = scale.fit(truth, stim, acc, gyro)
    np.testing.assert_allclose(nominal.gyro_matrix,
                               true_gyro / (1 + sensor.chip.clock_ppm * 1e-6), atol=1.5e-3)


def test_fit_needs_orientations_that_span_three_dimensions():
    _, truth, stim, acc, gyro = synthetic(1, "tilt")
    with pytest.raises(RigError, match="do not span 3-D"):
        scale.fit(truth, stim, acc, gyro)


def test_fit_refuses_a_turn_with_samples_missing():
    _, truth, stim, acc, gyro = synthetic(1)
    turn = scale.poses(truth)[1][2]
    keep = ~((stim > turn.start + 300) & (stim < turn.start + 320))
    with pytest.raises(RigError, match="samples missing during the turn"):
        scale.fit(truth, stim[keep], acc[keep], gyro[keep])
