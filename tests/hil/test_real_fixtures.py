"""The real-fixture family (rig.fixture_family, kept in fixtures/profiles/real/): the rail push
and the 90° turn with a real bench's geometry (the sensor mounted off, any heading, a sloped
rail, a shove or a slow push, a pause, out and back, a warming die), judged on the limits of
the ideal runs; a variation that cannot meet one for a physical reason has its own, with the
reason, in fixtures/limits.toml [real_fixtures.VARIATION]. CI runs FAMILY_SEEDS
(rig.pytest_plugin); `-m real_fixtures --rig-seeds 10` runs all ten kept seeds."""

import pytest

from rig import fixture_family
from rig.limits import judge

pytestmark = pytest.mark.real_fixtures


def judged(metrics: dict, limits: dict, variation: str, *sections: str) -> list[str]:
    """The items outside their limits: each section's, with the variation's own in place."""
    own = limits.get("real_fixtures", {}).get(variation, {})
    table = {s: {**limits[s], **own.get(s, {})} for s in sections}
    items = judge(metrics, table)
    assert items, f"no metric of {sections} applies to this run"
    return [f"{i['item']} = {i['value']} (limit {i['bound']} {i['limit']})"
            for i in items if not i["passed"]]


@pytest.mark.parametrize("variation", fixture_family.RAIL_VARIATIONS)
def test_rail_on_a_real_fixture(run_profile, limits, family_seed, variation):
    """Every move's displacement as a vector in the firmware's level frame, and the drift in
    the hold after the last; every sample in time."""
    profile = fixture_family.load(variation, family_seed)
    metrics = run_profile(profile, seed=family_seed).metrics
    assert metrics["displacement"]["move_error_pct"] is not None
    failed = judged(metrics, limits, variation, "displacement", "samples")
    assert not failed, "; ".join(failed)


def test_turn_on_a_real_fixture(run_profile, limits, family_seed):
    """The 90° turn with the sensor mounted off: peak and steady tilt error."""
    metrics = run_profile(fixture_family.load("turn", family_seed), seed=family_seed).metrics
    failed = judged(metrics, limits, "turn", "angle", "samples")
    assert not failed, "; ".join(failed)
