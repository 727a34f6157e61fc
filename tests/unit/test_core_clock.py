"""The unit's sample clock in the core (ins_cal_result_t.clock_ppm, measured on the tilt table
by rig.procedures.scale): every per-second constant is of the true sample period, so a chip whose
clock is off measures the rail push and a 90 deg turn as a nominal one does. Without it the push
comes out (1 + e)^2 long and the turn (1 + e) too far."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.analysis.core import shared
from rig.model import imu, motion, mpu6050
from rig.procedures import scale

RATES = [1000, 500, 250, 200, 100]


def pipeline(clock_ppm: float, rate_hz: int = 1000, seed: bool = False):
    core = shared()
    cfg = core.config(seed=seed, rate_hz=rate_hz)
    cfg.cal.clock_ppm = clock_ppm
    return core.pipeline(cfg)


def out_unit(mul: int, shift: int) -> float:
    """What one sum unit is worth at the output: out = ((sum * mul) >> 16) >> shift."""
    return mul / 2.0 ** (16 + shift)


def rad_per_count(fx) -> float:
    """The gyro's x coefficient: Q15 counts -> 2^-rate_k rad per sample (pshift = 24 - k)."""
    return fx.mat_w[0] / 32768.0 / 2.0 ** (24 - fx.att.pshift)


@given(st.floats(-10_000, 10_000), st.sampled_from(RATES))
def test_output_scales_gyro_step_and_lead_are_of_the_true_sample_period(ppm, rate_hz):
    nominal = pipeline(0.0, rate_hz).state.u.fx
    clocked = pipeline(ppm, rate_hz).state.u.fx
    ratio = 1 + ppm * 1e-6
    # velocity per sum unit goes with dt, position with dt^2 (15-bit multipliers)
    assert out_unit(clocked.vel_mul, clocked.vel_shift) == pytest.approx(
        out_unit(nominal.vel_mul, nominal.vel_shift) / ratio, rel=2 ** -14)
    assert out_unit(clocked.pos_mul, clocked.pos_shift) == pytest.approx(
        out_unit(nominal.pos_mul, nominal.pos_shift) / ratio ** 2, rel=2 ** -14)
    # rad per count per sample goes with dt (int16 coefficients of at least 2^13)
    assert rad_per_count(clocked) == pytest.approx(rad_per_count(nominal) / ratio, rel=2 ** -12)
    # the lead is 3.7 ms less half a sample, in samples of the true rate (Q8)
    assert abs(clocked.lead_q8 - (3.7e-3 * rate_hz * ratio - 0.5) * 256) <= 0.5 + 1e-3


@given(st.floats(-10_000, 10_000), st.sampled_from(RATES))
def test_the_seed_pipeline_integrates_over_the_true_sample_period(ppm, rate_hz):
    dt = pipeline(ppm, rate_hz, seed=True).state.u.fl.dt
    assert dt == pytest.approx(1 / (rate_hz * (1 + ppm * 1e-6)), rel=1e-6)


def counts_of(profile: str, clock_ppm: float):
    """Counts of an error-free chip whose sample clock is off by clock_ppm, at 1 kHz, and the
    truth at its sample instants."""
    sensor = imu.Sensor("ideal", 1)
    sensor.chip = dataclasses.replace(sensor.chip, clock_ppm=clock_ppm)
    fixture = motion.load(profile)
    truth, inputs = sensor.run(fixture)
    q = mpu6050.Quantiser(mpu6050.ChipSettings(dlpf_cfg=3, smplrt_div=0,
                                               accel_offsets=sensor.chip.accel_factory_offsets))
    raw = q.push(inputs.accel, inputs.gyro, inputs.temperature)
    # the clock as the tilt table measures it: samples over the fixture's duration
    measured = scale.clock_ppm_from(len(truth), fixture.duration)
    return truth, raw, measured


@pytest.mark.parametrize("clock_ppm", [-9000, 4700])
def test_a_calibrated_clock_measures_the_rail_push_as_a_nominal_one(clock_ppm):
    truth, raw, measured = counts_of("rail", clock_ppm)
    assert measured == pytest.approx(clock_ppm, abs=100)  # one sample in the 12.5 s profile
    calibrated = pipeline(measured).run(raw.accel, raw.gyro)["pos_m"][-1]
    nominal = pipeline(0.0).run(raw.accel, raw.gyro)["pos_m"][-1]
    np.testing.assert_allclose(calibrated, truth.pos[-1], atol=0.003)
    long_by = np.linalg.norm(truth.pos[-1]) * ((1 + clock_ppm * 1e-6) ** 2 - 1)
    assert np.linalg.norm(nominal) - np.linalg.norm(truth.pos[-1]) == pytest.approx(
        long_by, abs=0.003)


@pytest.mark.parametrize("clock_ppm", [-9000, 9000])
def test_a_calibrated_clock_turns_the_gravity_estimate_by_the_true_angle(clock_ppm):
    """The tilt table's 90 deg pitch, read as the turn ends: the gyro alone has carried the
    estimate (the accelerometer corrects only once the unit is still)."""
    truth, raw, measured = counts_of("tilt", clock_ppm)
    end = np.flatnonzero(np.linalg.norm(truth.rate, axis=1) > 0)[-1] + 1
    true_pitch = np.degrees(truth.rpy[end, 1])

    def pitch_error_deg(clock):
        return np.degrees(pipeline(clock).run(raw.accel, raw.gyro)["pitch"][end]) - true_pitch

    assert abs(pitch_error_deg(measured)) < 0.02
    assert pitch_error_deg(0.0) == pytest.approx(true_pitch * clock_ppm * 1e-6, abs=0.02)
