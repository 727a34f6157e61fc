"""The emulated MPU6050's FIFO and DMP (rig/sim/harness/mpu6050.c, dmp.c) end to end: real simavr,
firmware/testfw/mpu_fifo.c driving the chip as the host scripts it. FIFO contents are compared
with rig.model.mpu6050's quantiser (the other implementation of the chip's counts), the DMP's
quaternion with the motion profile's truth."""

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_sim_harness import SETTLE, frames, stimulus

from rig.model import imu, motion
from rig.model.mpu6050 import ChipSettings, Quantiser
from rig.sim import CYCLES_PER_SAMPLE, Harness, fw_elf

FIFO_SIZE = 1024
G = 9.80665


def W(reg, *data) -> bytes:
    """mpu_fifo's burst write command."""
    return b"W" + bytes([reg, len(data), *data])


def R(reg, n) -> bytes:
    """mpu_fifo's burst read command."""
    return b"R" + bytes([reg, n])


def run(steps, accel_factory=(0, 0, 0), **kw):
    """Runs mpu_fifo on (uart bytes, samples) steps, the bytes sent before their samples;
    (harness, frames, read replies' data, every reply's error byte). Factory accel offsets 0:
    the quantiser's default."""
    with Harness(fw_elf("mpu_fifo"), accel_factory=accel_factory, **kw) as h:
        h.capture_uart()
        for cmd, samples in steps:
            if cmd:
                h.send_uart(cmd)
            h.send_samples(samples)
        h.end()
        h.wait()
    fr = frames(h.uart_bytes, cut_ok=True)
    reads = [p[1:] for t, p in fr if t == "r"]
    errors = [p[0] for t, p in fr if t in "rw"] + [p[1] for t, p in fr if t == "d"]
    return h, fr, reads, errors


def records(ref, index, fifo_en) -> bytes:
    """The FIFO's bytes for the samples at `index`: FIFO_EN's registers in register order."""
    out = bytearray()
    for k in index:
        if fifo_en & 0x08:
            out += struct.pack(">3h", *ref.accel[k])
        if fifo_en & 0x80:
            out += struct.pack(">h", ref.temp[k])
        for axis, bit in enumerate((0x40, 0x20, 0x10)):
            if fifo_en & bit:
                out += struct.pack(">h", ref.gyro[k, axis])
    return bytes(out)


def record_size(fifo_en):
    return 6 * bool(fifo_en & 0x08) + 2 * bin(fifo_en & 0xF0).count("1")


def configure(dlpf=1, fs=0, afs=0, fifo_en=0xF8, int_enable=0x01, div=0) -> bytes:
    """Sample rate 1 kHz / (1 + div), the FIFO enabled (and reset) with `fifo_en`, then wake."""
    return (W(0x19, div, dlpf, fs << 3, afs << 3) + W(0x23, fifo_en) + W(0x6A, 0x44)
            + W(0x38, int_enable) + W(0x6B, 0x00))


@settings(derandomize=True, database=None, deadline=None, max_examples=25,
          suppress_health_check=[HealthCheck.too_slow])
@given(fifo_en=st.integers(0, 255).filter(lambda v: v & 0xF8), fs=st.integers(0, 3),
       afs=st.integers(0, 3), dlpf=st.integers(1, 6), div=st.integers(0, 3),
       seed=st.integers(0, 2**32 - 1))
def test_fifo_records_are_the_counts_the_chip_measured(fifo_en, fs, afs, dlpf, div, seed):
    """Each DATA_RDY the firmware reads FIFO_COUNT and every whole record through FIFO_R_W
    bursts: together they are the quantiser's counts of every sample since the wake, in
    register order (the slaves' bits add nothing: no auxiliary bus)."""
    rng = np.random.default_rng(seed)
    x = stimulus(rng, SETTLE + 200, 15.0, 4.0)
    n = record_size(fifo_en)
    h, fr, _, errors = run([(b"", x[:1]), (configure(dlpf, fs, afs, fifo_en, div=div)
                                           + b"S" + bytes([n]), x[1:])])
    assert errors == [0] * 5
    ints = h.events.int_cycles
    period = CYCLES_PER_SAMPLE * (1 + div)
    assert len(ints) >= 190 // (1 + div) and (np.diff(ints) == period).all()
    ref = Quantiser(ChipSettings(afs_sel=afs, fs_sel=fs, dlpf_cfg=dlpf)).push(  # every sample
        x[:, :3], x[:, 3:6], x[:, 6])
    got = b"".join(p for t, p in fr if t == "P")
    assert len(got) >= (len(ints) - 2) * n
    assert got == records(ref, ints // CYCLES_PER_SAMPLE, fifo_en)[: len(got)]
    counts = [p[1] << 8 | p[2] for t, p in fr if t == "I"]
    assert all(c % n == 0 and c >= n for c in counts)  # whole records, read as they come


def test_fifo_overflow_drops_the_oldest_and_interrupts():
    """Nobody reads: at 14 bytes a sample the 74th sample after the wake overflows 1024 bytes.
    INT (FIFO_OFLOW_EN only) from that sample on; the FIFO then holds the newest 1024 bytes.
    FIFO_COUNTL alone keeps the count latched by the last FIFO_COUNTH read; an empty FIFO
    reads as its last byte. The same script with DATA_RDY enabled too says which sample was
    the first after the wake (the runs are deterministic)."""
    rng = np.random.default_rng(5)
    x = stimulus(rng, SETTLE + 300, 15.0, 4.0)
    drain = R(0x74, 128) + R(0x73, 1) + R(0x72, 2) + R(0x74, 128) * 7

    def script(int_enable):
        return [(b"", x[:1]), (configure(int_enable=int_enable), x[1:121]),
                (W(0x6B, 0x40) + R(0x3A, 1) + R(0x72, 2) + drain + R(0x72, 2) + R(0x74, 4),
                 x[121:])]

    every, *_ = run(script(0x11))
    wake = every.events.int_cycles[0] // CYCLES_PER_SAMPLE
    h, fr, reads, errors = run(script(0x10))
    assert set(errors) == {0}
    status, count, first, count_l, count_after, *chunks = reads[:12]
    last, empty = reads[12:14]
    assert status[0] == 0x11  # DATA_RDY and FIFO_OFLOW
    assert count == b"\x04\x00" and count_l == b"\x00" and count_after == b"\x03\x80"
    fifo = first + b"".join(chunks)
    assert len(fifo) == FIFO_SIZE and last == b"\x00\x00" and empty == fifo[-1:] * 4

    ints = h.events.int_cycles // CYCLES_PER_SAMPLE
    assert ints[0] == wake + 73  # 74 x 14 = 1036 > 1024 >= 73 x 14
    assert len(ints) > 20 and (np.diff(ints) == 1).all()  # every sample after overflows
    assert ints[-1] == every.events.int_cycles[-1] // CYCLES_PER_SAMPLE  # the last one
    ref = Quantiser(ChipSettings(dlpf_cfg=1)).push(x[:, :3], x[:, 3:6], x[:, 6])
    assert fifo == records(ref, range(wake, ints[-1] + 1), 0xF8)[-FIFO_SIZE:]


def test_dmp_memory_banks_auto_increment_and_wrap_in_the_bank():
    """MEM_START_ADDR increments over a MEM_R_W burst (the register pointer stays on MEM_R_W)
    and wraps to 0 at a bank's end inside the same bank: the model's rule, where nothing public
    says (the libraries never cross a bank's end in one burst). Nothing spills
    into the next bank; DEVICE_RESET clears the memory."""
    data = bytes(range(101, 121))
    steps = [(W(0x6D, 1) + W(0x6E, 0xF8) + W(0x6F, *data) + R(0x6E, 1) + R(0x6D, 1)
              + W(0x6E, 0xF8) + R(0x6F, 8) + W(0x6E, 0x00) + R(0x6F, 12)
              + W(0x6D, 2) + W(0x6E, 0x00) + R(0x6F, 12)
              + W(0x6B, 0x80) + W(0x6D, 1) + W(0x6E, 0xF8) + R(0x6F, 8), np.zeros((30, 7)))]
    _, _, reads, errors = run(steps)
    assert set(errors) == {0}
    assert reads == [bytes([0x0C]), bytes([1]), data[:8], data[8:], bytes(12),
                     bytes(8)]  # DEVICE_RESET cleared the memory


# --- DMP --------------------------------------------------------------------------------------

LAYOUT = {0x0300: 42, 0x0400: 28}  # program start address -> packet size (dmp.c's rule)
SAMPLE_CYCLES = 5 * CYCLES_PER_SAMPLE  # the start-up sequence's 200 Hz (SMPLRT_DIV 4)


def image(seed, n) -> bytes:
    """mpu_fifo's synthetic DMP image: xorshift8 (7, 5, 3) from seed."""
    out, r = bytearray(), seed
    for _ in range(n):
        r ^= (r << 7) & 0xFF
        r ^= r >> 5
        r ^= (r << 3) & 0xFF
        out.append(r)
    return bytes(out)


def dmp_start(start=0x0400, length=3062, seed=0x5B, div=1) -> bytes:
    return b"D" + struct.pack(">HHBH", start, length, seed, div)


def packets(fr, size):
    """'P' frames -> (quaternion (N, 4) w x y z, accel (N, 3), gyro (N, 3) counts)."""
    q, a, g = [], [], []
    for t, p in fr:
        if t != "P":
            continue
        assert len(p) == size
        q.append(np.array(struct.unpack(">4i", p[:16])) / 2.0**30)
        if size == 28:
            a.append(struct.unpack(">3h", p[16:22]))
            g.append(struct.unpack(">3h", p[22:28]))
        else:  # int32 fields, the counts in their high half
            g.append(np.array(struct.unpack(">3i", p[16:28])) >> 16)
            a.append(np.array(struct.unpack(">3i", p[28:40])) >> 16)
            assert p[40:] == b"\x00\x00"
    return np.array(q).reshape(-1, 4), np.array(a).reshape(-1, 3), np.array(g).reshape(-1, 3)


def run_dmp(x, start=0x0400, div=1, setup=b"", **kw):
    """The start-up sequence, `setup` (offsets), DMP_EN with FIFO_EN, then the FIFO reader:
    (harness, quaternions, accel, gyro, sample index of each packet)."""
    size = LAYOUT.get(start, 28)
    cmd = dmp_start(start, div=div) + setup + W(0x6A, 0xC0) + b"S" + bytes([size])
    h, fr, _, errors = run([(b"", x[:1]), (cmd, x[1:])], **kw)
    assert set(errors) == {0} and [p for t, p in fr if t == "d"] == [b"\x00\x00"]
    q, a, g = packets(fr, size)
    ints = h.events.int_cycles
    assert len(ints) - 1 <= len(q) <= len(ints)  # one packet per DMP_INT, the last maybe unread
    # INT_STATUS as read at each INT: DMP_INT (and the DATA_RDY of every sample), no overflow
    assert {p[0] for t, p in fr if t == "I"} == {0x03}
    return h, q, a, g, ints[: len(q)] // CYCLES_PER_SAMPLE


def up(q):
    """The gravity direction (up) in sensor axes of a sensor-to-world quaternion, as the
    libraries' dmpGetGravity computes it."""
    w, x, y, z = q.T
    return np.column_stack([2 * (x * z - w * y), 2 * (w * x + y * z),
                            w * w - x * x - y * y + z * z])


def angle_deg(u, v):
    c = np.sum(u * v, axis=1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def test_image_loads_and_reads_back():
    """The start-up sequence verifies every chunk; the host reads a few back itself, with the
    FIFO rate divider the configuration wrote over the image at bank 2 address 0x16."""
    img = bytearray(image(0x5B, 700))
    img[0x216:0x218] = b"\x00\x03"
    steps = [(b"", np.zeros((1, 7))), (dmp_start(length=700, div=3) + W(0x6D, 1) + W(0x6E, 0x10)
              + R(0x6F, 16) + W(0x6D, 2) + W(0x6E, 0x10) + R(0x6F, 16) + R(0x70, 2)
              + R(0x6A, 1), np.zeros((200, 7)))]
    _, fr, reads, errors = run(steps)
    assert set(errors) == {0} and [p for t, p in fr if t == "d"] == [b"\x00\x00"]
    assert reads == [bytes(img[0x110:0x120]), bytes(img[0x210:0x220]), b"\x04\x00",
                     b"\x40"]  # the reset bits cleared themselves, DMP_EN off


@pytest.mark.parametrize("start,div", [(0x0400, 1), (0x0300, 0), (0x0300, 4), (0x0400, 9)])
def test_packets_at_the_configured_rate_with_the_measured_counts(start, div):
    """200 Hz / (1 + divider), one DMP_INT each; the layout's accel and gyro are the counts the
    chip measured at that sample; the quaternion, from identity at the start, settles on the
    chip's tilt."""
    rng = np.random.default_rng(div)
    x = np.tile([0.3, -0.2, G, 0, 0, 0, 25.0], (2000, 1))
    x[:, :6] += rng.normal(0, 0.02, (2000, 6))
    h, q, a, g, index = run_dmp(x, start, div)
    ints, period = h.events.int_cycles, SAMPLE_CYCLES * (1 + div)
    assert ints[0] < 400 * CYCLES_PER_SAMPLE  # the 3 kB image loads in ~270 ms
    assert len(ints) == (len(x) * CYCLES_PER_SAMPLE - 1 - ints[0]) // period + 1
    assert (np.diff(ints) == period).all()
    ref = Quantiser(ChipSettings(afs_sel=0, fs_sel=3, dlpf_cfg=3)).push(  # every sample
        x[:, :3], x[:, 3:6], x[:, 6])
    assert (a == ref.accel[index]).all() and (g == ref.gyro[index]).all()
    assert np.allclose(np.linalg.norm(q, axis=1), 1, atol=1e-8)
    assert angle_deg(up(q[-5:]), np.array([[0.3, -0.2, G]])).max() < 0.2  # settled from 2.1 deg


def test_an_unknown_program_sends_nothing():
    """The model knows the two common images' start addresses only: another program loads and
    reads back, but the model does not guess what it would send."""
    x = np.tile([0, 0, G, 0, 0, 0, 25.0], (300, 1))
    h, fr, _, errors = run([(b"", x[:1]), (dmp_start(0x0500) + W(0x6A, 0xC0) + b"S\x1c", x[1:])])
    assert [p for t, p in fr if t == "d"] == [b"\x00\x00"] and set(errors) == {0}
    assert len(h.events.int_cycles) == 0 and not [t for t, _ in fr if t == "P"]


def calibrated_offsets(x, factory, n=500):
    """The offset registers a calibration sketch would store from the first n samples (flat,
    still), at the start-up sequence's +-2 g / +-2000 dps: W commands for XA.. and XG_OFFS_USR.
    Accel: 8 counts per offset LSB, bit 0 reserved (steps of 2); gyro: 2 per count."""
    chip = ChipSettings(afs_sel=0, fs_sel=3, dlpf_cfg=3, accel_offsets=factory)
    raw = Quantiser(chip).push(x[:n, :3], x[:n, 3:6], x[:n, 6])
    err = raw.accel.mean(axis=0) - [0, 0, 16384]
    accel = [f - 2 * round(e / 16) for f, e in zip(factory, err, strict=True)]
    gyro = [-round(2 * m) for m in raw.gyro.mean(axis=0)]
    return W(0x06, *struct.pack(">3h", *accel)) + W(0x13, *struct.pack(">3h", *gyro))


def dmp_errors(name, seed, preset="typical"):
    """The DMP's quaternion on a profile against its truth, for a seeded chip whose offsets a
    calibration stored: (seconds, tilt error deg, whole-rotation error deg) per packet."""
    sensor = imu.Sensor(preset, seed=seed)
    truth, inputs = sensor.run(motion.load(name))
    x = inputs.stimulus()
    factory = sensor.chip.accel_factory_offsets
    _, q, _, _, index = run_dmp(x, setup=calibrated_offsets(x, factory), accel_factory=factory)
    tilt = angle_deg(up(q), truth.up()[index])
    dot = np.abs(np.sum(q * truth.quat[index], axis=1))
    whole = np.degrees(2 * np.arccos(np.clip(dot, 0, 1)))
    return index / 1000.0, tilt, whole


@pytest.mark.parametrize("name", ["tilt", "tilt-roll"])
def test_quaternion_follows_the_profile_on_an_ideal_chip(name):
    """The fusion alone (the chip's DLPF and quantisation still apply): the tilt within 0.05 deg
    still, 0.3 deg through the 90 deg turn (its 42 Hz DLPF's lag at up to 170 deg/s), 0.05 deg in
    the hold; the whole rotation, heading included, within 0.3 deg throughout."""
    t, tilt, whole = dmp_errors(name, 1, "ideal")
    still, turn, hold = t < 3, (t >= 3) & (t < 5), t >= 5
    assert tilt[still].max() < 0.05 and tilt[turn].max() < 0.3 and tilt[hold].max() < 0.05
    assert whole.max() < 0.3
    assert t[0] < 0.4 and len(t) > 0.95 * (9 - t[0]) * 100  # 100 Hz from the start-up on


@pytest.mark.parametrize("chip", [1, 2, 3])
@pytest.mark.parametrize("name", ["tilt", "tilt-roll"])
def test_quaternion_on_a_typical_chip_is_as_good_as_its_accelerometer(name, chip):
    """A chip with the datasheet's errors, offsets calibrated flat as the common sketches do:
    in the hold the DMP's mean gravity direction is the accelerometer's (with the scale and
    cross-axis errors, up to 3 % and 2 %, that a flat calibration cannot remove) within 0.1 deg,
    and within 1.5 deg of the truth; users report the real DMP's pitch and roll within about
    1 deg."""
    sensor = imu.Sensor("typical", seed=chip)
    truth, inputs = sensor.run(motion.load(name))
    x = inputs.stimulus()
    factory = sensor.chip.accel_factory_offsets
    _, q, a, _, index = run_dmp(x, setup=calibrated_offsets(x, factory), accel_factory=factory)
    hold = index >= 5000
    dmp = up(q[hold])
    accel = a[hold] / np.linalg.norm(a[hold], axis=1)[:, None]
    assert angle_deg(dmp.mean(axis=0)[None], accel.mean(axis=0)[None])[0] < 0.1
    assert angle_deg(dmp, truth.up()[index[hold]]).max() < 1.5


def yaw_deg(q):
    w, x, y, z = q.T
    return np.degrees(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def test_gyro_bias_is_calibrated_after_eight_seconds_still():
    """A 0.5 deg/s z bias nobody calibrated: the heading drifts with it until the DMP has seen
    8 s without motion, then stops (eMPL's gyro calibration)."""
    x = np.tile([0, 0, G, 0, 0, np.radians(0.5), 25.0], (14000, 1))
    _, q, _, g, index = run_dmp(x)
    t, yaw = index / 1000.0, yaw_deg(q)
    rate = g[0, 2] / 16.4  # the bias as quantised at +-2000 dps: 8 counts, 0.488 deg/s
    start = t[0]
    before = (t > start + 1) & (t < start + 7.9)
    slope = np.polyfit(t[before], yaw[before], 1)[0]
    assert slope == pytest.approx(rate, rel=0.01)
    after = t > start + 8.1
    assert np.ptp(yaw[after]) < 0.01
    assert yaw[after][0] == pytest.approx(8 * rate, abs=0.05)


def test_tilt_settles_from_identity_at_the_start():
    """The quaternion starts at identity whatever the pose; still at 30 deg of roll it settles
    on the measured tilt within 3 s."""
    x = np.tile([0, G * np.sin(np.radians(30)), G * np.cos(np.radians(30)), 0, 0, 0, 25.0],
                (4000, 1))
    _, q, _, _, index = run_dmp(x)
    err = angle_deg(up(q), x[index, :3])
    t = (index - index[0]) / 1000.0
    assert err[0] > 29 and err[t >= 3].max() < 0.1
    assert (np.diff(err[t < 3]) < 0).all()  # monotonic: no overshoot


if __name__ == "__main__":  # the figures of docs/emulated-mpu6050.md
    print("profile    chip        still  turn  hold  whole (deg, max)")
    for name in ("tilt", "tilt-roll"):
        for preset, chip in (("ideal", 1), ("typical", 1), ("typical", 2), ("typical", 3)):
            t, tilt, whole = dmp_errors(name, chip, preset)
            print(f"{name:10s} {preset:7s} {chip}  {tilt[t < 3].max():.3f} "
                  f"{tilt[(t >= 3) & (t < 5)].max():.3f} {tilt[t >= 5].max():.3f} "
                  f"{whole.max():.3f}   {len(t)} packets from {t[0]:.3f} s")
