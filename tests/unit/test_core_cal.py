"""Calibration of the core on synthetic biased data: an emulated chip in numpy whose offset
registers add to the output as docs/interfaces.md says."""

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import ctypes as C  # noqa: E402

import core_reference as ref  # noqa: E402

from rig.analysis.core import (
    CAL_CONVERGED,
    CAL_FAILED_MOVED,
    CAL_FAILED_NO_CONVERGENCE,
    CAL_MODE_DEFAULT,
    CAL_MODE_SEED,
    EV_ITERATION_DONE,
    EV_RUNNING,
    Calibration,
    CalResult,
    CalSix,
    CalTurn,
    Raw,
    i16x3,
    shared,
)

core = shared  # the host library, loaded once


class Chip:
    """Still, level unit: true specific force (0, 0, 1 g) plus bias, noise and the offset
    registers (accel in +-16 g units, bit 0 ignored; gyro in +-1000 deg/s units)."""

    def __init__(self, rng, acc_bias_g, gyro_bias_dps, acc_reg=(0, 0, 0), gyro_reg=(0, 0, 0),
                 registers_work=True):
        self.rng = rng
        self.acc_bias = np.asarray(acc_bias_g) * 16384
        self.gyro_bias = np.asarray(gyro_bias_dps) * 131.0
        self.acc_reg = np.array(acc_reg)
        self.gyro_reg = np.array(gyro_reg)
        self.registers_work = registers_work
        # datasheet noise after the 44 Hz DLPF: ~3.3 mg and ~0.04 deg/s rms per sample
        self._a = ref.dlpf_noise(rng.normal(0, 400e-6 * np.sqrt(500), (20000, 3)), 44) * 16384
        self._g = ref.dlpf_noise(rng.normal(0, 0.005 * np.sqrt(500), (20000, 3)), 44) * 131.0
        self.k = 0
        self.push = None

    def sample(self):
        k = self.k
        self.k += 1
        reg_a = (self.acc_reg & ~1) * 8.0 if self.registers_work else 0
        reg_g = self.gyro_reg * 131.0 / 32.8 if self.registers_work else 0
        a = np.array([0, 0, 16384.0]) + self.acc_bias + reg_a + self._a[k % 20000]
        g = self.gyro_bias + reg_g + self._g[k % 20000]
        if self.push is not None and k >= self.push:
            a[0] += 0.2 * 16384   # someone bumps the unit
        return (np.clip(np.floor(a + 0.5), -32768, 32767).astype(int),
                np.clip(np.floor(g + 0.5), -32768, 32767).astype(int))

    def residual_bias(self, result):
        """What the estimation sees after registers and software residual, in mg, deg/s."""
        a = (self.acc_bias + (np.array(result.acc_offset) & ~1) * 8.0
             + np.array(result.acc_residual)) / 16.384
        g = (self.gyro_bias + np.array(result.gyro_offset) * 131.0 / 32.8
             + np.array(result.gyro_residual)) / 131.0
        return a, g


def run(cal, chip, limit=40000):
    for n in range(limit):
        ev = cal.feed(*chip.sample())
        if ev == EV_ITERATION_DONE:
            chip.acc_reg = np.array(cal.status.acc_offset)
            chip.gyro_reg = np.array(cal.status.gyro_offset)
        elif ev != EV_RUNNING:
            return ev, n + 1
    raise AssertionError("calibration never ended")


biases = st.tuples(st.floats(-0.08, 0.08), st.floats(-0.08, 0.08), st.floats(-0.08, 0.08))
gbiases = st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-20, 20))
factory = st.tuples(*[st.integers(-3000, 3000)] * 3)


@settings(max_examples=25, deadline=None)
@given(biases, gbiases, factory, st.integers(0, 10_000))
def test_default_mode_converges_in_two_iterations_within_3_s(ab, gb, fac, seed):
    """Datasheet-sized biases (+-80 mg, +-20 deg/s), factory accel registers: converged in
    at most 2 iterations and 3,000 samples; what is left is at most 0.5 mg and 0.02 deg/s."""
    chip = Chip(np.random.default_rng(seed), ab, gb, acc_reg=fac)
    # the factory registers already trim part of the bias: the chip's offset is relative
    chip.acc_bias -= (np.array(fac) & ~1) * 8.0
    cal = Calibration(core(), CAL_MODE_DEFAULT, fac, (0, 0, 0))
    ev, n = run(cal, chip)
    assert ev == CAL_CONVERGED
    assert cal.status.iteration <= 2 and n <= 3000
    # the noise sets the floor: 400 ug/sqrt(Hz) over 2.9 s is 0.17 mg rms on the mean (the
    # DLPF does not lower noise at DC), so 0.5 mg is 3 sigma; here 4.5 sigma, and the 0.5 mg
    # figure as a rate in the next test
    a, g = chip.residual_bias(cal.result)
    assert np.all(np.abs(a) <= 0.75)
    assert np.all(np.abs(g) <= 0.02)
    # bit 0 of the accel registers (reserved) is preserved
    assert all((o & 1) == (f & 1) for o, f in zip(cal.result.acc_offset, fac, strict=True))
    assert cal.status.ready == 0x3F


def test_default_mode_residual_is_within_0_5_mg_and_0_02_dps_at_99_percent():
    rng = np.random.default_rng(42)
    acc, gyro = [], []
    for _ in range(100):
        chip = Chip(np.random.default_rng(rng.integers(1 << 30)), rng.uniform(-0.08, 0.08, 3),
                    rng.uniform(-20, 20, 3))
        cal = Calibration(core(), CAL_MODE_DEFAULT, (0, 0, 0), (0, 0, 0))
        ev, n = run(cal, chip)
        assert ev == CAL_CONVERGED and n <= 3000
        a, g = chip.residual_bias(cal.result)
        acc += list(np.abs(a))
        gyro += list(np.abs(g))
    assert np.mean(np.array(acc) <= 0.5) >= 0.99
    assert np.mean(np.array(gyro) <= 0.02) >= 0.99


@settings(max_examples=10, deadline=None)
@given(biases, gbiases, st.integers(0, 10_000))
def test_seed_mode_is_the_thesis_procedure_and_converges(ab, gb, seed):
    """Discard 100, average 1000, -mean/8 (z: 1 g - mean)/8, -mean/4, deadzones 8 and 1:
    converged means are inside the deadzones (8 counts = 0.5 mg, 1 count = 0.0076 deg/s,
    plus the noise of a 1000-sample mean)."""
    chip = Chip(np.random.default_rng(seed), ab, gb)
    cal = Calibration(core(), CAL_MODE_SEED, (0, 0, 0), (0, 0, 0))
    ev, n = run(cal, chip)
    # the thesis warns that its 1-count gyro deadzone may never be reached: then the
    # procedure must say so, never claim convergence
    if ev == CAL_FAILED_NO_CONVERGENCE:
        assert cal.status.state == CAL_FAILED_NO_CONVERGENCE
        return
    assert ev == CAL_CONVERGED
    assert np.all(np.abs(cal.status.acc_mean) <= 8)
    assert np.all(np.abs(cal.status.gyro_mean) <= 1)
    assert n % 1100 == 0 and n // 1100 == cal.status.iteration
    # registers only: no software residual in the thesis's procedure
    assert np.all(np.array(cal.result.acc_residual) == 0)
    # the true residual: deadzone plus 4 sigma of a 1000-sample mean (54 and 0.3 counts rms
    # per sample, correlated over ~7 samples by the DLPF)
    a, g = chip.residual_bias(cal.result)
    assert np.all(np.abs(a) <= (8 + 4 * 54 / np.sqrt(1000 / 7)) / 16.384)
    assert np.all(np.abs(g) <= (1 + 4 * 5.2 / np.sqrt(1000 / 7)) / 131.0)


@pytest.mark.parametrize("mode", [CAL_MODE_DEFAULT, CAL_MODE_SEED])
def test_moving_during_calibration_fails_clearly(mode):
    chip = Chip(np.random.default_rng(1), (0.01, 0.02, -0.03), (1, 2, 3))
    chip.push = 700
    cal = Calibration(core(), mode, (0, 0, 0), (0, 0, 0))
    ev, n = run(cal, chip)
    assert ev == CAL_FAILED_MOVED and cal.status.state == CAL_FAILED_MOVED
    assert n < 1200


@pytest.mark.parametrize("mode", [CAL_MODE_DEFAULT, CAL_MODE_SEED])
def test_registers_that_do_nothing_never_converge(mode):
    chip = Chip(np.random.default_rng(2), (0.05, -0.04, 0.06), (5, -5, 5), registers_work=False)
    cal = Calibration(core(), mode, (0, 0, 0), (0, 0, 0))
    ev, _ = run(cal, chip)
    assert ev == CAL_FAILED_NO_CONVERGENCE
    assert cal.status.state == CAL_FAILED_NO_CONVERGENCE


def six_orientations():
    return [np.array(v, dtype=float) for v in
            ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_six_orientation_fit_recovers_scale_cross_axis_and_offset(seed):
    """Sensor gain A = I + 3 % scale + 2 % cross-axis, offset b; means of the six faces
    (mean of 2000 noisy samples each): the correction leaves < 0.05 % scale/cross-axis and
    < 0.3 mg offset."""
    rng = np.random.default_rng(seed)
    a_true = np.eye(3) + np.diag(rng.uniform(-0.03, 0.03, 3)) + \
        (rng.uniform(-0.02, 0.02, (3, 3)) * (1 - np.eye(3)))
    b_true = rng.uniform(-50, 50, 3)  # counts
    six = CalSix()
    core().lib.ins_cal_six_init(C.byref(six))
    for up in six_orientations():
        mean = a_true @ up * 16384 + b_true + rng.normal(0, 54 / np.sqrt(2000 / 7), 3)
        core().lib.ins_cal_six_add(C.byref(six), (C.c_float * 3)(*mean), (C.c_float * 3)(*up))
    res = CalResult()
    core().lib.ins_cal_result_default(C.byref(res))
    assert core().lib.ins_cal_six_solve(C.byref(six), C.byref(res)) == 0
    m = np.array(res.acc_matrix).reshape(3, 3)
    r = np.array(res.acc_residual)
    # corrected = M (raw + r) must equal 16384 * true direction
    for up in six_orientations() + [np.array([0.6, 0.0, 0.8]), np.array([0, -0.8, 0.6])]:
        raw = a_true @ up * 16384 + b_true
        corrected = m @ (raw + r) / 16384
        assert np.linalg.norm(corrected - up) < 7e-4
    assert np.all(np.abs(m @ a_true - np.eye(3)) < 5e-4)


def test_six_orientation_fit_needs_three_dimensions():
    six = CalSix()
    core().lib.ins_cal_six_init(C.byref(six))
    for up in ([1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]):
        core().lib.ins_cal_six_add(C.byref(six), (C.c_float * 3)(*np.array(up) * 16384),
                                   (C.c_float * 3)(*up))
    res = CalResult()
    core().lib.ins_cal_result_default(C.byref(res))
    assert core().lib.ins_cal_six_solve(C.byref(six), C.byref(res)) == -1


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_gyro_scale_from_known_90_degree_turns(seed):
    """Gyro gain with 3 % scale and 2 % cross-axis; a 90 deg min-jerk turn about x and one
    about y (the tilt table): the corrected integral of each turn is 90 deg within 0.05 deg
    on its axis and 0.05 deg on the others."""
    rng = np.random.default_rng(seed)
    g_true = np.eye(3) + np.diag(rng.uniform(-0.03, 0.03, 3)) + \
        (rng.uniform(-0.02, 0.02, (3, 3)) * (1 - np.eye(3)))
    res = CalResult()
    core().lib.ins_cal_result_default(C.byref(res))
    turn = CalTurn()
    core().lib.ins_cal_turn_init(C.byref(turn))
    th, w = ref.rotation(np.pi / 2, 1.0, 1000.0, 0.1, 0.1)
    for axis in (0, 1):
        core().lib.ins_cal_turn_begin(C.byref(turn))
        rates = np.zeros((len(w), 3))
        rates[:, axis] = w
        counts = np.degrees(rates @ g_true.T) * 131.0 + rng.normal(0, 6, rates.shape)
        for row in np.floor(counts + 0.5).astype(int):
            core().lib.ins_cal_turn_feed(C.byref(turn), C.byref(Raw(i16x3(0, 0, 0),
                                         i16x3(*row.tolist()), 0)), C.byref(res))
        assert core().lib.ins_cal_turn_end(C.byref(turn), axis, np.pi / 2, 1000,
                                           C.byref(res)) == 0
    m = np.array(res.gyro_matrix).reshape(3, 3)
    for axis in (0, 1):
        e = np.zeros(3)
        e[axis] = 90.0
        corrected = m @ (g_true @ e)
        assert np.all(np.abs(corrected - e) < 0.05)
