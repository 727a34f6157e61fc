"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR is awake ~15.2k of the 16k cycles per sample "
    "(`python -m bench.profile still --rate 1000`: UART TX interrupt ~2.4k, sample_process ~2.1k "
    "and the core's stages, frame writing ~1.2k, telemetry ~1k, TWI): every data-ready is "
    "processed (`rig run rail --rate 1000`: 0 of 10,495 lost, 25 % read late) but a third of the "
    "RIG_SAMPLE records are dropped and counted (6,997 sent, CPU duty 95 %, p99 959 us); "
    "TLM_DIV=4 gives 77 % and 3 overruns"))
