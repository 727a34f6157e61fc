"""Targets the firmware does not meet yet, as strict expected failures: the day one is met,
its test says so. Each reason is what was measured."""

import pytest

SLOW_AT_1KHZ = pytest.mark.xfail(strict=True, reason=(
    "at 1 kHz with a record per sample the AVR is awake ~21k of 16k cycles per sample "
    "(estimation ~3.2k, ins_output ~6k per record, platform ~6k): CPU duty 100 %, overruns"))
NO_SCALE_CALIBRATION = pytest.mark.xfail(strict=True, reason=(
    "calibration sets offsets only: the core's six-position and 90-degree-turn scale fits "
    "are not driven by the firmware or `rig accept` yet, so the unit's scale and cross-axis "
    "errors (+-3 %, +-2 %) stay in displacement and tilt"))
