"""The default pipeline at every sample rate the firmware offers above 100 Hz: the fixed-point
scales change with the rate, and a 1.2 m push must still come out as 1.2 m.

Known bug, not covered here: at 100 Hz the stillness detector never engages and the attitude
leaks about 1.7 degrees of gravity into the integration (see the closing note of issue 5)."""

import numpy as np
import pytest

from rig import imu, motion, mpu6050
from rig.core import Core


@pytest.fixture(scope="module")
def push():
    sensor = imu.Sensor("ideal", 1)
    truth, inputs = sensor.run(motion.load("rail"))
    return sensor, truth, inputs


@pytest.mark.parametrize("rate_hz", [1000, 500, 250, 200])
def test_rail_push_is_measured_at_every_rate(push, rate_hz):
    sensor, truth, inputs = push
    q = mpu6050.Quantiser(mpu6050.ChipSettings(
        dlpf_cfg=3, smplrt_div=1000 // rate_hz - 1,
        accel_offsets=sensor.chip.accel_factory_offsets))
    raw = q.push(inputs.accel, inputs.gyro, inputs.temperature)
    core = Core()
    out = core.pipeline(core.config(rate_hz=rate_hz)).run(raw.accel, raw.gyro)
    np.testing.assert_allclose(out["pos_m"][-1], truth.pos[-1], atol=0.003)
