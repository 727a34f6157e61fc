"""The MAVLink messages the host sends our firmware: parameters and commands."""

from rig.mavlink import dialect

# emulator's; a bench run already waits ~10 s for the calibration at 500 Hz)
FIRMWARE_SYSTEM, FIRMWARE_COMPONENT = 1, 1


def param_set(name: str, value: float):
    m = dialect.module()
    return m.MAVLink_param_set_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT, name.encode(),
                                       float(value), m.MAV_PARAM_TYPE_REAL32)


def command(cmd: int, *params: float):
    p = list(params) + [0.0] * (7 - len(params))
    return dialect.module().MAVLink_command_long_message(FIRMWARE_SYSTEM, FIRMWARE_COMPONENT,
                                                         cmd, 0, *p)


def calibrate_command():
    # MAVLink: param1 = 1 gyro calibration, param5 = 1 accelerometer calibration
    return command(dialect.module().MAV_CMD_PREFLIGHT_CALIBRATION, 1, 0, 0, 0, 1)


def store_command():
    # MAV_CMD_PREFLIGHT_STORAGE param1 = 1: write parameters (and calibration) to EEPROM
    return command(dialect.module().MAV_CMD_PREFLIGHT_STORAGE, 1)
