"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR is awake ~15.3k of the 16k cycles per sample: "
    "every data-ready is processed (`rig run rail --rate 1000`: 0 of 10,495 lost, compute p99 "
    "3,066 cycles) but 9 % of the RIG_SAMPLE records are dropped and counted (9,588 sent, CPU "
    "duty 96 %, limit 50 %): a record costs ~6.5k cycles, ~4.3k of them its 63 bytes (UART TX "
    "interrupt ~45 cycles a byte, frame writing with the CRC ~24; `python -m bench.profile rail "
    "--rate 1000`)"))
