"""The chip's side of a run, for any firmware: what the firmware set in the emulated MPU6050
(its register writes, `reg` events of the harness) and the calibration it reached by writing
the offset registers, judged against the unit's true errors (docs/any-firmware.md).
"""

from __future__ import annotations

import numpy as np

CPU_HZ = 16_000_000
G0 = 9.80665
XA_OFFS_H, XG_OFFS_USRH = 0x06, 0x13
SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG = 0x19, 0x1A, 0x1B, 0x1C
INT_ENABLE, PWR_MGMT_1 = 0x38, 0x6B
DEVICE_RESET = 0x80
DLPF_HZ = (260, 184, 94, 44, 21, 10, 5, 260)
GYRO_DPS = (250, 500, 1000, 2000)
ACCEL_G = (2, 4, 8, 16)
CLOCK = ("internal 8 MHz", "gyro X PLL", "gyro Y PLL", "gyro Z PLL", "external 32.768 kHz",
         "external 19.2 MHz", "reserved", "stopped")
ACCEL_OFFSET_LSB_G = 2048.0  # XA_OFFS: +-16 g full scale, bit 0 reserved
GYRO_OFFSET_LSB_DPS = 32.8  # XG_OFFS_USR: +-1000 dps full scale
BURST_GAP_S = 0.1
"""Offset writes closer than this belong to one calibration step (an iteration)."""
_OFFSET_NAMES = {XA_OFFS_H + 2 * i: f"{a}A_OFFS" for i, a in enumerate("XYZ")} | \
    {XG_OFFS_USRH + 2 * i: f"{a}G_OFFS_USR" for i, a in enumerate("XYZ")}


def _registers(accel_factory) -> np.ndarray:
    reg = np.zeros(128, np.int64)
    reg[PWR_MGMT_1] = 0x40  # asleep
    for i, v in enumerate(accel_factory):
        reg[XA_OFFS_H + 2 * i], reg[XA_OFFS_H + 2 * i + 1] = (int(v) & 0xFFFF) >> 8, int(v) & 0xFF
    return reg


def _int16(reg: np.ndarray, r: int) -> int:
    v = int(reg[r]) << 8 | int(reg[r + 1])
    return v - 0x10000 if v & 0x8000 else v


def replay(writes: np.ndarray, accel_factory) -> tuple[np.ndarray, list[dict]]:
    """The register file after the firmware's writes (cycle, register, value), and each offset
    register pair's changes: {at_s, register, value}."""
    reg = _registers(accel_factory)
    changes = []
    for cycle, r, v in writes:
        if r == PWR_MGMT_1 and v & DEVICE_RESET:
            reg = _registers(accel_factory)
            continue
        reg[r & 0x7F] = v
        for base in (XA_OFFS_H, XG_OFFS_USRH):
            if 0 <= r - base < 6 and (r - base) % 2 == 1:  # the low byte completes a pair
                pair = r - 1
                changes.append({"at_s": float(cycle / CPU_HZ), "register": _OFFSET_NAMES[pair],
                                "value": _int16(reg, pair)})
    return reg, changes


def configuration(reg: np.ndarray, writes: np.ndarray, changes: list[dict]) -> dict:
    """What the firmware set: full scales, DLPF, sample rate, clock source, and the offset
    registers it wrote (replay's changes)."""
    dlpf = int(reg[CONFIG]) & 7
    gyro_hz = 8000 if dlpf in (0, 7) else 1000
    return {
        "accel_fs_g": ACCEL_G[(int(reg[ACCEL_CONFIG]) >> 3) & 3],
        "gyro_fs_dps": GYRO_DPS[(int(reg[GYRO_CONFIG]) >> 3) & 3],
        "dlpf_cfg": dlpf, "dlpf_hz": DLPF_HZ[dlpf],
        "sample_rate_hz": gyro_hz / (1 + int(reg[SMPLRT_DIV])),
        "clock_source": CLOCK[int(reg[PWR_MGMT_1]) & 7],
        "asleep": bool(reg[PWR_MGMT_1] & 0x40),
        "int_enable": int(reg[INT_ENABLE]),
        "register_writes": int(len(writes)),
        "offsets_written": changes,
    }


def calibration(reg: np.ndarray, changes: list[dict], input_error_accel: np.ndarray,
                input_error_gyro: np.ndarray, accel_limit_mg: float,
                gyro_limit_dps: float) -> dict:
    """The calibration judged from the chip: the residual error of its outputs over the still
    window with the offset registers in force at the end (still_input_error says how);
    converged: offsets written and every axis within the limits."""
    out = {"converged": None, "iterations": None, "still_s": None,
           "residual_accel_mg": None, "residual_gyro_dps": None}
    if input_error_accel.size == 0:
        return out
    accel = [1000 * (input_error_accel[i] / G0 + (_int16(reg, XA_OFFS_H + 2 * i) & ~1)
                     / ACCEL_OFFSET_LSB_G) for i in range(3)]
    gyro = [float(np.degrees(input_error_gyro[i])) + _int16(reg, XG_OFFS_USRH + 2 * i)
            / GYRO_OFFSET_LSB_DPS for i in range(3)]
    out["residual_accel_mg"] = [float(a) for a in accel]
    out["residual_gyro_dps"] = [float(g) for g in gyro]
    if not changes:
        out["converged"] = False
        return out
    times = [c["at_s"] for c in changes]
    out["iterations"] = 1 + int((np.diff(times) > BURST_GAP_S).sum())
    out["still_s"] = times[-1]
    out["converged"] = bool(max(map(abs, accel)) <= accel_limit_mg and
                            max(map(abs, gyro)) <= gyro_limit_dps)
    return out


def still_input_error(truth, inputs_accel: np.ndarray, inputs_gyro: np.ndarray,
                      still: slice) -> tuple[np.ndarray, np.ndarray]:
    """Mean over the still window of the chip's inputs minus truth (m/s², rad/s). rig.model.imu's
    inputs carry the sensor's errors minus the factory trim, which the factory offset
    registers add back: so the residual is this plus what the offset registers in force add,
    factory trim or not."""
    if still.stop <= still.start:
        return np.zeros(0), np.zeros(0)
    a = inputs_accel[still] - truth.specific_force[still]
    w = inputs_gyro[still] - truth.rate[still]
    return a.mean(axis=0), w.mean(axis=0)
