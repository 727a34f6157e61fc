"""Noise filters, calibration matrix and integration of the core against numpy references."""

import sys
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import core_reference as ref  # noqa: E402

from rig.analysis.core import ACC_ONE, DRIFT_NONE, FILTER_NONE, shared

core = shared  # the host library, loaded once


counts = st.integers(-32768, 32767)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 16), st.lists(st.tuples(counts, counts, counts), min_size=1, max_size=80))
def test_sma_equals_the_window_mean_exactly(n, rows):
    """The SMA's output is its window sum (the 1/n is folded into the calibration matrix):
    exactly n times the numpy window mean."""
    x = np.array(rows)
    out, scale = core().noise_filter("sma", x, sma_n=n)
    assert scale == n
    np.testing.assert_array_equal(out, np.rint(ref.sma(x, n) * n).astype(np.int64))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 16), st.integers(-16000, 16000), st.integers(-16000, 16000))
def test_sma_reaches_the_output_at_its_scale(n, ax, ay):
    """Through the pipeline with identity calibration: acc (1 g = 2^20) = mean * 2^20/16384.
    The window sum is cut to int16 (>> ceil(log2 n), rounded: half of 2^shift / n counts)
    and the folded coefficient is rounded to int16 (relative 0.5 / coefficient)."""
    p = core().pipeline(core().config(filter="sma", sma_n=n))
    rng = np.random.default_rng(n)
    x = np.column_stack([ax + rng.integers(-50, 50, 40), ay + rng.integers(-50, 50, 40),
                         np.full(40, 16384)])
    got = p.run(x, np.zeros_like(x))["acc"][3:]   # after the first cross-axis rounds
    expect = (ref.sma(x, n) * 64)[3:]
    shift = int(np.ceil(np.log2(n)))
    coef = p.state.u.fx.mat_a[0]
    tol = 64 * 2 ** shift / 2 / n + np.abs(expect) * 0.5 / coef + 1
    assert np.all(np.abs(got - expect) <= tol)


@settings(max_examples=40, deadline=None)
@given(st.floats(1.0, 1e4), st.floats(0.1, 1e4))
def test_kalman_gain_sequence_converges_to_the_riccati_solution(q, r):
    k = core().kalman1_gains(q, r, 1000)
    k_inf = ref.kalman1_riccati(q, r)
    # float32 iteration: its fixed point sits within a few 1e-4 relative of the exact one
    assert abs(k[-1] - k_inf) <= 1e-6 + 3e-4 * k_inf
    # the sequence depends on q, r only: one sequence serves every axis and every input
    np.testing.assert_array_equal(k, core().kalman1_gains(q, r, 1000))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_kalman_filter_matches_the_float_reference(seed):
    """Fixed point (Q2 state, Q15 gain) against eq. 3.1-3.6 in float64 started from the same
    first sample. Error bound: the gain rounding (<= 2^-16, taken as 2^-13 for the float32
    sequence) times the innovation, accumulated with the factor 1/K, plus the Q2 rounding."""
    rng = np.random.default_rng(seed)
    z = np.cumsum(rng.normal(0, 60, (400, 3)), axis=0).clip(-30000, 30000).astype(np.int16)
    out, scale = core().noise_filter("kalman", z)
    got = out / scale
    k_inf = ref.kalman1_riccati(169.0, 13.0)
    for i in range(3):
        expect = ref.kalman1(z[:, i].astype(float), 169.0, 13.0, x0=float(z[0, i]))
        d = np.abs(np.diff(z[:, i].astype(float), prepend=z[0, i])).max()
        bound = (2**-13 * (d + 1) + 0.25) / k_inf + 0.25
        assert np.abs(got[:, i] - expect).max() <= bound


def noise_reference(z, big, small, npl):
    """The evident intent of the thesis's noise filter, in the core's Q2 integer arithmetic
    (branch decisions sit on thresholds, so a float model would diverge at the boundaries)."""
    npl_q16 = int(npl * 65536 + 0.5)
    x, out = int(z[0]) * 4, []
    for v in z:
        d = int(v) * 4 - x
        if abs(d) > big * 4:        # a real change: passes
            x += d
        elif abs(d) > small * 4:    # too big to ignore, too small to trust: averaged
            x += int(d / 2)
        else:                       # noise: low-passed with NPL
            x += (d * npl_q16 + 32768) >> 16
        out.append(x)
    return np.array(out)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_noise_filter_passes_jumps_averages_medium_and_lowpasses_small(seed):
    rng = np.random.default_rng(seed)
    base = rng.choice([0, 120, 170, 400], size=300) * rng.choice([-1, 1], size=300)
    z = (np.cumsum(base) // 3 + rng.integers(-40, 40, 300)).clip(-30000, 30000)
    x = np.column_stack([z, z, z]).astype(np.int16)
    out, scale = core().noise_filter("noise", x, big=200, small=150, npl=0.01)
    assert scale == 4
    np.testing.assert_array_equal(out[:, 0], noise_reference(z, 200, 150, 0.01))
    # and the behaviour the thesis describes: a 400-count jump passes in one sample
    step = np.array([[0, 0, 0]] * 5 + [[400, 400, 400]] * 3, dtype=np.int16)
    out, _ = core().noise_filter("noise", step)
    assert out[5, 0] == 1600


@settings(max_examples=20, deadline=None)
@given(st.one_of(st.integers(-1000, 1000), st.integers(-10, 10).map(lambda v: v * 100)),
       st.integers(600, 900))
def test_trapezoid_is_exact_on_linear_input(slope, start):
    """Free acceleration rising linearly (counts = slope * k / 100 on x, up to 1 g, 5 m/s):
    the integer sums are eq. 3.9 exactly, and for a true ramp the velocity is c t^2 / 2."""
    c = core()
    # stillness off (a negative threshold): otherwise a small constant acceleration reads as
    # tilt while still, which is right, but not what this test is about
    cfg = c.config(filter=FILTER_NONE, drift=DRIFT_NONE, still_acc_mg=-1.0)
    n = start + 1000
    k = np.arange(n)
    ax = np.where(k >= start, (k - start) * slope // 100 * 1.0, 0.0)
    acc = np.column_stack([ax, np.zeros(n), np.full(n, 16384)]).astype(np.int16)
    p = c.pipeline(cfg)
    r = p.run(acc, np.zeros_like(acc))
    # the integer sums are the trapezoid exactly: vsum = sum(f_k + f_k-1), f = 64 counts;
    # psum = sum(round((v_k + v_k-1) / 2^16))
    f = ax.astype(np.int64) * 64
    v = np.cumsum(f + np.concatenate([[0], f[:-1]]))
    pz = np.cumsum((v + np.concatenate([[0], v[:-1]]) + 32768) >> 16)
    assert p.state.u.fx.ax[0].vsum == v[-1]
    assert p.state.u.fx.ax[0].psum == pz[-1]
    a_ms2 = ax / 16384 * 9.80665
    v_ref = ref.trapezoid(a_ms2, 1e-3)
    p_ref = ref.trapezoid(v_ref, 1e-3)
    # physical units: velocity truncated to 0.1 mm/s (and its multiplier rounded, 1e-5
    # relative); position to 1 um, plus the psum rounding, half a unit (0.15 um) per sample
    vtol = 1.0e-4 + 1e-5 * np.abs(v_ref)
    assert np.all(np.abs(r["vel_ms"][:, 0] - v_ref) <= vtol)
    unit_um = 9.80665 / 2**20 / 4e6 * 1e6 * 65536
    assert np.abs(r["pos_m"][:, 0] - p_ref).max() <= (1.01 + 0.5 * unit_um * (n - start)) * 1e-6
    # for a truly linear ramp (no staircase) the trapezoid velocity is the analytic one
    if slope % 100 == 0:
        lin = slope / 100 / 16384 * 9.80665 * 1000  # m/s^2 per s
        t = np.clip(k - start, 0, None) / 1000
        assert np.all(np.abs(r["vel_ms"][:, 0] - lin * t**2 / 2) <= vtol)


def test_calibration_matrix_and_residual_apply_exactly():
    """acc = M (counts + r) at 2^20 per g, within the Q8 coefficient rounding."""
    c = core()
    m = np.array([[1.02, 0.01, -0.005], [-0.012, 0.985, 0.003], [0.004, -0.007, 1.01]])
    res = np.array([3.25, -7.5, 12.0])
    cfg = c.config(filter=FILTER_NONE)
    cfg.cal.acc_matrix[:] = m.ravel().tolist()
    cfg.cal.acc_residual[:] = res.tolist()
    x = np.array([[1200, -300, 16000]] * 5, dtype=np.int16)
    got = c.pipeline(cfg).run(x, np.zeros_like(x))["acc"][-1]
    expect = m @ (x[0] + res) * ACC_ONE / 16384
    assert np.all(np.abs(got - expect) <= np.abs(x[0]).sum() * 64 * 2**-9 + 2)
