"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "CPU duty at 1 kHz with a record per sample is 95.7 % against the 50 % limit (`rig run rail "
    "--rate 1000`: every one of the 10,495 records received, 0 overruns, compute p99 3,047 "
    "cycles): a record costs ~7.6k cycles with its interrupts (the UART TX interrupt ~45 cycles "
    "a byte of its 63, the frame with its CRC ~24, its outputs ~1k), and the sample alone ~7.7k "
    "(48.1 % with TLM_DIV=255, test_the_sample_alone_within_the_duty_budget_at_1khz; `python -m "
    "bench.profile rail --rate 1000`)"))
