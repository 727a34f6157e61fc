"""rig.model.motion: built-in profiles, kinematic consistency of truth, and the loader's errors."""

import math

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from rig import RigError
from rig.model import motion

G = 9.80665
BUILTINS = ["still", "rail", "tilt", "tilt-roll", "six-position"]


def rotation_matrix(roll, pitch, yaw):
    """R = Rz(yaw) Ry(pitch) Rx(roll), built independently of rig.model.motion's quaternions."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def cumtrapz(y, dt):
    return np.concatenate([np.zeros((1,) + y.shape[1:]),
                           np.cumsum((y[1:] + y[:-1]) * (dt / 2), axis=0)])


@pytest.fixture(scope="module")
def truths():
    return {name: motion.load(name).truth(1000) for name in BUILTINS}


def test_builtins_are_listed_and_have_exact_durations(truths):
    assert set(BUILTINS) <= set(motion.builtin_names())
    expected = {"still": 10.0, "rail": 10.5, "tilt": 9.0, "tilt-roll": 9.0}
    for name, duration in expected.items():
        assert motion.load(name).duration == duration
        assert len(truths[name]) == duration * 1000
    assert truths["rail"].t[-1] == pytest.approx(10.499, abs=1e-12)


@pytest.mark.parametrize("name", BUILTINS)
def test_integrated_acceleration_reproduces_velocity_and_position(truths, name):
    tr = truths[name]
    vel = cumtrapz(tr.acc, 1e-3)
    pos = cumtrapz(tr.vel, 1e-3)
    assert np.abs(vel - tr.vel).max() < 1e-6
    assert np.abs(pos - tr.pos).max() < 1e-6


@pytest.mark.parametrize("name", BUILTINS)
def test_quaternions_are_unit_and_body_rate_is_their_derivative(truths, name):
    tr = truths[name]
    assert np.abs(np.linalg.norm(tr.quat, axis=1) - 1).max() < 1e-12
    # q' = q ⊗ (0, ω) / 2, checked by central differences
    dq = (tr.quat[2:] - tr.quat[:-2]) / 2e-3
    omega_q = np.column_stack([np.zeros(len(tr) - 2), tr.rate[1:-1]])
    expected = motion.quat_multiply(tr.quat[1:-1], omega_q) / 2
    assert np.abs(dq - expected).max() < 1e-3 * max(1.0, np.abs(tr.rate).max())


@pytest.mark.parametrize("name", BUILTINS)
def test_specific_force_at_rest_is_gravity_in_sensor_axes(truths, name):
    tr = truths[name]
    rest = np.flatnonzero(np.all(tr.rate == 0, axis=1) & np.all(tr.acc == 0, axis=1))
    assert len(rest) > 0.5 * len(tr)
    for i in rest[:: max(1, len(rest) // 50)]:
        r = rotation_matrix(*tr.rpy[i])
        np.testing.assert_allclose(tr.specific_force[i], r.T @ [0, 0, G], atol=1e-9)


def test_flat_still_sensor_reads_plus_one_g_on_z(truths):
    assert (truths["still"].specific_force == [0.0, 0.0, G]).all()


def test_rail_moves_exactly_1_2_m_along_x(truths):
    tr = truths["rail"]
    end = motion.load("rail").evaluate([10.5])
    assert end.pos[0].tolist() == [1.2, 0.0, 0.0]
    assert tr.pos[-1].tolist() == [1.2, 0.0, 0.0]
    assert (tr.pos[:3000] == 0).all() and (tr.pos[5500:, 0] == 1.2).all()
    assert (tr.vel[5500:] == 0).all()
    assert np.abs(tr.acc[:, 0]).max() == pytest.approx(10 / math.sqrt(3) * 1.2 / 2.5**2,
                                                       rel=1e-6)
    # the push changes the specific force on x only: attitude stays flat
    assert (tr.specific_force[:, 1] == 0).all() and (tr.specific_force[:, 2] == G).all()


@pytest.mark.parametrize("name, final_force", [
    ("tilt", [-G, 0.0, 0.0]), ("tilt-roll", [0.0, G, 0.0])])
def test_tilt_ends_at_exactly_90_degrees(truths, name, final_force):
    tr = truths[name]
    up0, up1 = tr.up()[0], tr.up()[-1]
    assert math.degrees(math.acos(np.clip(up0 @ up1, -1, 1))) == pytest.approx(90, abs=1e-9)
    np.testing.assert_allclose(tr.specific_force[-1], final_force, atol=1e-12)
    axis = 1 if name == "tilt" else 0
    assert math.degrees(tr.rpy[-1, axis]) == pytest.approx(90.0, abs=1e-6)
    # 90° in 1 s min-jerk: peak 1.875 x 90 = 168.75 °/s, at the middle of the turn
    assert math.degrees(np.abs(tr.rate[:, axis]).max()) == pytest.approx(168.75, rel=1e-6)
    assert math.degrees(tr.rate[3500, axis]) == pytest.approx(168.75, rel=1e-9)


def test_six_position_holds_put_each_axis_up_and_down(truths):
    profile = motion.load("six-position")
    tr = truths["six-position"]
    seen = set()
    for i, seg in enumerate(profile.segments):
        if seg.kind == "still":
            f = tr.specific_force[tr.segment == i].mean(axis=0) / G
            axis = int(np.argmax(np.abs(f)))
            assert abs(f[axis]) == pytest.approx(1.0, abs=1e-12)
            seen.add((axis, int(np.sign(f[axis]))))
    assert seen == {(a, s) for a in range(3) for s in (-1, 1)}


def test_truth_chunks_concatenate_to_the_whole_truth():
    profile = motion.load("tilt")
    whole = profile.truth(1000)
    chunks = list(profile.truth_chunks(1000, chunk=777))
    assert [len(c) for c in chunks[:-1]] == [777] * (len(chunks) - 1)
    for field in ("index", "t", "pos", "quat", "rate", "specific_force", "temperature"):
        joined = np.concatenate([getattr(c, field) for c in chunks])
        assert np.array_equal(joined, getattr(whole, field)), field


def test_attitude_mount_gravity_and_temperature_options():
    profile = motion.from_dict({
        "gravity": 9.81, "temperature": 20.0,
        "attitude": {"yaw": 90.0}, "mount": {"roll": 2.0, "pitch": -1.0},
        "segments": [{"type": "still", "duration": 1.0, "temperature": 30.0},
                     {"type": "rotate", "axis": "z", "angle": -90.0, "duration": 1.0}],
    })
    tr = profile.truth(1000)
    # the mount misalignment tilts the sensor against the flat fixture
    np.testing.assert_allclose(
        tr.specific_force[0], rotation_matrix(math.radians(2), math.radians(-1), 0).T
        @ [0, 0, 9.81], atol=1e-12)
    assert math.degrees(tr.rpy[0, 2]) == pytest.approx(90.0, abs=1e-9)
    assert math.degrees(profile.evaluate([2.0]).rpy[0, 2]) == pytest.approx(0.0, abs=1e-9)
    # yaw turns about the vertical leave the specific force alone
    assert np.abs(tr.specific_force - tr.specific_force[0]).max() < 1e-12
    # temperature ramps linearly over its segment, then holds
    assert tr.temperature[0] == 20.0 and tr.temperature[500] == pytest.approx(25.0)
    assert (tr.temperature[1000:] == 30.0).all()
    # the body rate of a yaw turn is mostly about the sensor's z, tilted by the mount
    assert np.argmax(np.abs(tr.rate[1500])) == 2


def test_body_frame_rotation_turns_about_the_sensor_axis():
    segments = [{"type": "rotate", "axis": "y", "angle": 90.0, "duration": 1.0},
                {"type": "rotate", "axis": "x", "angle": 90.0, "duration": 1.0, "frame": "body"}]
    tr = motion.from_dict({"segments": segments}).truth(1000)
    rate = np.degrees(tr.rate[1500])
    assert abs(rate[0]) > 100 and abs(rate[1]) < 1e-9 and abs(rate[2]) < 1e-9
    nav = motion.from_dict({"segments": [segments[0], dict(segments[1], frame="nav")]})
    # about the fixed nav x, the same turn is about the sensor's z once pitched 90°
    assert np.argmax(np.abs(nav.truth(1000).rate[1500])) == 2


# ---- errors -----------------------------------------------------------------------------

def write(tmp_path, text, name="mine.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


STILL = '[[segments]]\ntype = "still"\nduration = 1.0\n'


@pytest.mark.parametrize("segment, pieces", [
    ('type = "wiggle"\nduration = 1.0', ["segment 1", "unknown segment type", "wiggle"]),
    ('type = "still"', ["segment 1", "still", "duration"]),
    ('type = "still"\nduration = -1.0', ["segment 1", "duration", "positive"]),
    ('type = "still"\nduration = 0', ["segment 1", "duration", "positive"]),
    ('type = "translate"\naxis = "x"\ndistance = 1.4\nduration = 3.0',
     ["segment 1", "translate", "distance"]),
    ('type = "translate"\naxis = "x"\ndistance = 1.2\nduration = 0.3',
     ["segment 1", "translate", "duration", "acceleration"]),
    ('type = "translate"\naxis = "x"\ndistance = 0.03\nduration = 0.1',
     ["segment 1", "translate", "duration", "jerk"]),
    ('type = "rotate"\naxis = "y"\nangle = 720.0\nduration = 0.5',
     ["segment 1", "rotate", "duration", "rate"]),
    ('type = "rotate"\naxis = "w"\nangle = 90.0\nduration = 1.0',
     ["segment 1", "rotate", "axis"]),
    ('type = "rotate"\naxis = [0, 0, 0]\nangle = 90.0\nduration = 1.0',
     ["segment 1", "axis"]),
    ('type = "rotate"\naxis = "x"\nangle = 90.0\nduration = 1.0\nframe = "world"',
     ["segment 1", "frame"]),
    ('type = "still"\nduration = 1.0\nspeed = 3', ["segment 1", "unknown key", "speed"]),
    ('type = "still"\nduration = "long"', ["segment 1", "duration", "number"]),
])
def test_bad_segments_name_file_segment_and_field(tmp_path, segment, pieces):
    path = write(tmp_path, STILL + "\n[[segments]]\n" + segment + "\n")
    with pytest.raises(RigError) as err:
        motion.load(path)
    for piece in [str(path), *pieces]:
        assert piece in str(err.value)


def test_a_path_longer_than_the_rail_names_the_segment(tmp_path):
    push = '[[segments]]\ntype = "translate"\naxis = "x"\ndistance = {}\nduration = 3.0\n'
    path = write(tmp_path, push.format(0.8) + STILL + push.format(0.6))
    with pytest.raises(RigError, match=r"segment 2 \(translate\).*1\.4 m.*usable 1\.3 m"):
        motion.load(path)
    # back and forth within the travel is fine
    motion.load(write(tmp_path, push.format(1.3) + push.format(-1.3), "ok.toml"))


@pytest.mark.parametrize("text, pieces", [
    ('wind = 3\n' + STILL, ["unknown key", "wind"]),
    ('[attitude]\nrol = 3\n' + STILL, ["attitude", "rol"]),
    ('[mount]\nroll = 45\n' + STILL, ["mount", "roll"]),
    ('gravity = 3.7\n' + STILL, ["gravity"]),
    ('name = "x"\n', ["segments"]),
    ('segments = 3\n', ["segments"]),
    ('[[segments]\n', ["not valid TOML"]),
])
def test_bad_profiles_name_file_and_field(tmp_path, text, pieces):
    path = write(tmp_path, text)
    with pytest.raises(RigError) as err:
        motion.load(path)
    for piece in [str(path), *pieces]:
        assert piece in str(err.value)


def test_unknown_builtin_lists_the_builtins():
    with pytest.raises(RigError, match="no profile named 'rial'.*rail.*tilt"):
        motion.load("rial")


def test_load_by_path_uses_the_file_stem_as_name(tmp_path):
    assert motion.load(write(tmp_path, STILL, "quiet.toml")).name == "quiet"


_words = st.sampled_from(["type", "duration", "axis", "distance", "angle", "frame",
                          "temperature", "still", "hold", "translate", "rotate", "x", "-y",
                          "nav", "body", "roll", "pitch", "yaw", "junk"])
_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20)
            | st.floats(allow_nan=True, allow_infinity=True) | _words | st.text(max_size=5))
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(_words, inner, max_size=4), max_leaves=10)
_segment = st.fixed_dictionaries(
    {"type": st.sampled_from(["still", "hold", "translate", "rotate", "spin"]) | _values},
    optional={"duration": st.floats(-1, 20) | _values, "axis": _words | _values,
              "distance": st.floats(-2, 2) | _values, "angle": st.floats(-400, 400) | _values,
              "frame": _words, "temperature": st.floats(-50, 90), "junk": _values})
_profile = st.fixed_dictionaries(
    {}, optional={"segments": st.lists(_segment, max_size=5) | _values,
                  "gravity": st.floats(9, 10) | _values, "temperature": _values,
                  "attitude": st.dictionaries(_words, st.floats(-200, 200) | _values),
                  "mount": st.dictionaries(_words, st.floats(-20, 20)), "name": _values,
                  "description": _values, "junk": _values})


@settings(max_examples=400, deadline=None)
@given(_profile | _values)
def test_loader_fuzz_raises_only_rig_errors_and_valid_profiles_evaluate(data):
    try:
        profile = motion.from_dict(data, source="fuzz.toml")
    except RigError as err:
        assert "fuzz.toml" in str(err)
        event("rejected")
        return
    event("valid")
    tr = profile.evaluate([0.0, profile.duration / 2, profile.duration])
    assert np.isfinite(tr.specific_force).all() and np.isfinite(tr.pos).all()
    assert np.abs(tr.pos).max() <= motion.RAIL_USABLE_M + 1e-9
