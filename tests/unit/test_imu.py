"""rig.model.imu: determinism, the error statistics against the presets, and the thesis's 13 LSB."""

import hashlib
import math
import tomllib
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig import RigError, paths
from rig.model import imu, motion
from rig.model import mpu6050 as m

G = 9.80665


def welch_psd(x: np.ndarray, fs: float, nperseg: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of each column of x: Hann window, 50 % overlap, mean removed per segment."""
    window = np.hanning(nperseg)
    step = nperseg // 2
    starts = range(0, len(x) - nperseg + 1, step)
    acc = 0.0
    for s in starts:
        seg = x[s:s + nperseg]
        spectrum = np.fft.rfft((seg - seg.mean(axis=0)) * window[:, None], axis=0)
        acc = acc + np.abs(spectrum) ** 2
    psd = acc / len(starts) / (fs * (window**2).sum())
    psd[1:-1] *= 2  # one-sided: fold the negative frequencies in (not DC or Nyquist)
    return np.fft.rfftfreq(nperseg, 1 / fs), psd


def still_profile(seconds: float, **extra) -> motion.Profile:
    return motion.from_dict({"segments": [{"type": "still", "duration": seconds}], **extra})


def only(preset_name: str = "ideal", **accel) -> imu.Preset:
    """The ideal preset with some accel error terms set (SI units)."""
    ideal = imu.load_preset(preset_name)
    return replace(ideal, accel=replace(ideal.accel, **accel))


def test_same_seed_same_bytes_different_seed_different_bytes():
    profile = motion.load("tilt")
    a = imu.Sensor("typical", seed=7).run(profile)[1].stimulus().tobytes()
    b = imu.Sensor("typical", seed=7).run(profile)[1].stimulus().tobytes()
    c = imu.Sensor("typical", seed=8).run(profile)[1].stimulus().tobytes()
    assert a == b and a != c


@pytest.mark.parametrize("preset", [
    "worst",
    # a short tau: the bias instability's closed-form blocks (1000 samples here) end inside
    # chunks, and the chunks cross them
    replace(imu.load_preset("worst"), gyro=replace(imu.load_preset("worst").gyro,
                                                   instability_tau=0.05)),
])
def test_chunked_stream_equals_one_run_bit_for_bit(preset):
    profile = motion.load("rail")
    truth, whole = imu.Sensor(preset, seed=3).run(profile)
    pieces = list(imu.Sensor(preset, seed=3).stream(profile, chunk=337))
    joined = np.concatenate([inputs.stimulus() for _, inputs in pieces])
    assert joined.tobytes() == whole.stimulus().tobytes()
    assert np.concatenate([t.t for t, _ in pieces]).tobytes() == truth.t.tobytes()


def test_output_is_pinned_for_seed_1():
    # The same numbers on every machine: libm-free noise paths and no BLAS. If the model is
    # changed on purpose, update the digest (and say so in the commit).
    _, inputs = imu.Sensor("typical", seed=1).run(motion.load("tilt"))
    digest = hashlib.sha256(inputs.stimulus()[:4000].tobytes()).hexdigest()
    assert digest == GOLDEN_TYPICAL_SEED_1_TILT


GOLDEN_TYPICAL_SEED_1_TILT = "bc3173f11d964e213391b1f7f99498e71c7a1fb14ebf0ec3017e376c808feb47"


def test_apply_refuses_chunks_out_of_order():
    truth = motion.load("still").truth(1000)
    sensor = imu.Sensor("typical", seed=1)
    sensor.apply(motion.load("still").evaluate(truth.t[:10], truth.index[:10]))
    with pytest.raises(RigError, match="expected 10"):
        sensor.apply(motion.load("still").evaluate(truth.t[20:30], truth.index[20:30]))


def test_ideal_sensor_is_truth_and_the_factory_trim_cancels_in_the_chip():
    profile = motion.load("tilt")
    sensor = imu.Sensor("ideal", seed=5)
    truth, inputs = sensor.run(profile)
    trim = np.array([m.accel_offset_g(v) for v in sensor.chip.accel_factory_offsets]) * G
    np.testing.assert_allclose(inputs.accel + trim, truth.specific_force, atol=1e-12)
    assert (inputs.gyro == truth.rate).all()
    assert (truth.t == np.arange(len(truth)) / 1000).all()  # ideal clock: the nominal grid
    raw = m.raw_counts(inputs, m.ChipSettings(accel_offsets=sensor.chip.accel_factory_offsets))
    assert raw.accel[0].tolist() == [0, 0, 16384]
    assert raw.accel[-1].tolist() == [-16384, 0, 0]


def test_factory_offsets_are_nonzero_and_differ_per_chip():
    offsets = [imu.Sensor("typical", seed=s).chip.accel_factory_offsets for s in range(40)]
    flat = np.abs(np.array(offsets))
    assert flat.min() >= imu.FACTORY_OFFSET_MIN and flat.max() <= imu.FACTORY_OFFSET_MAX
    assert len(set(offsets)) == 40
    assert (np.array(offsets) < 0).any() and (np.array(offsets) > 0).any()


def test_bias_and_constant_draws_respect_the_tolerances():
    typical = imu.load_preset("typical")
    tol = np.array(typical.accel.bias)
    biases = np.array([imu.Sensor("typical", seed=s).chip.accel.bias for s in range(400)])
    assert (np.abs(biases) <= tol).all()
    # normal with sigma = tolerance / 3 (clipping at 3 sigma takes ~1.5 % off the spread)
    np.testing.assert_allclose(biases.std(axis=0), tol / 3 * 0.986, rtol=0.12)
    worst = [imu.Sensor("worst", seed=s).chip for s in range(20)]
    for chip in worst:
        assert (np.abs(chip.accel.bias) == tol).all()
        assert (np.abs(chip.gyro.scale) == 0.03).all()
        off_diagonal = np.abs(chip.accel.cross[~np.eye(3, dtype=bool)])
        assert (off_diagonal == 0.02).all() and (np.diag(chip.accel.cross) == 0).all()
        assert abs(chip.clock_ppm) == 10000
    assert len({tuple(np.sign(c.accel.bias)) for c in worst}) > 1


def test_noise_density_of_a_still_run_matches_the_preset():
    sensor = imu.Sensor("typical", seed=11)
    _, inputs = sensor.run(still_profile(60.0))
    for data, density in ((inputs.accel, sensor.preset.accel.noise_density),
                          (inputs.gyro, sensor.preset.gyro.noise_density)):
        freq, psd = welch_psd(data, 1000.0)
        band = (freq >= 5) & (freq <= 450)  # above the bias instability's corner
        measured = np.sqrt(psd[band].mean(axis=0))
        np.testing.assert_allclose(measured, density, rtol=0.10)
    assert sensor.preset.accel.noise_density == pytest.approx(400e-6 * G)
    assert sensor.preset.gyro.noise_density == pytest.approx(math.radians(0.005))


def test_gauss_markov_has_the_configured_tau_and_sigma():
    sigma, tau = 1e-3 * G, 0.05
    sensor = imu.Sensor(only(instability=sigma, instability_tau=tau), seed=2)
    truth, inputs = sensor.run(still_profile(100.0))
    trim = np.array([m.accel_offset_g(v) for v in sensor.chip.accel_factory_offsets]) * G
    b = inputs.accel + trim - truth.specific_force
    # AR(1) fit: b_k = phi b_(k-1) + e, phi = exp(-dt / tau)
    phi = (b[1:] * b[:-1]).sum(axis=0) / (b[:-1] ** 2).sum(axis=0)
    np.testing.assert_allclose(-1e-3 / np.log(phi), tau, rtol=0.15)
    np.testing.assert_allclose(b.std(axis=0), sigma, rtol=0.10)


def test_temperature_moves_bias_by_the_drawn_coefficient():
    tempco = (1e-3 * G, 2e-3 * G, 0.5e-3 * G)  # per °C
    preset = replace(only(bias_tempco=tempco), draw="limit")
    warming = motion.from_dict({"temperature": 25.0, "segments": [
        {"type": "still", "duration": 1.0, "temperature": 45.0}]})
    sensor = imu.Sensor(preset, seed=4)
    truth, inputs = sensor.run(warming)
    drawn = sensor.chip.accel.bias_tempco
    assert (np.abs(drawn) == tempco).all()  # "limit": at the tolerance
    slope = (inputs.accel[-1] - inputs.accel[0]) / (truth.temperature[-1] - truth.temperature[0])
    np.testing.assert_allclose(slope, drawn, rtol=1e-9)


def test_six_positions_recover_the_drawn_scale_and_cross_axis_matrix():
    profile = motion.load("six-position")
    sensor = imu.Sensor("typical", seed=9)
    truth, inputs = sensor.run(profile)
    rows, targets = [], []
    for i, seg in enumerate(profile.segments):
        if seg.kind == "still":
            sel = (truth.segment == i) & (truth.t > truth.t[truth.segment == i][0] + 0.5)
            rows.append(np.append(truth.specific_force[sel].mean(axis=0), 1.0))
            targets.append(inputs.accel[sel].mean(axis=0))
    solution, *_ = np.linalg.lstsq(np.array(rows), np.array(targets), rcond=None)
    matrix = solution[:3].T
    chip = sensor.chip.accel
    expected = np.eye(3) + np.diag(chip.scale) + chip.cross
    # the nonlinearity term (x|x|, at most 0.5 % of 2 g) looks like up to 0.25 % of scale
    np.testing.assert_allclose(matrix, expected, atol=3e-3)
    assert np.abs(np.diag(matrix) - 1).max() > 3e-3  # a real scale error was there to find


def test_clock_error_and_jitter_set_the_sample_instants():
    sensor = imu.Sensor("worst", seed=6)
    profile = motion.load("rail")
    truth, _ = sensor.run(profile)
    eps = sensor.chip.clock_ppm * 1e-6
    assert len(truth) == math.ceil(10.5 * 1000 * (1 + eps) - 1e-9)
    jitter = truth.t - truth.index / sensor.sample_rate
    assert jitter.std() == pytest.approx(5e-6, rel=0.05)
    assert abs(jitter.mean()) < 1e-7
    # a fast chip clock (ppm > 0) takes the 1.2 m push over more samples
    moving = np.flatnonzero(truth.vel[:, 0] > 0)
    assert len(moving) == pytest.approx(2500 * (1 + eps), abs=2)


def test_thesis_still_sensor_at_8g_dlpf_3_has_about_13_lsb_of_noise():
    sensor = imu.Sensor("typical", seed=1)
    _, inputs = sensor.run(still_profile(30.0))
    chip = m.ChipSettings(afs_sel=2, dlpf_cfg=3, accel_offsets=sensor.chip.accel_factory_offsets)
    raw = m.raw_counts(inputs, chip)
    sigma = raw.accel[100:].astype(float).std(axis=0)
    # the DLPF's white-noise gain: two first-order sections of pole a = 1 - k give
    # sum h² = k⁴ (1 + a²) / (1 - a²)³
    k = m.dlpf_coefficient(3)
    a = 1 - k
    gain = k**4 * (1 + a * a) / (1 - a * a) ** 3
    predicted = 400e-6 * math.sqrt(500 * gain) * 4096  # counts
    np.testing.assert_allclose(sigma, predicted, rtol=0.05)
    np.testing.assert_allclose(sigma, 13.0, rtol=0.10)  # the thesis's §3.3.1


def test_gyro_rms_noise_at_dlpf_2_is_near_the_datasheet_figure():
    # PS-MPU-6000A: "total RMS noise, DLPFCFG = 2 (100 Hz): 0.05 °/s". The model's two-pole
    # DLPF passes a little more than a 100 Hz brick wall would: 0.056 °/s.
    sensor = imu.Sensor("typical", seed=2)
    _, inputs = sensor.run(still_profile(20.0))
    raw = m.raw_counts(inputs, m.ChipSettings(dlpf_cfg=2))
    sigma_dps = raw.gyro[100:].astype(float).std(axis=0) / 131.0
    np.testing.assert_allclose(sigma_dps, 0.05, rtol=0.15)


@pytest.mark.parametrize("change, pieces", [
    (lambda d: d.update(draw="uniform"), ["draw"]),
    (lambda d: d["accel"].update(wobble=1.0), ["[accel]", "wobble"]),
    (lambda d: d["gyro"].update(bias_dps=[1.0, 2.0]), ["[gyro]", "bias_dps"]),
    (lambda d: d["gyro"].update(instability_tau_s=0), ["instability_tau_s", "above 0"]),
    (lambda d: d["accel"].update(scale=3.0), ["[accel]", "scale", "0.5"]),
    (lambda d: d["accel"].update(scale=-0.1), ["[accel]", "scale"]),
    (lambda d: d.pop("clock"), ["[clock]"]),
])
def test_bad_presets_name_file_and_field(tmp_path, change, pieces):
    data = tomllib.loads((paths.IMU_PRESETS / "typical.toml").read_text())
    change(data)
    with pytest.raises(RigError) as err:
        imu.preset_from_dict(data, source="mine.toml")
    for piece in ["mine.toml", *pieces]:
        assert piece in str(err.value)


_leaves = (st.none() | st.booleans() | st.floats() | st.floats(0, 1e6) | st.integers(-5, 5)
           | st.text(max_size=3) | st.lists(st.floats(0, 1e4), max_size=4))


@st.composite
def mangled_preset(draw):
    """typical.toml with some keys dropped, replaced or added, at any level."""
    data = tomllib.loads((paths.IMU_PRESETS / "typical.toml").read_text())
    for table in [data, data["accel"], data["gyro"], data["clock"]]:
        for key in list(table):
            action = draw(st.sampled_from(["keep"] * 6 + ["drop", "replace"]))
            if action == "drop":
                del table[key]
            elif action == "replace":
                table[key] = draw(_leaves)
        if draw(st.booleans()) and draw(st.booleans()):
            table[draw(st.text(max_size=4))] = draw(_leaves)
    return data


@settings(max_examples=200, deadline=None)
@given(mangled_preset() | _leaves)
def test_preset_fuzz_raises_only_rig_errors(data):
    try:
        preset = imu.preset_from_dict(data, source="fuzz.toml")
    except RigError as err:
        assert "fuzz.toml" in str(err)
        return
    truth = motion.load("still").evaluate(np.arange(10) / 1000, np.arange(10))
    assert np.isfinite(imu.Sensor(preset, seed=0).apply(truth).stimulus()).all()


def test_unknown_preset_and_bad_seed_are_rig_errors():
    with pytest.raises(RigError, match="ideal, typical, worst"):
        imu.Sensor("typcal")
    with pytest.raises(RigError, match="seed"):
        imu.Sensor("typical", seed=-1)
