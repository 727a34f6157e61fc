"""The estimation core's AVR product routines (firmware/core/ins_mul.c, through the call sites
of ins_mul.h) against exact products: the real routines in simavr (test firmware mul.c), one
emulated AVR serving every example."""

import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.sim import Harness, fw_elf

STILL = np.array([[0.0, 0.0, 9.80665, 0.0, 0.0, 0.0, 25.0]])
MS_PER_REQUEST = 0.2  # 11 bytes at 1 Mbaud: a generous bound before the AVR is called hung
WALL_S = 20.0
I16 = st.integers(-32768, 32767)
I32 = st.integers(-(2**31), 2**31 - 1)
EXTREMES16 = [-32768, -32767, -256, -255, -129, -128, -1, 0, 1, 127, 128, 255, 256, 32767]


class Multiplier:
    """The test firmware on a live emulator: requests in, products out."""

    def __init__(self, harness):
        self.h, self.got = harness, 0

    def run(self, requests: list[tuple[int, int, int]]) -> list[int]:
        """(op, a, x) with op 0: a * x (x int16), 1: low 32 bits of a * x (x int32),
        2: (a * x) >> 16 (a uint16, x int32)."""
        fmt = {0: "<Bhh2x", 1: "<Bhi", 2: "<BHi"}
        self.h.send_uart(b"".join(struct.pack(fmt[op], op, a, x) for op, a, x in requests))
        want = self.got + 4 * len(requests)
        # lockstep: simulated time passes as samples arrive; these bound it, the wall-clock
        # wait is only for the emulator to get there
        self.h.send_samples(np.repeat(STILL, int(len(requests) * MS_PER_REQUEST) + 2, axis=0))
        deadline = time.monotonic() + WALL_S
        while len(self.h.uart_bytes) < want and time.monotonic() < deadline:
            time.sleep(0.002)
        assert len(self.h.uart_bytes) >= want, (
            f"mul.elf answered {len(self.h.uart_bytes) - self.got} of {4 * len(requests)} "
            "bytes in its simulated time")
        out = self.h.uart_bytes[self.got:want]
        self.got = want
        return list(struct.unpack(f"<{len(requests)}i", out))


@pytest.fixture(scope="module")
def avr():
    h = Harness(fw_elf("mul"))
    with h:
        h.capture_uart()
        yield Multiplier(h)
        h.end()
        h.wait()


def low32(v: int) -> int:
    return (v + 2**31) % 2**32 - 2**31


def test_mul16_exact_on_every_pair_of_extremes(avr):
    pairs = [(a, b) for a in EXTREMES16 for b in EXTREMES16]
    assert avr.run([(0, a, b) for a, b in pairs]) == [a * b for a, b in pairs]


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.lists(st.tuples(I16, I16), min_size=1, max_size=40))
def test_mul16_exact(avr, pairs):
    assert avr.run([(0, a, b) for a, b in pairs]) == [a * b for a, b in pairs]


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.lists(st.tuples(I16, I32), min_size=1, max_size=40))
def test_mul16x32_is_the_low_word_of_the_product(avr, pairs):
    assert avr.run([(1, m, x) for m, x in pairs]) == [low32(m * x) for m, x in pairs]


def test_mul16x32_on_extremes(avr):
    xs = [-(2**31), -(2**31) + 1, -65536, -1, 0, 1, 65535, 65536, 2**31 - 1]
    pairs = [(m, x) for m in EXTREMES16 for x in xs]
    assert avr.run([(1, m, x) for m, x in pairs]) == [low32(m * x) for m, x in pairs]


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(st.lists(st.tuples(st.integers(0, 65535), I32), min_size=1, max_size=40))
def test_mulhi16x32_is_the_floor_of_the_product_over_2_16(avr, pairs):
    assert avr.run([(2, m, x) for m, x in pairs]) == [(m * x) >> 16 for m, x in pairs]


def test_mulhi16x32_on_extremes(avr):
    ms = [0, 1, 255, 256, 32767, 32768, 65280, 65535]
    xs = [-(2**31), -(2**31) + 1, -65537, -65536, -256, -1, 0, 1, 255, 65535, 2**31 - 1]
    pairs = [(m, x) for m in ms for x in xs]
    assert avr.run([(2, m, x) for m, x in pairs]) == [(m * x) >> 16 for m, x in pairs]
