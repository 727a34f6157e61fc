"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "CPU duty at 1 kHz with a record per sample is 97.5 % against the 50 % limit (`rig run rail "
    "--rate 1000`: every one of the 10,495 records received, 0 overruns, compute p99 3,047 "
    "cycles): a record costs ~6k cycles with its interrupts (the UART TX interrupt ~50 cycles a "
    "byte of its 63, the frame with its CRC ~24), and the sample alone ~8.6k (54 % with "
    "TLM_DIV=100: the estimation ~3k, the TWI read ~2k, the loop ~1k; `python -m "
    "bench.profile rail --rate 1000`)"))
