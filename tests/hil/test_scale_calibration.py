"""Scale calibration end to end on the emulated Uno: the host's fit reaches the firmware
(RIG_CAL_SET echoed), survives a power cycle in EEPROM, and removes the scale and cross-axis
errors that offsets alone leave."""

import shutil
import struct

import numpy as np
import pytest

from rig.analysis.calibration import calibration_metrics
from rig.mavlink import dialect
from rig.mavlink.messages import FIRMWARE_COMPONENT, FIRMWARE_SYSTEM, calibrate_command
from rig.model.imu import Sensor
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.procedures import scale
from rig.procedures.session import BOOT_S, CAL_S, calibration_plan, check_boot, still_profile
from rig.targets.base import Plan, Unit

pytestmark = pytest.mark.sim_only
CHIP = 4  # one unit: the rail and tilt tests run seeds 1-3 through the same procedure
REC = 16  # record address in the EEPROM image (firmware/store.c)


@pytest.fixture(scope="module")
def offset_calibrated(rig, tmp_path_factory):
    """A typical unit after the still fixture's offset calibration, stored."""
    eeprom = tmp_path_factory.mktemp("scale") / "offsets.eeprom"
    capture = rig.execute(calibration_plan(), Unit("typical", CHIP, eeprom))
    cal = calibration_metrics(capture, BOOT_S + CAL_S)
    assert cal["converged"]
    return eeprom, cal["offsets"]["gyro_residual"]


def test_scale_calibration_reaches_the_firmware_survives_a_power_cycle_and_helps(
        rig, offset_calibrated, tmp_path):
    eeprom, gyro_residual = offset_calibrated
    before = scale.verify(rig, Unit("typical", CHIP, eeprom))
    unit = Unit("typical", CHIP, tmp_path / "scaled.eeprom")
    shutil.copy(eeprom, unit.eeprom)
    fit = scale.calibrate(rig, unit, gyro_residual)  # raises unless both echoes match
    after = scale.verify(rig, unit)  # a new session: a power cycle, from the EEPROM
    assert after["loaded"]
    assert fit.gyro_axes == [0, 1, 2]
    # the sample clock, measured over the tilt table's run, is kept in the record (layout 2:
    # the calibration result ends the body, its clock last)
    assert fit.clock_ppm == pytest.approx(Sensor("typical", CHIP).chip.clock_ppm, abs=25)
    image = unit.eeprom.read_bytes()
    length = struct.unpack_from("<H", image, REC + 5)[0]
    assert image[REC + 2] == 2
    assert struct.unpack_from("<f", image, REC + 7 + length - 4)[0] == \
        np.float32(fit.clock_ppm)
    assert max(after["verify_accel_mg"]) < 1.0 < max(before["verify_accel_mg"]) / 5
    assert max(after["verify_tilt_deg"]) < 0.1 < max(before["verify_tilt_deg"]) / 5


def test_cal_set_is_refused_out_of_range_or_while_calibrating(rig, offset_calibrated,
                                                             tmp_path):
    mav = dialect.module()
    eeprom = tmp_path / "unit.eeprom"
    shutil.copy(offset_calibrated[0], eeprom)

    def cal_set(q):
        return mav.MAVLink_rig_cal_set_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT,
                                               0, [q, 0, 0, 0, q, 0, 0, 0, q], [1.0, 2.0, 3.0])

    at = [0.35, BOOT_S + 0.2, BOOT_S + 0.5, BOOT_S + CAL_S]
    plan = Plan(still_profile(at[-1] + 0.5),
                [(int(s * INTERNAL_RATE_HZ), m) for s, m in zip(at, [
                    cal_set(scale.Q14_MAX + 1), calibrate_command(),
                    cal_set(scale.Q14), cal_set(scale.Q14 - 7)], strict=True)])
    capture = rig.execute(plan, Unit("typical", CHIP, eeprom))
    check_boot(capture)
    echoes = capture.of_type("RIG_CAL_SET")
    assert [e.matrix[0] for e in echoes] == [scale.Q14 - 7]  # only the one after calibration
    assert np.float32(echoes[0].residual).tolist() == [1.0, 2.0, 3.0]
    assert echoes[0].clock_ppm == 0.0  # a sender without the field: the nominal clock
