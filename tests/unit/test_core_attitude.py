"""Attitude of the default pipeline: gravity-vector Kalman, valid over the whole sphere."""

import sys
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
import core_reference as ref  # noqa: E402

from rig.analysis.core import shared

core = shared  # the host library, loaded once


def static_counts(up, n, rng, noise=True):
    f = np.tile(np.asarray(up) * ref.G, (n, 1))
    return ref.counts(f, np.zeros_like(f), rng, noise=noise)


@settings(max_examples=40, deadline=None)
@given(st.floats(-np.pi, np.pi), st.floats(-1.0, 1.0), st.integers(0, 1000))
def test_static_tilt_converges_anywhere_on_the_sphere(azimuth, z, seed):
    """A unit held still at any attitude (uniform on the sphere): the estimate settles within
    0.05 deg of the true gravity direction (noise only, datasheet density, DLPF 44 Hz)."""
    rng = np.random.default_rng(seed)
    h = np.sqrt(1 - z * z)
    up = np.array([h * np.cos(azimuth), h * np.sin(azimuth), z])
    a, d = static_counts(up, 3000, rng)
    r = core().pipeline(core().config()).run(a, d, every=10)
    err = ref.angle_deg(r["up"][-100:], up[None])
    assert err.mean() < 0.05
    assert r["still"][-1] == 1


@settings(max_examples=12, deadline=None)
@given(st.sampled_from([(0, 1), (0, -1), (1, 1), (1, -1)]), st.integers(0, 1000))
def test_rotation_to_plus_minus_90_about_either_axis_is_tracked(axis_sign, seed):
    """90 deg about x (roll) or y (pitch), either way: gyro-tracked while moving, settled
    after; no Euler singularity at 90 deg (the error is the gravity-vector angle)."""
    axis, sign = axis_sign
    rng = np.random.default_rng(seed)
    a, d, up = ref.tilt(rng, angle=sign * np.pi / 2, axis=axis, still=1.5, hold=2.5)
    r = core().pipeline(core().config()).run(a, d)
    err = ref.angle_deg(r["up"], up)
    rot = slice(1500, 2500)
    assert err[rot].max() < 0.5
    assert err[3500:].mean() < 0.05
    # reported angles follow ins.h's convention
    roll, pitch = r["roll"][-1], r["pitch"][-1]
    if axis == 1:
        assert abs(pitch - sign * np.pi / 2) < np.radians(0.1)
    else:
        assert abs(roll - sign * np.pi / 2) < np.radians(0.1)


def test_pitch_beyond_90_and_upside_down():
    rng = np.random.default_rng(3)
    for pitch in (np.radians(135), np.pi, -np.radians(135)):
        up = ref.up_from_roll_pitch(0.0, pitch)
        a, d = static_counts(up, 2000, rng)
        r = core().pipeline(core().config()).run(a, d, every=10)
        assert ref.angle_deg(r["up"][-50:], up[None]).mean() < 0.05
        assert abs((r["pitch"][-1] - pitch + np.pi) % (2 * np.pi) - np.pi) < np.radians(0.1)


def test_a_wrong_start_is_pulled_back():
    """Start level, then the accelerometer reads a 30 deg tilt with no rotation (a gravity
    estimate off by more than the stillness threshold): recovered, not stuck. The core lets
    the accelerometer pull after RECOVER_MS (8 s: longer than a slow push, 6 s) without
    rotation, so the tilt holds 13 s."""
    rng = np.random.default_rng(5)
    a0, d0 = static_counts([0, 0, 1], 1000, rng)
    up = ref.up_from_roll_pitch(np.radians(30), 0.0)
    a1, d1 = static_counts(up, 13000, rng)
    r = core().pipeline(core().config()).run(np.vstack([a0, a1]), np.vstack([d0, d1]), every=10)
    assert ref.angle_deg(r["up"][-50:], up[None]).mean() < 0.05
    assert r["still"][-1] == 1


def test_attitude_gains_are_the_tkj_riccati_solution():
    """The steady-state gains solved in C (float32) against the float64 iteration."""
    for qa, qb, rr, dt in ((0.001, 0.003, 0.03, 0.002), (0.001, 1e-7, 0.03, 0.002),
                           (0.01, 0.001, 0.1, 0.01)):
        k0, k1 = core().att_gains(qa, qb, rr, dt)
        e0, e1 = ref.tkj_gains(qa, qb, rr, dt)
        assert abs(k0 - e0) <= 1e-3 * abs(e0)
        assert abs(k1 - e1) <= 1e-3 * abs(e1)


def test_the_push_does_not_tilt_the_estimate():
    """Accelerating along x (the rail) is not tilt: the accelerometer's pull is off while
    moving, so the gravity estimate holds (the seed pipeline's TKJ tilts by degrees)."""
    rng = np.random.default_rng(11)
    a, d, _ = ref.rail(rng)
    r = core().pipeline(core().config()).run(a, d)
    err = ref.angle_deg(r["up"], np.array([[0, 0, 1.0]]))
    assert err[1000:].max() < 0.1   # after the first second: aligned from noisy samples
    s = core().pipeline(core().config(seed=True)).run(a, d)
    assert np.degrees(np.abs(s["pitch"])).max() > 2


def test_gravity_keeps_unit_length_while_turning():
    """The prediction lengthens g by |w dt|^2 a sample, 7.8e-4 over a 128-sample block at
    200 deg/s; each block's Newton step takes it back to 1 within the Q14 parts' resolution
    (~6e-5). Half a step, as the core once took, leaves it ~7.7e-4 long."""
    n = 4000
    f = np.tile([0.0, 0.0, ref.G], (n, 1))
    w = np.zeros((n, 3))
    w[1000:, 0] = np.radians(200)  # a steady turn about x after a still second
    a, d = ref.counts(f, w, np.random.default_rng(1), noise=False)
    p = core().pipeline(core().config())
    lengths = []
    for i in range(n):
        p.step(a[i], d[i])
        if i > 1500 and p.state.u.fx.att.count == 0:  # a block has just ended
            lengths.append(np.linalg.norm(np.array(p.state.u.fx.att.g[:]) / 2**30))
    assert len(lengths) >= 15
    assert np.abs(np.array(lengths) - 1).max() < 2e-4
