"""The host's scale fit (rig.procedures.scale) on host-made counts: the fixture's poses from the
truth, the Q14 quantiser of RIG_CAL_SET, and the fit through the core's C against the chip's drawn
errors (rig.model.imu, quantised by rig.model.mpu6050 as the emulated chip does)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import RigError
from rig.mavlink import dialect
from rig.model import imu, motion
from rig.model.mpu6050 import ChipSettings, raw_counts
from rig.procedures import scale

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


def _received(ppm: float, seconds: float, rate_hz: int, seed: int = 0):
    """Records of a board at rate_hz whose clock is ppm fast, as a USB serial host reads them:
    each some milliseconds after its sample (at least 0.2 ms, mostly under 2, now and then
    tens), in the bridge's 1 ms packets."""
    rng = np.random.default_rng(seed)
    counts = np.arange(int(seconds * rate_hz * (1 + ppm * 1e-6))) + 12345
    sampled = (counts - counts[0]) / (rate_hz * (1 + ppm * 1e-6))
    latency = 2e-4 + rng.exponential(1e-3, counts.size)
    latency[rng.random(counts.size) < 0.01] += rng.uniform(0.01, 0.05)
    return counts, 100.0 + np.ceil((sampled + latency) * 1000) / 1000


@pytest.mark.parametrize("ppm", [-9000.0, -491.8, 0.0, 4722.6])
def test_a_boards_clock_against_the_hosts_is_measured_through_the_link_latency(ppm):
    counts, received = _received(ppm, 54.0, 250)
    measured, uncertainty, span = scale.host_clock_ppm(counts, received, 250)
    assert measured == pytest.approx(ppm, abs=10) and uncertainty < 10 and span > 52


def test_a_clock_the_host_cannot_measure_is_left_nominal_saying_why():
    counts, received = _received(3000.0, 10.0, 250)

    class Capture:  # the records of a board's session: sample counts and receive times
        received_s = received

        def of_type(self, name):
            return [type("RIG_SAMPLE", (), {"sample": int(c)}) for c in counts]
    clock = scale.measure_clock(Capture(), motion.load("six-position"), 250)
    assert clock.ppm == 0.0 and clock.source == "host clock"
    assert clock.uncalibrated.startswith("left at nominal (+") and \
        "shorter than the 20 s it needs" in clock.uncalibrated


def test_a_rest_in_another_orientation_than_the_fixtures_is_not_performed():
    # the table left flat where it should have been turned to +y up (the 2nd rest)
    from rig import FixtureNotPerformed
    _, truth, stim, acc, gyro = synthetic(1)
    holds = scale.poses(truth)[0]
    first, second = (scale._window(stim, h.start, h.stop) for h in holds[:2])
    acc = acc.copy()
    acc[second] = acc[first][:1].repeat(second.sum(), axis=0)
    with pytest.raises(FixtureNotPerformed) as e:
        scale.fit(truth, stim, acc, gyro)
    assert str(e.value) == ("the unit was not turned as prompted: at its 2nd rest its "
                            "accelerometer read the board's +z axis up, 91° from the fixture's "
                            "pose (the board's +y axis up)")
