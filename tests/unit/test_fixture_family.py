"""rig.fixture_family: the real-fixture profiles, drawn per seed and kept as data."""

import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig import RigError, fixture_family
from rig.model import motion

seeds = st.integers(1, 10**6)


@pytest.mark.parametrize("variation", fixture_family.VARIATIONS)
def test_kept_profiles_are_what_the_draw_gives(variation):
    """The files in fixtures/profiles/real/ are data, not hand-edited: `python -m
    rig.fixture_family` wrote them, and they must read back as the draw."""
    for seed in fixture_family.KEPT_SEEDS:
        with fixture_family.kept_path(variation, seed).open("rb") as f:
            assert tomllib.load(f) == fixture_family.draw(variation, seed)


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(list(fixture_family.VARIATIONS)), seeds)
def test_every_draw_is_a_valid_profile_within_the_benchs_ranges(variation, seed):
    data = fixture_family.draw(variation, seed)
    assert data == fixture_family.draw(variation, seed)  # the same every time
    profile = motion.from_dict(data, source="draw")
    for angle in data.get("mount", {}).values():
        assert abs(angle) <= fixture_family.MOUNT_DEG
    assert abs(data.get("attitude", {}).get("pitch", 0.0)) <= fixture_family.SLOPE_DEG
    moves = [s for s in data["segments"] if s["type"] != "still" and s["type"] != "hold"]
    if variation == "push-speed":
        lo, hi = fixture_family.PUSH_S
        assert lo <= moves[0]["duration"] <= hi
    if variation == "warm-up":
        rise = data["segments"][0]["temperature"] - data["temperature"]
        assert 0 < rise <= fixture_family.WARMUP_C
    if variation == "out-and-back":
        assert math.isclose(sum(m["distance"] for m in moves), 0.0, abs_tol=1e-12)
        assert profile.evaluate([profile.duration]).pos[0] == pytest.approx([0, 0, 0], abs=1e-9)
    if variation == "turn":
        assert abs(moves[0]["angle"]) == 90.0
    else:
        # the push runs along the rail: the fixture's x
        fixture_x = motion.quat_rotate(profile.attitude, [1.0, 0.0, 0.0])
        axis = profile.segments[1].axis
        assert abs(abs(float(fixture_x @ axis)) - 1.0) < 1e-9


scalars = st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=64),
                    st.text(max_size=20))
keys = st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True)


@given(st.dictionaries(keys, scalars, max_size=4),
       st.dictionaries(keys, st.floats(allow_nan=False, allow_infinity=False), max_size=3),
       st.lists(st.dictionaries(keys, st.one_of(scalars, st.lists(
           st.floats(allow_nan=False, allow_infinity=False), max_size=3)), max_size=4),
           max_size=3))
def test_to_toml_reads_back_equal(top, table, segments):
    data = {**{k: float(v) if isinstance(v, float) else v for k, v in top.items()
               if k not in ("mount", "segments")}}
    if table:
        data["mount"] = table
    if segments:
        data["segments"] = segments
    assert tomllib.loads(fixture_family.to_toml(data)) == data


@pytest.mark.parametrize("bad", [math.inf, math.nan, True, None])
def test_to_toml_refuses_what_toml_cannot_hold_in_one_sentence(bad):
    with pytest.raises(RigError, match=r"^to_toml: .* is not a string, a finite number"):
        fixture_family.to_toml({"x": bad})


def test_an_unknown_variation_is_named_with_the_known_ones():
    with pytest.raises(RigError, match=r"unknown fixture variation 'tilted'; known: mount, "):
        fixture_family.draw("tilted", 1)
