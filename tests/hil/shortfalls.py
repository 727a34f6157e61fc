"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR is awake ~15.3k of the 16k cycles per sample "
    "(`python -m bench.profile rail --rate 1000`: UART TX interrupt ~2.8k at ~43 cycles a byte, "
    "sample_process ~2k with the core's stages, frame writing ~1.4k, TWI ~1.4k): every "
    "data-ready is processed (`rig run rail --rate 1000`: 0 of 10,495 lost) but 16 % of the "
    "RIG_SAMPLE records are dropped and counted (8,781 sent, CPU duty 96 %, compute p99 4,687 "
    "cycles with the interrupts inside its stamps, p99 952 us)"))
