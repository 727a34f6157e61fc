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
    """firmware/mav.c receives payloads up to COMMAND_LONG's length, no longer."""
    mav = dialect.module()
    size = mav.MAVLink_rig_cal_set_message.unpacker.size
    assert size <= mav.MAVLink_command_long_message.unpacker.size
    msg = scale.cal_set_message(1, np.full((3, 3), -1.25), [1e9, -1e9, 3.5])
    decoded = mav.MAVLink(None).decode(bytearray(msg.pack(mav.MAVLink(None))))
    assert list(decoded.matrix) == [-scale.Q14_MAX] * 9 and decoded.sensor == 1


def synthetic(seed: int, profile: str = "six-position", rate_hz: int = 250):
    """Counts at rate_hz of one typical chip on the profile, and which stimulus sample each
    record is: what the firmware's RIG_SAMPLE carries in a capture."""
    sensor = imu.Sensor("typical", seed)
    truth, inputs = sensor.run(motion.load(profile))
    settings = ChipSettings(dlpf_cfg=3, smplrt_div=1000 // rate_hz - 1,
                            accel_offsets=tuple(sensor.chip.accel_factory_offsets))
    raw = raw_counts(inputs, settings)
    return sensor, truth, raw.index, raw.accel, raw.gyro


@pytest.mark.parametrize("chip", [1, 2, 3])
def test_fit_recovers_the_chips_scale_and_cross_axis(chip):
    sensor, truth, stim, acc, gyro = synthetic(chip)
    result = scale.fit(truth, stim, acc, gyro)
    accel, rate = sensor.chip.accel, sensor.chip.gyro
    # the nonlinearity (x|x|, up to 0.5 % of 2 g) reads as up to 0.25 % of scale at 1 g
    np.testing.assert_allclose(result.acc_matrix,
                               np.linalg.inv(np.eye(3) + np.diag(accel.scale) + accel.cross),
                               atol=3e-3)
    # the firmware integrates at the nominal rate: the chip's clock error is part of the gain
    clock = 1 + sensor.chip.clock_ppm * 1e-6
    np.testing.assert_allclose(result.gyro_matrix,
                               np.linalg.inv(np.eye(3) + np.diag(rate.scale) + rate.cross)
                               / clock, atol=1.5e-3)
    assert result.gyro_axes == [0, 1, 2]
    assert max(result.fit_residual_mg) < 1.0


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
