"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR needs ~18k of the 16k cycles per sample "
    "(`python -m bench.profile still --rate 1000`: UART TX interrupt ~3.4k and frame writing "
    "~2k for ~72 bytes, outputs and record ~2.3k, estimation ~3.8k, TWI ~1.4k, loop): CPU duty "
    "100 %, ~12 % of the data-readies missed; TLM_DIV=4 gives 76 % and a few overruns"))
ZUPT_WINDOW_IN_SAMPLES = pytest.mark.xfail(strict=True, reason=(
    "the stillness detector's window ZUPT_N is 250 samples: 0.25 s at the 1 kHz it was set "
    "for, 1 s at the suite's 250 Hz, so the velocity-drift removal has not acted yet when the "
    "end of the move is read 0.5 s after the stop. Measured on offset- and scale-calibrated "
    "units, seeds 1-3 at 250 Hz: 1.19-3.39 % and 10.7-40.3 mm; with ZUPT_N=63 (0.25 s) "
    "0.38-0.60 % and 4.2-5.0 mm (offsets only, ZUPT_N=63: 0.89-1.42 %)"))
