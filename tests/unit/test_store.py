"""The host's reader of the firmware's EEPROM record (rig.model.calibration_record,
firmware/store.c)."""

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import RigError
from rig.model import calibration_record

CAL = dict(acc_offset=[2200, 899, -2998], gyro_offset=[-85, -373, 21],
           acc_residual=[1.5, -2.25, 3.0], gyro_residual=[-0.25, 0.5, 0.125],
           acc_matrix=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], gyro_matrix=[0.5] * 9,
           acc_fs_g=2, gyro_fs_dps=250, clock_ppm=-4205.5)
PARAMS = 26


def image(cal=CAL, layout=calibration_record.LAYOUT) -> bytes:
    """An EEPROM image as firmware/store.c writes it (boot count first, record at 16)."""
    body = struct.pack(f"<{PARAMS}f", *range(PARAMS)) + struct.pack(
        "<3h3h3f3f9f9fBHf", *cal["acc_offset"], *cal["gyro_offset"], *cal["acc_residual"],
        *cal["gyro_residual"], *cal["acc_matrix"], *cal["gyro_matrix"], cal["acc_fs_g"],
        cal["gyro_fs_dps"], cal["clock_ppm"])
    record = b"RG" + struct.pack("<BHH", layout, 0x1234, len(body)) + body
    out = b"\x05\x00" + b"\xff" * 14 + record + struct.pack("<H", calibration_record.crc16(record))
    return out + b"\xff" * (1024 - len(out))


def test_the_crc_is_avr_libcs_crc16():
    # _crc16_update is CRC-16/MODBUS without the final swap: its check value over "123456789"
    assert calibration_record.crc16(b"123456789") == 0x4B37


def test_a_record_reads_back_as_written(tmp_path):
    path = tmp_path / "e.bin"
    path.write_bytes(image())
    assert calibration_record.calibration(path) == CAL


@given(st.integers(min_value=16, max_value=16 + 7 + PARAMS * 4 + 115 + 2 - 1),
       st.integers(min_value=0, max_value=7))
def test_any_bit_flipped_in_the_record_is_refused(tmp_path_factory, at, bit):
    damaged = bytearray(image())
    damaged[at] ^= 1 << bit
    path = tmp_path_factory.mktemp("flip") / "e.bin"
    path.write_bytes(bytes(damaged))
    with pytest.raises(RigError):
        calibration_record.calibration(path)


@pytest.mark.parametrize("content, says", [
    (b"", "no calibration record"),
    (b"\xff" * 1024, "no calibration record"),
    (image()[:100], "does not fit the image"),
    (image(layout=1), "the record has layout 1"),
])
def test_an_image_the_firmware_would_not_load_says_why(tmp_path, content, says):
    path = tmp_path / "e.bin"
    path.write_bytes(content)
    with pytest.raises(RigError, match=says):
        calibration_record.calibration(path)


def test_a_disagreement_names_the_value():
    offsets = {k: CAL[k] for k in ("acc_offset", "gyro_offset", "gyro_residual")}
    scale = {k: CAL[k] for k in ("acc_residual", "acc_matrix", "gyro_matrix", "clock_ppm")}
    assert calibration_record.disagreement(CAL, offsets, scale) is None
    scale["acc_matrix"] = [1.0001] + CAL["acc_matrix"][1:]
    assert calibration_record.disagreement(CAL, offsets, scale).startswith(
        "its acc_matrix is [1.0,")
