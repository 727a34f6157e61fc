"""The MPU6050 as the host knows it: registers, scales, the DLPF table and the quantiser.

This is the one Python place that knows the chip. The quantiser follows docs/interfaces.md
("MPU6050 digital model") step by step, in IEEE double and in the same operation order as the
emulated chip in rig/sim/harness/mpu6050.c, so that both give identical counts for shared test
vectors. Sources: InvenSense PS-MPU-6000A rev 3.4, RM-MPU-6000A rev 4.2, i2cdevlib for the
offset registers (see shared/notes/mpu6050.md).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from rig import RigError

# Register addresses, with the register map's names.
XA_OFFS_H, XA_OFFS_L = 0x06, 0x07  # accel offsets: not in the public map (i2cdevlib names)
YA_OFFS_H, YA_OFFS_L = 0x08, 0x09
ZA_OFFS_H, ZA_OFFS_L = 0x0A, 0x0B
XG_OFFS_USRH, XG_OFFS_USRL = 0x13, 0x14
YG_OFFS_USRH, YG_OFFS_USRL = 0x15, 0x16
ZG_OFFS_USRH, ZG_OFFS_USRL = 0x17, 0x18
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
FIFO_EN = 0x23
INT_PIN_CFG = 0x37
INT_ENABLE = 0x38
INT_STATUS = 0x3A
ACCEL_XOUT_H = 0x3B
TEMP_OUT_H = 0x41
GYRO_XOUT_H = 0x43
USER_CTRL = 0x6A
PWR_MGMT_1 = 0x6B
FIFO_COUNTH, FIFO_COUNTL = 0x72, 0x73
FIFO_R_W = 0x74
WHO_AM_I = 0x75

I2C_ADDRESS = 0x68  # 0x69 with AD0 high
WHO_AM_I_VALUE = 0x68
PWR_MGMT_1_RESET = 0x40  # SLEEP set; every other register resets to 0

GRAVITY = 9.80665  # m/s² per g: the quantiser's g, fixed by docs/interfaces.md
INTERNAL_RATE_HZ = 1000  # the accelerometer's (and the model's) internal sample rate

# Sensitivity per full-scale setting: AFS_SEL / FS_SEL 0..3.
ACCEL_RANGE_G = (2, 4, 8, 16)
ACCEL_LSB_PER_G = (16384, 8192, 4096, 2048)
GYRO_RANGE_DPS = (250, 500, 1000, 2000)
GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)

# Offset register units: accel offsets count in the ±16 g range, gyro offsets in ±1000 °/s.
ACCEL_OFFSET_LSB_PER_G = 2048.0
GYRO_OFFSET_LSB_PER_DPS = 32.8

# DLPF_CFG 0..7: (accel bandwidth Hz, accel delay ms, gyro bandwidth Hz, gyro delay ms).
# 7 is "reserved" in the datasheet; the model treats it as 0.
DLPF_TABLE = (
    (260, 0.0, 256, 0.98),
    (184, 2.0, 188, 1.9),
    (94, 3.0, 98, 2.8),
    (44, 4.9, 42, 4.8),
    (21, 8.5, 20, 8.3),
    (10, 13.8, 10, 13.4),
    (5, 19.0, 5, 18.6),
    (260, 0.0, 256, 0.98),
)

TEMP_LSB_PER_C = 340.0
TEMP_OFFSET_C = 36.53


def temperature_c(temp_out):
    """TEMP_OUT counts -> °C (datasheet formula)."""
    return np.asarray(temp_out, dtype=float) / TEMP_LSB_PER_C + TEMP_OFFSET_C


def to_int16(value: int) -> int:
    """A register pair's 16 bits as a signed value (accepts signed or unsigned input)."""
    value &= 0xFFFF
    return value - 0x10000 if value & 0x8000 else value


def accel_offset_g(register: int) -> float:
    """What an accel offset register value adds to the output, in g (bit 0 is reserved)."""
    return to_int16(register & 0xFFFE) / ACCEL_OFFSET_LSB_PER_G


def dlpf_coefficient(dlpf_cfg: int) -> float:
    """k of each first-order section, `y += k * (x - y)`, per docs/interfaces.md.

    1.554 = 1 / sqrt(sqrt(2) - 1) places each of the two cascaded poles so that the cascade's
    -3 dB point is the datasheet's accel bandwidth.
    """
    f = DLPF_TABLE[dlpf_cfg][0]
    return 1.0 - math.exp(-2.0 * math.pi * 1.554 * f / 1000.0)


@dataclass(frozen=True)
class ChipSettings:
    """The register settings that shape the counts.

    accel_offsets: XA/YA/ZA_OFFS register values (signed or unsigned 16-bit; bit 0 is reserved
    and ignored). A real chip resets them to its factory values, see rig.model.imu's ChipParams.
    gyro_offsets: XG/YG/ZG_OFFS_USR register values (reset 0).
    """

    afs_sel: int = 0
    fs_sel: int = 0
    dlpf_cfg: int = 0
    smplrt_div: int = 0
    accel_offsets: tuple[int, int, int] = (0, 0, 0)
    gyro_offsets: tuple[int, int, int] = (0, 0, 0)

    def __post_init__(self):
        for name, upper in (("afs_sel", 3), ("fs_sel", 3), ("dlpf_cfg", 7), ("smplrt_div", 255)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= upper:
                raise RigError(f"MPU6050 setting {name}={value!r} is out of range; use 0..{upper}")
        for name in ("accel_offsets", "gyro_offsets"):
            values = getattr(self, name)
            if len(values) != 3 or not all(
                isinstance(v, int | np.integer) and -0x8000 <= v <= 0xFFFF for v in values
            ):
                raise RigError(
                    f"MPU6050 {name}={values!r}: give three 16-bit register values (x, y, z)")
            object.__setattr__(self, name, tuple(to_int16(int(v)) for v in values))

    @classmethod
    def from_registers(cls, regs: dict[int, int]) -> "ChipSettings":
        """Settings from a register image {address: byte}; absent registers read as reset (0)."""
        def byte(addr):
            return regs.get(addr, 0) & 0xFF

        def pair(high):
            return (byte(high) << 8) | byte(high + 1)

        return cls(
            afs_sel=(byte(ACCEL_CONFIG) >> 3) & 3,
            fs_sel=(byte(GYRO_CONFIG) >> 3) & 3,
            dlpf_cfg=byte(CONFIG) & 7,
            smplrt_div=byte(SMPLRT_DIV),
            accel_offsets=(pair(XA_OFFS_H), pair(YA_OFFS_H), pair(ZA_OFFS_H)),
            gyro_offsets=(pair(XG_OFFS_USRH), pair(YG_OFFS_USRH), pair(ZG_OFFS_USRH)),
        )

    @property
    def accel_lsb_per_g(self) -> int:
        return 16384 >> self.afs_sel

    @property
    def gyro_lsb_per_dps(self) -> float:
        return GYRO_LSB_PER_DPS[self.fs_sel]

    def accel_offset_counts(self) -> np.ndarray:
        """What the accel offset registers add to the output, in counts of the current range."""
        s_a = self.accel_lsb_per_g
        return np.array([to_int16(v & 0xFFFE) * s_a / 2048.0 for v in self.accel_offsets])

    def gyro_offset_counts(self) -> np.ndarray:
        """What the gyro offset registers add to the output, in counts of the current range."""
        s_g = self.gyro_lsb_per_dps
        return np.array([to_int16(v) * s_g / 32.8 for v in self.gyro_offsets])


@dataclass
class RawSamples:
    """Latched output samples as the firmware reads them from ACCEL_XOUT_H..GYRO_ZOUT_L.

    index: (M,) internal 1 kHz sample number each output was latched at.
    accel, gyro: (M, 3) int16 counts, sensor axes. temp: (M,) int16 TEMP_OUT.
    """

    index: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    temp: np.ndarray

    def __len__(self):
        return len(self.index)


def _round_saturate(x: np.ndarray) -> np.ndarray:
    return np.clip(np.floor(x + 0.5), -32768, 32767).astype(np.int16)


@dataclass
class Quantiser:
    """The chip's digital path, fed in consecutive chunks of internal (1 kHz) samples.

    State (the two DLPF sections per channel and the sample-rate divider's phase) carries over
    from one push to the next, so chunked and one-shot quantisation give the same counts. The
    divider latches internal samples 0, 1+SMPLRT_DIV, 2(1+SMPLRT_DIV), ...: the first input
    produces the first output.
    """

    settings: ChipSettings = field(default_factory=ChipSettings)
    _state: list | None = field(default=None, init=False, repr=False)
    _next_index: int = field(default=0, init=False, repr=False)

    def push(self, accel, gyro, temperature) -> RawSamples:
        """accel (N,3) m/s², gyro (N,3) rad/s, temperature (N,) °C -> the latched samples."""
        accel = np.asarray(accel, dtype=float).reshape(-1, 3)
        gyro = np.asarray(gyro, dtype=float).reshape(-1, 3)
        temperature = np.asarray(temperature, dtype=float).reshape(-1)
        n = len(accel)
        if len(gyro) != n or len(temperature) != n:
            raise RigError(
                f"quantiser inputs differ in length: accel {n}, gyro {len(gyro)}, "
                f"temperature {len(temperature)} samples; pass one row per internal sample")
        filtered = self._dlpf(np.hstack([accel, gyro]))

        index = np.arange(self._next_index, self._next_index + n, dtype=np.int64)
        self._next_index += n
        latched = index % (1 + self.settings.smplrt_div) == 0
        filtered = filtered[latched]

        s = self.settings
        a_counts = filtered[:, :3] / GRAVITY * s.accel_lsb_per_g + s.accel_offset_counts()
        g_counts = filtered[:, 3:] * (180 / math.pi) * s.gyro_lsb_per_dps + s.gyro_offset_counts()
        t_counts = (temperature[latched] - TEMP_OFFSET_C) * TEMP_LSB_PER_C
        return RawSamples(index=index[latched], accel=_round_saturate(a_counts),
                          gyro=_round_saturate(g_counts), temp=_round_saturate(t_counts))

    def _dlpf(self, x: np.ndarray) -> np.ndarray:
        # A sample-by-sample loop on Python floats: the recursion must run in exactly the C
        # model's order (`y += k * (x - y)`, first section then second) for identical counts,
        # which a vectorised (reassociated) filter would not give.
        k = dlpf_coefficient(self.settings.dlpf_cfg)
        rows = x.tolist()
        if not rows:
            return x
        if self._state is None:
            self._state = [list(rows[0]), list(rows[0])]
        y1, y2 = self._state
        out = []
        for row in rows:
            for c, xc in enumerate(row):
                y1[c] += k * (xc - y1[c])
                y2[c] += k * (y1[c] - y2[c])
            out.append(list(y2))
        return np.array(out)


def quantise(accel, gyro, temperature, settings: ChipSettings | None = None) -> RawSamples:
    """One-shot quantisation of a whole run, starting from a freshly configured chip."""
    return Quantiser(settings or ChipSettings()).push(accel, gyro, temperature)


def raw_counts(inputs, settings: ChipSettings | None = None) -> RawSamples:
    """Raw counts for bench injection from rig.model.imu's SensorInputs (accel, gyro, temperature).

    Pass ChipSettings with the offsets the unit's registers hold (a fresh chip: the factory
    accel offsets from rig.model.imu's ChipParams) and the firmware's range and DLPF settings.
    """
    return quantise(inputs.accel, inputs.gyro, inputs.temperature, settings)
