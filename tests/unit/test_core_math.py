"""Fast integer approximations of the core (ins_math.c), each against its stated bound."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.core import Core


@pytest.fixture(scope="module")
def core():
    return Core()


@given(st.integers(0, 2**32 - 1))
def test_isqrt_is_the_exact_floor(x):
    r = core_lib().isqrt(x)
    assert r * r <= x < (r + 1) * (r + 1)


def test_isqrt_edges(core):
    for x in (0, 1, 2, 3, 4, 2**30, 2**32 - 1, 65535**2, 65535**2 - 1):
        r = core.isqrt(x)
        assert r == math.isqrt(x)


@given(st.integers(1, 65535), st.data())
def test_div_q15_is_the_exact_floor(den, data):
    num = data.draw(st.integers(0, den))
    expect = 32768 if num == den else (num << 15) // den
    assert core_lib().div_q15(num, den) == expect


BOUND_BAM = 2  # ins_math.h: at most 2 BAM16 units (1.9e-4 rad)


def bam_error(core, y, x):
    exact = math.atan2(y, x) * 32768 / math.pi
    got = core.atan2_bam(y, x)
    d = (got - exact + 32768) % 65536 - 32768
    return abs(d)


@settings(max_examples=2000)
@given(st.integers(-(2**30) + 1, 2**30 - 1), st.integers(-(2**30) + 1, 2**30 - 1))
def test_atan2_within_its_bound(y, x):
    if x == 0 and y == 0:
        assert core_lib().atan2_bam(0, 0) == 0
        return
    assert bam_error(core_lib(), y, x) <= BOUND_BAM


def test_atan2_within_its_bound_on_a_dense_circle_and_at_the_axes(core):
    # every direction at 0.01 deg steps, at a small and a large radius
    worst = 0.0
    for radius in (300, 2**29):
        for a in np.radians(np.arange(-180, 180, 0.01)):
            y, x = int(round(radius * math.sin(a))), int(round(radius * math.cos(a)))
            worst = max(worst, bam_error(core, y, x))
    assert worst <= BOUND_BAM
    assert core.atan2_bam(0, 1000) == 0
    assert core.atan2_bam(1000, 0) == 16384
    assert core.atan2_bam(-1000, 0) == -16384
    assert core.atan2_bam(0, -1000) == -32768   # pi wraps to -pi in BAM16


_CORE = None


def core_lib():
    """hypothesis tests do not take function-scoped fixtures: one library per process."""
    global _CORE
    if _CORE is None:
        _CORE = Core()
    return _CORE
