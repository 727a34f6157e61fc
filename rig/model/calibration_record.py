"""The firmware's EEPROM record (firmware/store.c), read on the host: the one place that knows
its layout, so that a unit's calibration can be checked from the bytes the firmware loads.

Record at offset 16: magic "RG", layout, table crc[2], body length[2], body, crc16[2] over all
before it (avr-libc's _crc16_update, 0xFFFF first). Body: every parameter as a float, then the
calibration result (ins_cal_result_t: packed, little-endian, as avr-gcc lays it out).
"""

import struct
from pathlib import Path

import numpy as np

from rig import RigError

RECORD_AT = 16
LAYOUT = 2
_HEADER = struct.Struct("<2sBHH")
_CAL = struct.Struct("<3h3h3f3f9f9fBHf")  # ins_cal_result_t, firmware/core/ins_cal.h


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """avr-libc's _crc16_update over data (polynomial 0xA001, reflected)."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def calibration(path: Path) -> dict:
    """The calibration the firmware loads from this EEPROM image at boot; RigError saying what
    is wrong if it would not load it (no record, a bad CRC, another layout)."""
    try:
        image = Path(path).read_bytes()
    except OSError as e:
        raise RigError(f"cannot read {path}: {e.strerror}") from None
    head = image[RECORD_AT:RECORD_AT + _HEADER.size]
    if len(head) < _HEADER.size or head[:2] != b"RG":
        raise RigError("no calibration record (erased or empty)")
    _, layout, _, length = _HEADER.unpack(head)
    end = RECORD_AT + _HEADER.size + length
    if length < _CAL.size or end + 2 > len(image):
        raise RigError(f"the record's length ({length} B) does not fit the image")
    stored = int.from_bytes(image[end:end + 2], "little")
    if crc16(image[RECORD_AT:end]) != stored:
        raise RigError("the record's CRC does not match its bytes")
    if layout != LAYOUT:
        raise RigError(f"the record has layout {layout}, the firmware reads {LAYOUT}")
    v = _CAL.unpack(image[end - _CAL.size:end])
    return {"acc_offset": list(v[0:3]), "gyro_offset": list(v[3:6]),
            "acc_residual": list(v[6:9]), "gyro_residual": list(v[9:12]),
            "acc_matrix": list(v[12:21]), "gyro_matrix": list(v[21:30]),
            "acc_fs_g": v[30], "gyro_fs_dps": v[31], "clock_ppm": v[32]}


def disagreement(record: dict, offsets: dict, scale: dict) -> str | None:
    """What differs between a record's calibration and the calibration a unit's JSON says was
    stored (offsets from RIG_CAL_STATUS, scale from rig.procedures.scale), or None. Floats compare
    as the float32 the firmware keeps."""
    want = {"acc_offset": offsets["acc_offset"], "gyro_offset": offsets["gyro_offset"],
            "acc_residual": scale["acc_residual"], "gyro_residual": offsets["gyro_residual"],
            "acc_matrix": scale["acc_matrix"], "gyro_matrix": scale["gyro_matrix"],
            "clock_ppm": [scale["clock_ppm"]]}
    for name, values in want.items():
        have = np.atleast_1d(np.float32(record[name]))
        if have.shape != np.shape(np.float32(values)) or \
                not np.array_equal(have, np.float32(values)):
            return f"its {name} is {have.tolist()}, the unit's record says {list(values)}"
    return None
