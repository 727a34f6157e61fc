"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR needs ~18k of the 16k cycles per sample "
    "(`python -m bench.profile still --rate 1000`: UART TX interrupt ~3.4k and frame writing "
    "~2k for ~72 bytes, outputs and record ~2.3k, estimation ~3.8k, TWI ~1.4k, loop): CPU duty "
    "100 %, ~12 % of the data-readies missed; TLM_DIV=4 gives 76 % and a few overruns"))
