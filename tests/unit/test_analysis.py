"""rig.analysis: the metrics every HIL assertion rests on."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from rig import analysis
from rig.analysis.run_metrics import truth_in_level_frame
from rig.limits import judge
from rig.model import motion

angles = st.floats(-np.pi, np.pi, allow_nan=False)


def up_from(roll, pitch):
    """The convention of firmware/core/ins.h, written out."""
    return np.array([-np.sin(pitch) * np.cos(roll), np.sin(roll), np.cos(pitch) * np.cos(roll)])


@given(angles, st.floats(-np.pi / 2, np.pi / 2), st.floats(0.0, np.pi * 0.99),
       st.floats(0, 2 * np.pi))
def test_tilt_error_equals_the_rotation_between_gravity_vectors(roll, pitch, delta, axis_phi):
    up = up_from(roll, pitch)
    # rotate `up` by `delta` about an axis perpendicular to it
    helper = np.array([1.0, 0, 0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(up, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    axis = np.cos(axis_phi) * e1 + np.sin(axis_phi) * e2
    rotated = (up * np.cos(delta) + np.cross(axis, up) * np.sin(delta)
               + axis * np.dot(axis, up) * (1 - np.cos(delta)))
    err = analysis.tilt_error_deg(up[None], rotated[None])[0]
    assert np.isclose(err, np.degrees(delta), atol=1e-6)


@given(st.floats(-np.pi / 2 * 0.999, np.pi / 2 * 0.999), angles,
       st.floats(0.01, 100.0))
def test_roll_pitch_from_up_inverts_the_convention_at_any_length(roll, pitch, length):
    r, p = analysis.roll_pitch_from_up(length * up_from(roll, pitch))
    assert np.isclose(r, roll, atol=1e-9)
    assert np.isclose(np.angle(np.exp(1j * (p - pitch))), 0.0, atol=1e-6)


def test_up_vector_convention_matches_a_flat_and_a_pitched_sensor():
    # A flat MPU6050 reads +1 g on z; pitch = atan2(-x, z) is +90 degrees with ax = -1 g, and
    # roll = atan2(y, hypot(x, z)) is +90 degrees with ay = +1 g.
    assert np.allclose(analysis.roll_pitch_from_up(np.array([0.0, 0, 1])), (0, 0))
    assert np.allclose(analysis.roll_pitch_from_up(np.array([-1.0, 0, 0])), (0, np.pi / 2))
    assert np.allclose(analysis.roll_pitch_from_up(np.array([0.0, 1, 0])), (np.pi / 2, 0))


@given(hnp.arrays(bool, st.integers(0, 200)))
def test_windows_partition_the_run_around_the_motion(moving):
    w = analysis.windows(moving)
    n = len(moving)
    assert w.still.start == 0 and w.hold.stop == n
    assert w.still.stop == w.move.start and w.move.stop == w.hold.start
    assert not moving[w.still].any() and not moving[w.hold].any()
    assert w.has_motion == bool(moving.any())
    if moving.any():
        assert moving[w.move.start] and moving[w.move.stop - 1]


@given(hnp.arrays(np.int64, st.integers(1, 300), elements=st.integers(0, 60000)),
       st.sampled_from([50, 90, 99, 100]))
def test_percentile_is_numpy_nearest_rank(values, q):
    assert analysis.percentile(values, q) == np.percentile(values, q, method="inverted_cdf")


def test_percentile_of_nothing_is_null():
    assert analysis.percentile(np.array([], dtype=int), 99) is None


def test_duty_from_sleep_counts_the_awake_share():
    cycles = np.array([0, 16000, 32000, 48000])
    slept = np.array([0, 12000, 24000, 36000])  # asleep 3/4 of every period
    assert np.isclose(analysis.duty_from_sleep(cycles, slept), 0.25)
    assert analysis.duty_from_sleep(cycles[:1], slept[:1]) is None


def _rail(n_still=1000, n_move=2500, n_hold=3000, distance=1.2):
    n = n_still + n_move + n_hold
    s = np.clip((np.arange(n) - n_still) / n_move, 0, 1)
    x = distance * (10 * s**3 - 15 * s**4 + 6 * s**5)
    pos = np.zeros((n, 3))
    pos[:, 0] = x
    moving = np.zeros(n, bool)
    moving[n_still:n_still + n_move] = True
    return pos, moving


def test_displacement_of_a_perfect_estimate_is_exact():
    pos, moving = _rail()
    m = analysis.displacement(pos, pos, analysis.windows(moving), 1000)
    assert np.isclose(m["truth_m"], 1.2) and m["error_m"] == 0 and m["hold_drift_m"] == 0


def test_displacement_sees_scale_error_and_drift():
    pos, moving = _rail()
    w = analysis.windows(moving)
    est = pos * 1.02
    est[w.hold.start:, 0] += np.linspace(0, 0.01, w.hold.stop - w.hold.start)
    m = analysis.displacement(est, pos, w, 1000)
    assert 1.9 < m["error_pct"] < 2.3
    assert 0.008 < m["hold_drift_m"] < 0.01


def test_displacement_is_null_without_motion():
    pos = np.zeros((100, 3))
    m = analysis.displacement(pos, pos, analysis.windows(np.zeros(100, bool)), 1000)
    assert all(v is None for v in m.values())


def test_judge_applies_each_limit_to_its_metric():
    metrics = {"calibration": {"iterations": 2, "residual_accel_mg": [0.1, -0.6, 0.2]},
               "displacement": {"error_pct": None}, "noise": {"accel_density_ug_rthz": 700}}
    limits = {"calibration": {"iterations_max": 2, "residual_accel_mg_max": 0.5},
              "displacement": {"error_pct_max": 1.0},
              "noise": {"accel_density_ug_rthz_max": 600.0},
              "temperature": {"die_c_min": 0.0}}
    items = {i["item"]: i for i in judge(metrics, limits)}
    assert set(items) == {"calibration.iterations", "calibration.residual_accel_mg",
                          "noise.accel_density_ug_rthz"}
    assert items["calibration.iterations"]["passed"]
    assert not items["calibration.residual_accel_mg"]["passed"]  # |-0.6| > 0.5
    assert np.isclose(items["calibration.residual_accel_mg"]["margin"], -0.1)
    assert not items["noise.accel_density_ug_rthz"]["passed"]


def test_judge_lower_bounds():
    items = judge({"temperature": {"die_c": -5.0}}, {"temperature": {"die_c_min": 0.0}})
    assert len(items) == 1 and not items[0]["passed"] and items[0]["margin"] == -5.0


mount_angles = st.floats(-np.radians(80), np.radians(80))


@given(angles, mount_angles, mount_angles)
def test_level_frame_is_level_with_the_sensors_x_ahead(yaw, pitch, roll):
    """The firmware's frame (docs/profiles.md, "Frames"): a rotation taking up to +z and the
    sensor's x into the x-z plane, ahead (its heading zero), whatever the sensor's attitude."""
    q = motion.quat_from_euler(roll, pitch, yaw)
    up = motion.quat_rotate(motion.quat_conjugate(q), np.array([0.0, 0.0, 1.0]))
    r = analysis.level_from_sensor(up)
    if max(abs(up[1]), abs(up[2])) < analysis.LEVEL_NEAR_VERTICAL:  # x near vertical
        assert np.array_equal(r, np.eye(3))
        return
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(r @ up, [0.0, 0.0, 1.0], atol=1e-9)
    x = r @ np.array([1.0, 0.0, 0.0])
    assert abs(x[1]) < 1e-9 and x[0] > 0


@given(angles, st.floats(-np.radians(10), np.radians(10)),
       st.floats(-np.radians(10), np.radians(10)), st.floats(-np.radians(10), np.radians(10)))
def test_truth_goes_to_the_firmwares_frame_at_any_heading_and_mount(yaw, m_roll, m_pitch, m_yaw):
    """A push along the rail, the fixture turned `yaw` on the bench and the sensor mounted off:
    in the firmware's frame it is as long, level, and at the heading of the rail seen from the
    sensor's x (the sensor's x is Rz(yaw) Ry(pitch) x of the mount: its heading is the mount's
    yaw exactly), whatever the fixture's heading."""
    q = motion.quat_multiply(motion.quat_from_euler(0.0, 0.0, yaw),
                             motion.quat_from_euler(m_roll, m_pitch, m_yaw))
    rail = motion.quat_rotate(motion.quat_from_euler(0.0, 0.0, yaw), [1.2, 0.0, 0.0])
    d = truth_in_level_frame(rail[None], q)[0]
    assert np.isclose(np.linalg.norm(d), 1.2) and abs(d[2]) < 1e-9
    heading = np.arctan2(d[1], d[0])
    assert abs(heading + m_yaw) < 1e-9


def test_a_wrong_direction_is_an_error_in_a_right_length():
    pos, moving = _rail()
    w = analysis.windows(moving)
    turned = pos @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).T
    m = analysis.displacement(turned, pos, w, 1000)
    assert np.isclose(m["error_pct"], 100 * np.sqrt(2)) and m["compared"] == "vector"
    bench = analysis.displacement(turned, pos, w, 1000, direction_known=False)
    assert np.isclose(bench["error_pct"], 0.0, atol=1e-9) and bench["compared"] == "length"


@given(hnp.arrays(bool, st.integers(0, 300)), st.integers(0, 20))
def test_moves_are_the_runs_of_motion_apart_by_more_than_the_settling(moving, settle):
    ms = analysis.moves(moving, settle)
    covered = np.zeros_like(moving)
    for m in ms:
        assert moving[m.start] and moving[m.stop - 1]
        covered[m] = True
    assert not (moving & ~covered).any()  # every moving sample is in a move
    for a, b in zip(ms, ms[1:], strict=False):
        assert b.start - a.stop > settle  # a shorter rest is no stop


def test_out_and_back_is_judged_move_by_move():
    """Out 0.8 m and back: the whole motion has no length (no error_pct), each leg is judged
    on its own; a wrong return shows there though the way out was right."""
    out, moving_out = _rail(n_hold=2000, distance=0.8)
    back = out[-1] - out[1000:]
    pos = np.vstack([out, back])
    moving = np.concatenate([moving_out, moving_out[1000:]])
    w = analysis.windows(moving)
    m = analysis.displacement(pos, pos, w, 1000, moving=moving)
    assert m["error_pct"] is None and m["move_error_pct"] == 0.0
    est = pos.copy()
    est[len(out):, 1] += np.linspace(0, 0.016, len(back))  # the return drifts 16 mm sideways
    m = analysis.displacement(est, pos, w, 1000, moving=moving)
    # read 0.5 s after the return stops, 2999 samples into it
    assert np.isclose(m["move_error_pct"], 100 * 0.016 * 2999 / (len(back) - 1) / 0.8)
