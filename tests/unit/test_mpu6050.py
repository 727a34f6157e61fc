"""rig.model.mpu6050: the quantiser against the docs/interfaces.md spec, and the register
helpers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig import RigError
from rig.model import mpu6050 as m

G = 9.80665


def spec_quantise(accel, gyro, temp, s: m.ChipSettings):
    """docs/interfaces.md's digital model, one sample at a time, read straight off the text."""
    f = (260, 184, 94, 44, 21, 10, 5, 260)[s.dlpf_cfg]
    k = 1 - math.exp(-2 * math.pi * 1.554 * f / 1000)
    s_a = 16384 >> s.afs_sel
    s_g = (131, 65.5, 32.8, 16.4)[s.fs_sel]

    def int16(v):
        v &= 0xFFFF
        return v - 0x10000 if v >= 0x8000 else v

    def round_sat(x):
        return max(-32768, min(32767, math.floor(x + 0.5)))

    off_a = [int16(v & 0xFFFE) * s_a / 2048.0 for v in s.accel_offsets]
    off_g = [int16(v) * s_g / 32.8 for v in s.gyro_offsets]
    y1 = y2 = None
    rows = []
    for i, (a, w, t) in enumerate(zip(accel, gyro, temp, strict=True)):
        x = [float(v) for v in (*a, *w)]
        if y1 is None:
            y1, y2 = list(x), list(x)
        for c in range(6):
            y1[c] += k * (x[c] - y1[c])
            y2[c] += k * (y1[c] - y2[c])
        if i % (1 + s.smplrt_div) == 0:
            rows.append((i,
                         *(round_sat(y2[c] / 9.80665 * s_a + off_a[c]) for c in range(3)),
                         *(round_sat(y2[3 + c] * (180 / math.pi) * s_g + off_g[c])
                           for c in range(3)),
                         round_sat((t - 36.53) * 340)))
    return rows


def as_rows(raw: m.RawSamples):
    return [(int(i), *map(int, a), *map(int, g), int(t))
            for i, a, g, t in zip(raw.index, raw.accel, raw.gyro, raw.temp, strict=True)]


chip_settings = st.builds(
    m.ChipSettings,
    afs_sel=st.integers(0, 3), fs_sel=st.integers(0, 3), dlpf_cfg=st.integers(0, 7),
    smplrt_div=st.integers(0, 7),
    accel_offsets=st.tuples(*[st.integers(-32768, 65535)] * 3),
    gyro_offsets=st.tuples(*[st.integers(-32768, 65535)] * 3),
)
# Beyond every range: ±40 g, ±3400 °/s, and temperatures past TEMP_OUT's int16 limits.
run_lengths = st.integers(1, 40)


@st.composite
def stimulus(draw):
    n = draw(run_lengths)
    accel = draw(st.lists(st.tuples(*[st.floats(-400, 400)] * 3), min_size=n, max_size=n))
    gyro = draw(st.lists(st.tuples(*[st.floats(-60, 60)] * 3), min_size=n, max_size=n))
    temp = draw(st.lists(st.floats(-150, 150), min_size=n, max_size=n))
    return np.array(accel), np.array(gyro), np.array(temp)


@settings(max_examples=300, deadline=None)
@given(chip_settings, stimulus())
def test_quantiser_matches_the_spec_bit_for_bit(chip, stim):
    assert as_rows(m.quantise(*stim, chip)) == spec_quantise(*stim, chip)


@settings(max_examples=100, deadline=None)
@given(chip_settings, stimulus(), st.integers(1, 39))
def test_chunked_quantisation_equals_one_shot(chip, stim, cut):
    q = m.Quantiser(chip)
    first = q.push(*(x[:cut] for x in stim))
    second = q.push(*(x[cut:] for x in stim))
    assert as_rows(first) + as_rows(second) == as_rows(m.quantise(*stim, chip))


@pytest.mark.parametrize("afs_sel", range(4))
@pytest.mark.parametrize("fs_sel", range(4))
def test_full_scale_and_saturation(afs_sel, fs_sel):
    chip = m.ChipSettings(afs_sel=afs_sel, fs_sel=fs_sel)
    range_g, range_dps = m.ACCEL_RANGE_G[afs_sel], m.GYRO_RANGE_DPS[fs_sel]
    half = np.array([[0.5 * range_g * G, -0.5 * range_g * G, 0.0]])
    rate = np.radians([[0.5 * range_dps, -0.5 * range_dps, 0.0]])
    raw = m.quantise(half, rate, [25.0], chip)
    # half of full scale is half of the int16 span, whatever the range
    assert np.all(np.abs(raw.accel[0, :2] - [16384, -16384]) <= 1)
    half_gyro = round(0.5 * range_dps * m.GYRO_LSB_PER_DPS[fs_sel])  # 16375 or 16400
    assert np.all(np.abs(raw.gyro[0, :2] - [half_gyro, -half_gyro]) <= 1)
    raw = m.quantise(half * 3, rate * 3, [200.0], chip)
    assert raw.accel[0].tolist() == [32767, -32768, 0]
    assert raw.gyro[0].tolist() == [32767, -32768, 0]
    assert raw.temp[0] == 32767
    assert raw.accel.dtype == np.int16


def _input_for(counts_target, to_counts):
    """An input x whose count value to_counts(x) is exactly counts_target (a .5 value)."""
    x = counts_target / to_counts(1.0)
    for _ in range(200):
        got = to_counts(x)
        if got == counts_target:
            return x
        x = np.nextafter(x, np.inf if got < counts_target else -np.inf)
    raise AssertionError("no exact input found")


@pytest.mark.parametrize("half, expected", [(2.5, 3), (-2.5, -2), (0.5, 1), (-0.5, 0)])
def test_rounding_is_floor_of_x_plus_half(half, expected):
    # round half up (towards +inf), not half away from zero nor half to even
    chip = m.ChipSettings(afs_sel=3)
    a = _input_for(half, lambda x: x / 9.80665 * 2048)
    raw = m.quantise([[a, a, a]], [[0.0, 0.0, 0.0]], [36.53], chip)
    assert raw.accel[0].tolist() == [expected] * 3


def test_accel_offsets_count_in_16g_units_and_ignore_bit_0():
    still = np.zeros((1, 3))
    for afs_sel, counts_per_offset_lsb in ((0, 8), (1, 4), (2, 2), (3, 1)):
        chip = m.ChipSettings(afs_sel=afs_sel, accel_offsets=(100, 101, -100))
        assert m.quantise(still, still, [25.0], chip).accel[0].tolist() == [
            100 * counts_per_offset_lsb, 100 * counts_per_offset_lsb,
            -100 * counts_per_offset_lsb]
    # unsigned register image of -1201 (0xFB4F): bit 0 dropped -> -1202
    chip = m.ChipSettings(afs_sel=3, accel_offsets=(0xFB4F, 0, 0))
    assert m.quantise(still, still, [25.0], chip).accel[0, 0] == -1202
    assert m.accel_offset_g(0xFB4F) == -1202 / 2048


def test_gyro_offsets_count_in_1000dps_units():
    still = np.zeros((1, 3))
    chip = m.ChipSettings(fs_sel=0, gyro_offsets=(1, -25, 250))
    # one offset LSB is 131 / 32.8 ≈ 4 counts at ±250 °/s
    assert m.quantise(still, still, [25.0], chip).gyro[0].tolist() == [4, -100, 998]
    chip = m.ChipSettings(fs_sel=2, gyro_offsets=(1, -25, 250))
    assert m.quantise(still, still, [25.0], chip).gyro[0].tolist() == [1, -25, 250]


@pytest.mark.parametrize("dlpf_cfg", [2, 3, 4, 5, 6])
def test_dlpf_attenuates_3db_at_the_datasheet_bandwidth(dlpf_cfg):
    # Not for 260 and 184 Hz: so close to the 500 Hz Nyquist limit the model's 1 kHz poles give
    # only -1.6 dB at 260 Hz, a property of the interfaces.md model.
    f = m.DLPF_TABLE[dlpf_cfg][0]
    t = np.arange(4000) / 1000.0
    sine = 2.0 * np.sin(2 * np.pi * f * t)  # 2 m/s², ±16 g range: no saturation
    ax = np.column_stack([sine, np.zeros_like(t), np.zeros_like(t)])
    raw = m.quantise(ax, np.zeros_like(ax), np.full(len(t), 25.0), m.ChipSettings(
        afs_sel=3, dlpf_cfg=dlpf_cfg))
    settled = raw.accel[2000:, 0] / 2048 * G
    gain = settled.std() * math.sqrt(2) / 2.0
    assert gain == pytest.approx(1 / math.sqrt(2), rel=0.03)


def test_dlpf_starts_at_the_first_input():
    chip = m.ChipSettings(afs_sel=3, dlpf_cfg=6)  # 5 Hz: slow enough to show any start-up
    accel = np.tile([G, -G, 2 * G], (50, 1))
    raw = m.quantise(accel, np.zeros((50, 3)), np.full(50, 25.0), chip)
    assert (raw.accel == [2048, -2048, 4096]).all()


def test_sample_rate_divider_latches_every_1_plus_div_samples():
    n = 1000
    chip = m.ChipSettings(smplrt_div=9)
    raw = m.quantise(np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, 25.0), chip)
    assert len(raw) == 100
    assert raw.index.tolist() == list(range(0, n, 10))


def test_temperature_counts_follow_the_datasheet_formula():
    temps = np.array([-40.0, 0.0, 25.0, 36.53, 85.0])
    raw = m.quantise(np.zeros((5, 3)), np.zeros((5, 3)), temps)
    assert raw.temp.tolist() == [-26020, -12420, -3920, 0, 16480]
    assert np.all(np.abs(m.temperature_c(raw.temp) - temps) <= 0.5 / 340 + 1e-12)


def test_settings_from_a_register_image():
    regs = {m.ACCEL_CONFIG: 2 << 3, m.GYRO_CONFIG: 3 << 3, m.CONFIG: 0x03, m.SMPLRT_DIV: 4,
            m.XA_OFFS_H: 0xFB, m.XA_OFFS_L: 0x4F, m.ZA_OFFS_H: 0x05, m.ZA_OFFS_L: 0xDC,
            m.YG_OFFS_USRH: 0xFF, m.YG_OFFS_USRL: 0xFE}
    chip = m.ChipSettings.from_registers(regs)
    assert (chip.afs_sel, chip.fs_sel, chip.dlpf_cfg, chip.smplrt_div) == (2, 3, 3, 4)
    assert chip.accel_offsets == (-1201, 0, 1500)
    assert chip.gyro_offsets == (0, -2, 0)


@pytest.mark.parametrize("kwargs", [
    {"afs_sel": 4}, {"fs_sel": -1}, {"dlpf_cfg": 8}, {"smplrt_div": 256},
    {"accel_offsets": (0, 0)}, {"gyro_offsets": (0, 0, 70000)}, {"afs_sel": True},
])
def test_bad_settings_name_the_setting(kwargs):
    with pytest.raises(RigError, match=next(iter(kwargs))):
        m.ChipSettings(**kwargs)


def test_mismatched_input_lengths_are_a_rig_error():
    with pytest.raises(RigError, match="differ in length"):
        m.quantise(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3))
