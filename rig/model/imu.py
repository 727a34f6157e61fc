"""The MPU6050's analog errors: from truth to the physical inputs of the emulated chip.

A Sensor is one chip: a preset (fixtures/imu/*.toml) says how large its errors may be, the seed
draws this chip's constants and every noise sample (numpy PCG64, one stream per source, so the
output is the same bit for bit for the same seed, in one piece or in chunks). Its output,
SensorInputs, is what rig.model.mpu6050's quantiser (and the emulated chip) turns into counts.

Per axis, with x the true input in sensor axes (specific force m/s² or rate rad/s) and
dT = T - 25 °C:

    y_i = (1 + s_i + sT_i dT) x_i + sum_j!=i C_ij x_j + n_i x_i |x_i| / R
          + b_i + bT_i dT + gm_i(t) + w_i(t)

- s, C: scale-factor and cross-axis errors; n: nonlinearity, the deviation at the reference
  input R (accel 2 g, gyro 250 °/s: the ranges the datasheet specifies it at); sT, bT:
  temperature coefficients of scale and bias; b: constant bias (the datasheet's zero offset).
- gm: Gauss-Markov bias instability, first order, stationary standard deviation sigma and
  correlation time tau, starting from its stationary distribution.
- w: white noise at 1 kHz with variance density^2 x 500 Hz, so its one-sided density over the
  0..500 Hz band is the datasheet's; the chip's DLPF then shapes it.
- Factory trim: a real chip's accel offset registers reset to per-chip factory values that
  cancel most of the die's raw offset, and the chip *adds* them to the output. The model draws
  those register values (ChipParams.accel_factory_offsets, for the harness's --accel-factory)
  and subtracts their effect from the accel input, so a fresh chip's counts carry only the
  zero offset b; firmware that rewrites the registers shifts the output as a real chip does.

Per-chip constants are drawn from their tolerances by the preset's `draw`: "zero", "normal"
(sigma = tolerance / 3, clipped at the tolerance) or "limit" (at the tolerance, random sign).

Sample clock: the chip's sample k is taken at physical time k / (1000 (1 + ppm 1e-6)) + j_k,
with j_k white jitter. In emulation sample k is also the AVR's millisecond k (lockstep), so a
fast chip clock (ppm > 0) packs more samples into the same motion, exactly what firmware that
trusts a nominal 1 kHz sees on a real unit (the tilt table's calibration measures the clock:
rig.procedures.scale). Sensor.stream() evaluates truth at those instants.
"""

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig import SEED_MAX, RigError, paths
from rig.model.motion import Profile, Truth
from rig.model.mpu6050 import GRAVITY, INTERNAL_RATE_HZ, accel_offset_g
from rig.paths import no_unknown_keys

REFERENCE_TEMPERATURE_C = 25.0
DRAWS = ("zero", "normal", "limit")
# Factory accel offset register values seen on real chips: a few hundred to a few thousand.
FACTORY_OFFSET_MIN, FACTORY_OFFSET_MAX = 200, 3000

_DPS = math.pi / 180.0
_MG = 1e-3 * GRAVITY
# Preset keys per sensor and their unit -> SI factor.
_SENSOR_KEYS = {
    "accel": {"noise_ug_rthz": 1e-6 * GRAVITY, "bias_mg": _MG, "bias_tempco_mg_per_c": _MG,
              "instability_mg": _MG},
    "gyro": {"noise_dps_rthz": _DPS, "bias_dps": _DPS, "bias_tempco_dps_per_c": _DPS,
             "instability_dps": _DPS},
}
_SHARED_KEYS = ("scale", "scale_tempco_per_c", "cross_axis", "nonlinearity",
                "instability_tau_s")
_NONLINEARITY_REFERENCE = {"accel": 2 * GRAVITY, "gyro": 250 * _DPS}


@dataclass(frozen=True)
class SensorErrors:
    """One sensor's error sizes, SI units (m/s² or rad/s). Tolerances unless said otherwise."""

    noise_density: float  # white noise, per √Hz (a process value, not drawn)
    bias: tuple[float, float, float]
    bias_tempco: tuple[float, float, float]  # per °C
    scale: float  # fraction
    scale_tempco: float  # fraction per °C
    cross_axis: float  # fraction, each off-diagonal term
    nonlinearity: float  # fraction of the reference input
    instability: float  # Gauss-Markov sigma (a process value, not drawn)
    instability_tau: float  # s


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    draw: str
    accel: SensorErrors
    gyro: SensorErrors
    clock_ppm: float  # sample-clock frequency tolerance
    jitter: float  # s rms, white, per sample instant (a process value)


@dataclass(frozen=True)
class DrawnErrors:
    """One chip's constants for one sensor, SI units. cross: (3, 3), zero diagonal."""

    bias: np.ndarray
    bias_tempco: np.ndarray
    scale: np.ndarray
    scale_tempco: np.ndarray
    cross: np.ndarray
    nonlinearity: np.ndarray


@dataclass(frozen=True)
class ChipParams:
    """What one seed makes of a chip: the emulator needs accel_factory_offsets."""

    accel_factory_offsets: tuple[int, int, int]  # XA/YA/ZA_OFFS reset values (int16)
    accel: DrawnErrors
    gyro: DrawnErrors
    clock_ppm: float


@dataclass
class _GaussMarkovBlock:
    """Where the bias-instability recursion stands inside its current closed-form block."""

    start: np.ndarray  # b at the sample before the block
    sum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    decay: float = 1.0  # phi^filled
    growth: float = 1.0  # phi^-filled
    filled: int = 0


@dataclass
class SensorInputs:
    """The chip's physical inputs per internal 1 kHz sample, sensor axes.

    index: (N,) sample number. accel: (N, 3) specific force m/s². gyro: (N, 3) rad/s.
    accel already carries minus the factory trim: quantise it with the chip's factory offset
    registers (ChipParams.accel_factory_offsets) set, or the counts are off by up to 1.5 g.
    temperature: (N,) °C.
    """

    index: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    temperature: np.ndarray

    def __len__(self):
        return len(self.index)

    def stimulus(self) -> np.ndarray:
        """(N, 7) float64 rows ax ay az wx wy wz T: the harness's `S` record order."""
        return np.column_stack([self.accel, self.gyro, self.temperature])


# ---- presets ------------------------------------------------------------------------------

def load_preset(name_or_path: str | Path) -> Preset:
    """A built-in preset by name (fixtures/imu/NAME.toml) or a TOML file by path."""
    data, path = paths.load_fixture(name_or_path, paths.IMU_PRESETS, "IMU preset")
    return preset_from_dict(data, source=str(path), name=path.stem)


def preset_from_dict(data: dict, source: str = "<preset>", name: str = "preset") -> Preset:
    """Validate a parsed preset; every problem is a RigError naming source, table and key."""
    if not isinstance(data, dict):
        raise RigError(f"{source}: a preset is a table of keys, got {type(data).__name__}")
    allowed = {"name", "description", "draw", "accel", "gyro", "clock"}
    no_unknown_keys(data, allowed, source)
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            raise RigError(f"{source}: `{key}` must be a string")
    draw = data.get("draw")
    if not isinstance(draw, str) or draw not in DRAWS:
        raise RigError(f"{source}: `draw` = {draw!r}; use one of {', '.join(DRAWS)}")
    sensors = {}
    for sensor, unit_keys in _SENSOR_KEYS.items():
        table = data.get(sensor)
        where = f"{source}: [{sensor}]"
        if not isinstance(table, dict):
            raise RigError(f"{source}: missing table [{sensor}]")
        no_unknown_keys(table, set(unit_keys) | set(_SHARED_KEYS), where)
        (noise_key, noise_si), (bias_key, bias_si), (tc_key, tc_si), (gm_key, gm_si) = \
            unit_keys.items()
        sensors[sensor] = SensorErrors(
            noise_density=_value(table, noise_key, where) * noise_si,
            bias=tuple(v * bias_si for v in _triple(table, bias_key, where)),
            bias_tempco=tuple(v * tc_si for v in _triple(table, tc_key, where)),
            scale=_value(table, "scale", where),
            scale_tempco=_value(table, "scale_tempco_per_c", where),
            cross_axis=_value(table, "cross_axis", where),
            nonlinearity=_value(table, "nonlinearity", where),
            instability=_value(table, gm_key, where) * gm_si,
            instability_tau=_value(table, "instability_tau_s", where, positive=True),
        )
    clock = data.get("clock")
    if not isinstance(clock, dict):
        raise RigError(f"{source}: missing table [clock] (ppm, jitter_us)")
    no_unknown_keys(clock, {"ppm", "jitter_us"}, f"{source}: [clock]")
    return Preset(name=data.get("name", name), description=data.get("description", ""),
                  draw=draw, accel=sensors["accel"], gyro=sensors["gyro"],
                  clock_ppm=_value(clock, "ppm", f"{source}: [clock]"),
                  jitter=_value(clock, "jitter_us", f"{source}: [clock]") * 1e-6)




# Upper bounds of preset values, in the preset's units: far beyond any real MPU6050, they only
# catch typos (and keep samples in time order: jitter well under the 1 ms period).
_MAXIMA = {
    "noise_ug_rthz": 1e5, "bias_mg": 2000.0, "bias_tempco_mg_per_c": 100.0,
    "instability_mg": 2000.0, "noise_dps_rthz": 10.0, "bias_dps": 500.0,
    "bias_tempco_dps_per_c": 50.0, "instability_dps": 500.0, "scale": 0.5,
    "scale_tempco_per_c": 0.01, "cross_axis": 0.5, "nonlinearity": 0.5,
    "instability_tau_s": 1e6, "ppm": 1e5, "jitter_us": 100.0,
}


def _value(table: dict, key: str, where: str, positive: bool = False) -> float:
    value = table.get(key)
    high = _MAXIMA[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
            value) or not 0 <= value <= high or (positive and value == 0):
        low = "above 0" if positive else "from 0"
        raise RigError(f"{where}: `{key}` must be a number {low} to {high:g}, got {value!r}")
    return float(value)


def _triple(table: dict, key: str, where: str) -> tuple[float, float, float]:
    value = table.get(key)
    if not isinstance(value, list) or len(value) != 3:
        raise RigError(f"{where}: `{key}` must be a list of three numbers (x, y, z)")
    return tuple(_value({key: v}, key, where) for v in value)


# ---- the sensor ---------------------------------------------------------------------------

class Sensor:
    """One seeded MPU6050: Sensor("typical", seed=1).

    apply() is stateful (noise and bias-instability streams): feed consecutive chunks in
    order, starting at sample 0. stream() and run() also apply the sample-clock error.
    """

    # Child streams of the seed, in a fixed order: adding a source appends, never reorders.
    _STREAMS = ("constants", "factory", "accel_white", "gyro_white", "accel_gm", "gyro_gm",
                "jitter")

    def __init__(self, preset: str | Path | Preset = "typical", seed: int = 0):
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
            raise RigError(f"seed {seed!r} must be an integer from 0 to {SEED_MAX}")
        self.preset = preset if isinstance(preset, Preset) else load_preset(preset)
        self.seed = seed
        children = np.random.SeedSequence(seed).spawn(len(self._STREAMS))
        self._rng = {name: np.random.Generator(np.random.PCG64(child))
                     for name, child in zip(self._STREAMS, children, strict=True)}
        self.chip = self._draw_chip()
        self._next_index = 0
        # bias instability starts from its stationary distribution
        self._gm = {
            sensor: _GaussMarkovBlock(
                start=self._rng[f"{sensor}_gm"].standard_normal(3) * errors.instability)
            for sensor, errors in (("accel", self.preset.accel), ("gyro", self.preset.gyro))
        }

    def _draw(self, tolerance, shape=None) -> np.ndarray:
        rng = self._rng["constants"]
        tol = np.broadcast_to(np.asarray(tolerance, dtype=float), shape or np.shape(tolerance))
        unit = rng.standard_normal(tol.shape)  # drawn whatever the mode: same stream layout
        if self.preset.draw == "zero":
            return np.zeros(tol.shape)
        if self.preset.draw == "limit":
            return np.where(unit < 0, -tol, tol)
        return np.clip(unit * (tol / 3.0), -tol, tol)

    def _draw_errors(self, errors: SensorErrors) -> DrawnErrors:
        cross = self._draw(errors.cross_axis, (3, 3))
        return DrawnErrors(
            bias=self._draw(errors.bias),
            bias_tempco=self._draw(errors.bias_tempco),
            scale=self._draw(errors.scale, (3,)),
            scale_tempco=self._draw(errors.scale_tempco, (3,)),
            cross=cross * (1.0 - np.eye(3)),
            nonlinearity=self._draw(errors.nonlinearity, (3,)),
        )

    def _draw_chip(self) -> ChipParams:
        accel = self._draw_errors(self.preset.accel)
        gyro = self._draw_errors(self.preset.gyro)
        clock_ppm = float(self._draw(self.preset.clock_ppm, (1,))[0])
        factory = self._rng["factory"]
        magnitude = factory.integers(FACTORY_OFFSET_MIN, FACTORY_OFFSET_MAX, size=3,
                                     endpoint=True)
        sign = np.where(factory.integers(0, 2, size=3) == 1, 1, -1)
        return ChipParams(accel_factory_offsets=tuple(int(v) for v in magnitude * sign),
                          accel=accel, gyro=gyro, clock_ppm=clock_ppm)

    @property
    def sample_rate(self) -> float:
        """The chip's true internal sample rate in physical time (nominal 1000 Hz)."""
        return INTERNAL_RATE_HZ * (1.0 + self.chip.clock_ppm * 1e-6)

    def samples(self, profile: Profile) -> int:
        """How many internal samples the chip takes during the profile."""
        return math.ceil(profile.duration * self.sample_rate - 1e-9)

    def apply(self, truth: Truth) -> SensorInputs:
        """Physical chip inputs for the next consecutive chunk of truth (one row per 1 kHz sample).

        The sample-clock error lives in *when* truth is sampled, so it is applied only when
        truth comes from stream() or run(); truth from Profile.truth() gets the nominal grid.
        """
        n = len(truth)
        if n and int(truth.index[0]) != self._next_index:
            raise RigError(f"Sensor.apply got samples from {int(truth.index[0])}, expected "
                           f"{self._next_index}: feed consecutive chunks, or make a new Sensor")
        self._next_index += n
        d_temp = truth.temperature - REFERENCE_TEMPERATURE_C
        accel = self._errors("accel", truth.specific_force, d_temp)
        # the factory trim the chip adds back (see the module docstring)
        trim_g = np.array([accel_offset_g(v) for v in self.chip.accel_factory_offsets])
        accel = accel - trim_g * GRAVITY
        gyro = self._errors("gyro", truth.rate, d_temp)
        return SensorInputs(index=truth.index.copy(), accel=accel, gyro=gyro,
                            temperature=truth.temperature.copy())

    def _errors(self, sensor: str, x: np.ndarray, d_temp: np.ndarray) -> np.ndarray:
        errors: SensorErrors = getattr(self.preset, sensor)
        drawn: DrawnErrors = getattr(self.chip, sensor)
        dt = d_temp[:, None]
        # written out term by term rather than as a matrix product: BLAS kernels differ per
        # CPU (FMA, blocking) and the output must not
        y = x * (1.0 + drawn.scale + drawn.scale_tempco * dt)
        for j in range(3):
            y = y + x[:, j:j + 1] * drawn.cross[:, j]
        y = y + drawn.nonlinearity * x * np.abs(x) / _NONLINEARITY_REFERENCE[sensor]
        y = y + drawn.bias + drawn.bias_tempco * dt
        y = y + self._gauss_markov(sensor, len(x), errors)
        white = self._rng[f"{sensor}_white"].standard_normal((len(x), 3))
        return y + white * (errors.noise_density * math.sqrt(INTERNAL_RATE_HZ / 2))

    def _gauss_markov(self, sensor: str, n: int, errors: SensorErrors) -> np.ndarray:
        """b_k = phi b_(k-1) + sigma sqrt(1 - phi²) e_k, phi = exp(-dt / tau), in closed form.

        Within a block starting at b_0: b_m = phi^m (b_0 + sum_(j<=m) phi^-j drive_j). Blocks
        are short enough (phi^-L <= e^20) to keep phi^-j far from overflow and precision loss,
        and fixed in sample numbers, with the running products and sums carried over, so any
        chunking gives the same bits (cumsum and cumprod are sequential).
        """
        drive = self._rng[f"{sensor}_gm"].standard_normal((n, 3))
        if errors.instability == 0.0:
            return np.zeros((n, 3))
        step = 1.0 / (INTERNAL_RATE_HZ * errors.instability_tau)
        phi = math.exp(-step)
        drive *= errors.instability * math.sqrt(1.0 - phi * phi)
        block = max(1, int(20.0 / step))
        gm = self._gm[sensor]
        out = np.empty((n, 3))
        i = 0
        while i < n:
            take = min(n - i, block - gm.filled)
            decay = np.cumprod(np.concatenate([[gm.decay], np.full(take, phi)]))[1:]
            growth = np.cumprod(np.concatenate([[gm.growth], np.full(take, 1.0 / phi)]))[1:]
            sums = np.cumsum(np.vstack([gm.sum, growth[:, None] * drive[i:i + take]]),
                             axis=0)[1:]
            out[i:i + take] = decay[:, None] * (gm.start + sums)
            gm.decay, gm.growth, gm.sum = decay[-1], growth[-1], sums[-1]
            gm.filled += take
            i += take
            if gm.filled == block:
                self._gm[sensor] = _GaussMarkovBlock(start=out[i - 1])
                gm = self._gm[sensor]
        return out

    def stream(self, profile: Profile, chunk: int = 1000) -> Iterator[tuple[Truth, SensorInputs]]:
        """(truth, inputs) per chunk of the chip's samples over the whole profile.

        Truth is evaluated at the chip's physical sample instants (clock error and jitter), so
        truth.t is physical time and truth.index the chip's sample number.
        """
        if chunk < 1:
            raise RigError(f"chunk size {chunk} must be at least 1 sample")
        if self._next_index:
            raise RigError("this Sensor has already produced samples; make a new Sensor "
                           "(same preset and seed) to replay a profile")
        jitter = self._rng["jitter"]
        n = self.samples(profile)
        for start in range(0, n, chunk):
            k = np.arange(start, min(start + chunk, n), dtype=np.int64)
            # k / rate, as Profile.truth does: an exact clock gives exactly the nominal grid
            t = k / self.sample_rate + jitter.standard_normal(len(k)) * self.preset.jitter
            truth = profile.evaluate(t, k)
            yield truth, self.apply(truth)

    def run(self, profile: Profile) -> tuple[Truth, SensorInputs]:
        """The whole profile at once: the same numbers as stream() gives in chunks."""
        (whole,) = self.stream(profile, chunk=self.samples(profile))
        return whole
