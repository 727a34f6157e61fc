"""The emulator harness (rig.sim + build/sim/rig-harness), end to end: real simavr, real test
firmwares from firmware/testfw/, no mocks. The raw-count tests compare the emulated chip with
rig.model.mpu6050's quantiser, the other implementation of the same spec."""

import os
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig import RigError
from rig.model.mpu6050 import ChipSettings, Quantiser
from rig.sim import CYCLES_PER_SAMPLE, REALTIME_NICE, Harness, fw_elf

fixed = settings(derandomize=True, database=None, deadline=None, max_examples=100,
                 suppress_health_check=[HealthCheck.too_slow])

SETTLE = 20  # constant samples while the firmware boots and configures the chip (~2 ms)


def frames(data: bytes, cut_ok=False) -> list[tuple[str, bytes]]:
    """Split the test firmwares' framing: 0x5A, type, len, payload, sum8(type, len, payload).
    cut_ok: the run ended while the firmware was sending (a backlog), drop the cut frame."""
    out, i = [], 0
    while i + 3 <= len(data):
        if cut_ok and i + 4 + data[i + 2] > len(data):
            break
        assert data[i] == 0x5A, f"lost frame sync at byte {i}"
        t, n = data[i + 1], data[i + 2]
        assert i + 4 + n <= len(data), f"truncated frame at the end (byte {i} of {len(data)})"
        assert data[i + 3 + n] == sum(data[i + 1 : i + 3 + n]) & 0xFF, "bad frame checksum"
        out.append((chr(t), bytes(data[i + 3 : i + 3 + n])))
        i += 4 + n
    assert cut_ok or i == len(data), "truncated frame at the end"
    return out


def config_cmd(smplrt_div=0, dlpf=1, fs=0, afs=0, int_pin_cfg=0, accel_offs=(0, 0, 0),
               gyro_offs=(0, 0, 0)) -> bytes:
    """mpu_raw's config command: 'C', SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG,
    INT_PIN_CFG, XA..ZA_OFFS and XG..ZG_OFFS_USR (big-endian register pairs)."""
    return (b"C" + bytes([smplrt_div, dlpf, fs << 3, afs << 3, int_pin_cfg])
            + struct.pack(">3h3h", *accel_offs, *gyro_offs))


def run_mpu(samples, cmd, fw="mpu_raw", cut_ok=False, **kw):
    """Run a test firmware on `samples` with `cmd` sent after sample 0; (harness, frames)."""
    with Harness(fw_elf(fw), **kw) as h:
        h.capture_uart()
        h.send_samples(samples[:1])
        h.send_uart(cmd)
        h.send_samples(samples[1:])
        h.end()
        h.wait()
    return h, frames(h.uart_bytes, cut_ok)


def sample_frames(fr):
    """'S' frames -> (seq, accel (M,3), temp (M,), gyro (M,3)) as int16."""
    s = [p for t, p in fr if t == "S"]
    seq = np.array([struct.unpack("<H", p[:2])[0] for p in s])
    raw = np.array([struct.unpack(">7h", p[2:]) for p in s], dtype=np.int16).reshape(-1, 7)
    return seq, raw[:, :3], raw[:, 3], raw[:, 4:]


def stimulus(rng, n, scale_a, scale_w):
    """SETTLE constant samples, then random ones (some beyond full scale, to saturate)."""
    x = np.column_stack([rng.uniform(-scale_a, scale_a, (n, 3)),
                         rng.uniform(-scale_w, scale_w, (n, 3)), rng.uniform(-40, 85, n)])
    x[:SETTLE] = x[SETTLE]
    return x


@fixed
@given(afs=st.integers(0, 3), fs=st.integers(0, 3), dlpf=st.integers(0, 7),
       div=st.integers(0, 3), accel_offs=st.tuples(*[st.integers(-32768, 32767)] * 3),
       gyro_offs=st.tuples(*[st.integers(-32768, 32767)] * 3),
       int_pin_cfg=st.sampled_from([0x00, 0x80, 0x20, 0x30, 0xA0, 0xC0]),
       seed=st.integers(0, 2**32 - 1))
def test_counts_equal_the_quantiser(afs, fs, dlpf, div, accel_offs, gyro_offs, int_pin_cfg,
                                    seed):
    div += 7 if dlpf in (0, 7) else 0  # 8 kHz gyro clock: keep a rate the firmware follows
    rng = np.random.default_rng(seed)
    x = stimulus(rng, SETTLE + 40, 20 * 9.80665 / (1 << (3 - afs)),
                 np.radians(300 * (1 << fs)))
    h, fr = run_mpu(x, config_cmd(div, dlpf, fs, afs, int_pin_cfg, accel_offs, gyro_offs))
    ack = [p for t, p in fr if t == "A"][0]
    assert ack[12] == 0, "a TWI transfer to the emulated chip failed"
    assert struct.unpack(">3h3h", ack[:12]) == (*accel_offs, *gyro_offs)  # reserved bit kept

    assert_counts_match(h, fr, x, afs, fs, dlpf, div, accel_offs, gyro_offs)


def assert_counts_match(h, fr, x, afs, fs, dlpf, div, accel_offs, gyro_offs):
    """Each 'S' frame holds the reference quantiser's counts for the sample its INT marked."""
    seq, accel, temp, gyro = sample_frames(fr)
    ints = h.events.int_cycles
    assert len(seq) == len(ints) > 0 and (seq == np.arange(len(seq))).all()
    # The gyro clock is 8 kHz with the DLPF off: each 1 kHz stimulus sample is held 8 ticks.
    tick = 2000 if dlpf in (0, 7) else CYCLES_PER_SAMPLE
    assert (ints % (tick * (1 + div)) == 0).all()
    index = ints // CYCLES_PER_SAMPLE

    chip = ChipSettings(afs_sel=afs, fs_sel=fs, dlpf_cfg=dlpf, smplrt_div=0,
                        accel_offsets=accel_offs, gyro_offsets=gyro_offs)
    ref = Quantiser(chip).push(x[:, :3], x[:, 3:6], x[:, 6])
    assert (accel == ref.accel[index]).all()
    assert (gyro == ref.gyro[index]).all()
    assert (temp == ref.temp[index]).all()


@pytest.mark.parametrize("dlpf,div,period", [(1, 0, 16000), (1, 1, 32000), (3, 4, 80000),
                                             (0, 7, 16000), (0, 15, 32000)])
def test_int_period_and_debug_pin(dlpf, div, period):
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (200, 1))
    h, fr = run_mpu(x, config_cmd(div, dlpf))
    ints, ev = h.events.int_cycles, h.events
    assert len(ints) >= (200 - SETTLE) * 16000 // period
    assert (np.diff(ints) == period).all()
    # PB0 rises after each INT and falls before the next: latency measured from outside.
    rises = ev.pin_cycles[ev.pin_levels == 1]
    falls = ev.pin_cycles[ev.pin_levels == 0]
    falls = falls[falls > rises[0]]
    assert len(rises) == len(ints)
    lat = rises - ints
    assert (lat > 0).all() and (lat < 400).all()
    assert np.ptp(lat) <= 1  # INT on the chip clock: no jitter beyond simavr's sleep rounding
    # High while reading 14 bytes at 400 kHz (TWBR 12): 2 STARTs + 17 bytes of 9 SCL periods
    # of 40 cycles = 6200 cycles on the bus, plus ~2800 in the TWI ISRs and the frame.
    high = falls[: len(rises)] - rises
    assert (high > 6200).all() and (high < 10000).all()
    assert (falls[: len(rises) - 1] < ints[1:]).all()


@pytest.mark.parametrize("fw", ["mpu_poll", "mpu_raw"])
def test_polled_and_interrupt_twi_masters(fw):
    """mpu_poll waits on TWINT and checks the datasheet's status codes (0x18 after SLA+W)."""
    rng = np.random.default_rng(7)
    x = stimulus(rng, 80, 30.0, 5.0)
    offs = (-2408, 1046, 1241), (12, -7, 300)
    h, fr = run_mpu(x, config_cmd(0, 2, 1, 1, 0, *offs), fw=fw)
    assert [p[12] for t, p in fr if t == "A"] == [0]
    assert len(h.events.int_cycles) >= 80 - SETTLE
    assert_counts_match(h, fr, x, 1, 1, 2, 0, *offs)


def test_burst_reads_are_one_consistent_sample():
    """At 8 kHz a new sample latches during every 14-byte read (~170 us on simavr's bus): each
    read must still return all seven values of one sample (the shadow copy)."""
    rng = np.random.default_rng(11)
    x = stimulus(rng, 60, 15.0, 3.0)
    h, fr = run_mpu(x, config_cmd(0, 0), cut_ok=True)
    ref = Quantiser(ChipSettings()).push(x[:, :3], x[:, 3:6], x[:, 6])
    valid = set(map(tuple, np.column_stack([ref.accel, ref.temp, ref.gyro]).tolist()))
    _, accel, temp, gyro = sample_frames(fr)
    got = list(map(tuple, np.column_stack([accel, temp, gyro]).tolist()))
    assert len(got) > 100 and all(v in valid for v in got)
    assert len(set(got)) >= 60 - SETTLE  # and it did read every stimulus sample


def test_pty_uart():
    with Harness(fw_elf("eeprom_count"), uart="pty") as h:
        assert h.url.startswith("/dev/pts/")
        h.capture_uart()
        h.send_samples(np.zeros((30, 7)))
        h.end()
        h.wait()
    assert frames(h.uart_bytes) == [("B", struct.pack("<I", 1))]


def test_realtime_paces_to_the_wall_clock():
    with Harness(fw_elf("idle"), realtime=True, drain_ms=0) as h:
        h.capture_uart()
        t0 = time.monotonic()
        h.send_samples(np.zeros((300, 7)))
        h.end()
        h.wait()
        wall = time.monotonic() - t0
    # paced: never faster than real time (free-running, this takes ~10 ms); the upper bound
    # only catches a pace far off, not a loaded machine
    assert 0.29 < wall < 10.0


def _may_raise_priority() -> bool:
    """Whether this process may lower a nice value (CAP_SYS_NICE), asked of a child."""
    return subprocess.run([sys.executable, "-c", "from rig.sim import realtime_priority; "
                           "raise SystemExit(0 if realtime_priority() else 1)"]).returncode == 0


def test_a_realtime_harness_runs_ahead_of_the_machines_other_work():
    # it stands in for a board, which never waits for the host's other processes; where the
    # system allows no higher priority it runs as its caller does
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    with Harness(fw_elf("idle"), realtime=True, drain_ms=0) as h:
        nice = os.getpriority(os.PRIO_PROCESS, h._proc.pid)
        h.capture_uart()
        h.send_samples(np.zeros((5, 7)))
        h.end()
        h.wait()
    assert nice == (REALTIME_NICE if _may_raise_priority() else ours)
    with Harness(fw_elf("idle"), drain_ms=0) as h:  # simulated time: nothing to keep up with
        assert os.getpriority(os.PRIO_PROCESS, h._proc.pid) == ours
        h.capture_uart()
        h.send_samples(np.zeros((5, 7)))
        h.end()
        h.wait()


def test_fault_records_are_logged_at_their_sample():
    with Harness(fw_elf("idle")) as h:
        h.capture_uart()
        h.send_samples(np.zeros((5, 7)))
        h.send_fault(3, 0.25)
        h.send_samples(np.zeros((5, 7)))
        h.end()
        h.wait()
    assert h.events.faults == [(5 * CYCLES_PER_SAMPLE, 3, 0.25)]


def test_identity_factory_offsets_and_address():
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (40, 1))
    _, fr = run_mpu(x, config_cmd(), who_am_i=0x98, accel_factory=(-1000, 77, 5001))
    assert fr[0] == ("B", bytes([0x98]) + struct.pack(">3h", -1000, 77, 5001))
    # A chip at 0x69 does not answer the firmware's 0x68: every transfer is NACKed.
    _, fr = run_mpu(x, config_cmd(), mpu_addr=0x69)
    assert [p[12] for t, p in fr if t == "A"] != [0]
    assert not [t for t, _ in fr if t == "S"]


def test_device_reset_restores_the_reset_values():
    """PWR_MGMT_1.DEVICE_RESET (as the real firmware's driver uses): registers back to their
    reset values, the factory accel offsets included, and the chip asleep again."""
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (30, 1))
    _, fr = run_mpu(x, b"R", accel_factory=(-1000, 77, 5001))
    (_, r), = [f for f in fr if f[0] == "R"]
    assert struct.unpack(">3hB", r[:7]) == (1, 2, 3, 0x00)  # written, awake
    assert struct.unpack(">3hB", r[7:14]) == (-1000, 77, 5001, 0x40)  # reset, asleep
    assert r[14] == 0


def test_chip_sleeps_until_woken():
    """Reset value PWR_MGMT_1 = 0x40: no samples and no INT before the firmware wakes it."""
    x = np.tile([1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 25.0], (40, 1))
    with Harness(fw_elf("mpu_raw")) as h:  # no config command: the firmware never wakes it
        h.capture_uart()
        h.send_samples(x)
        h.end()
        h.wait()
    fr = frames(h.uart_bytes)
    assert [t for t, _ in fr] == ["B"] and len(h.events.int_cycles) == 0


def test_two_runs_give_identical_bytes_whatever_the_host_speed():
    rng = np.random.default_rng(3)
    x = stimulus(rng, 60, 15.0, 3.0)
    cmd = config_cmd(1, 4, 2, 2, 0x20, (5, -5, 1), (-100, 0, 100))
    a, fa = run_mpu(x, cmd)
    with Harness(fw_elf("mpu_raw")) as b:  # a slow host: the harness waits, time does not pass
        b.capture_uart()
        b.send_samples(x[:1])
        b.send_uart(cmd)
        for i in range(1, len(x), 7):
            time.sleep(0.003)
            b.send_samples(x[i : i + 7])
        b.end()
        b.wait()
    assert a.uart_bytes == b.uart_bytes and len(fa) > 10
    assert (a.events.int_cycles == b.events.int_cycles).all()
    assert (a.events.pin_cycles == b.events.pin_cycles).all()
    assert a.events.exit_cycle == b.events.exit_cycle


def test_eeprom_persists_across_a_restart(tmp_path):
    ee = tmp_path / "eeprom.bin"
    counts = []
    for _ in range(3):
        with Harness(fw_elf("eeprom_count"), eeprom=ee) as h:
            h.capture_uart()
            h.send_samples(np.zeros((30, 7)))
            h.end()
            h.wait()
        (t, p), = frames(h.uart_bytes)
        counts.append(struct.unpack("<I", p)[0])
    assert counts == [1, 2, 3]
    assert ee.stat().st_size == 1024


def test_watchdog_reset_keeps_the_lockstep():
    """avr_reset() deletes all cycle timers; the harness re-arms its own, so the run still
    ends exactly at the end of the stimulus plus the drain."""
    with Harness(fw_elf("watchdog"), drain_ms=5) as h:
        h.capture_uart()
        h.send_samples(np.zeros((100, 7)))
        h.end()
        h.wait()
    causes = [p[0] for t, p in frames(h.uart_bytes)]
    resets = h.events.resets
    assert resets[0] == (0, "power-on") and len(resets) >= 5
    assert all(cause == "watchdog" for _, cause in resets[1:])
    assert causes[0] == 0x01 and all(c == 0x08 for c in causes[1:])  # MCUSR: PORF, WDRF
    assert len(causes) == len(resets)
    assert h.events.exit_cycle == 100 * CYCLES_PER_SAMPLE + 5 * 16000


def test_external_reset_reboots_and_keeps_the_lockstep(tmp_path):
    with Harness(fw_elf("eeprom_count"), eeprom=tmp_path / "ee.bin", drain_ms=5) as h:
        h.capture_uart()
        h.send_samples(np.zeros((10, 7)))
        deadline = time.monotonic() + 10
        while len(h.uart_bytes) < 8 and time.monotonic() < deadline:  # the first boot frame
            time.sleep(0.01)
        h.press_reset()  # lands while the harness waits for sample 10
        h.send_samples(np.zeros((10, 7)))
        h.end()
        h.wait()
    assert [struct.unpack("<I", p)[0] for _, p in frames(h.uart_bytes)] == [1, 2]
    assert [c for _, c in h.events.resets] == ["power-on", "external"]
    assert 10 * CYCLES_PER_SAMPLE <= h.events.resets[1][0] < 11 * CYCLES_PER_SAMPLE
    assert h.events.exit_cycle == 20 * CYCLES_PER_SAMPLE + 5 * 16000


def test_uart_bytes_are_not_lost_and_flow_at_line_rate():
    """5080 bytes at once for simavr's 64-byte RX FIFO, then the config command: unpaced, the
    FIFO would overflow and drop the command; paced, the firmware skips the junk (no commands)
    and gets the command intact, at the line rate (10 us per byte at 1 Mbaud 8N1; the harness
    corrects simavr's 11 bits, and its U2X-before-UBRR order dependence)."""
    junk = bytes(range(256)).replace(b"C", b"").replace(b"R", b"") * 20
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (100, 1))
    h, fr = run_mpu(x, junk + config_cmd(0, 1, 0, 0, 0, (1, 2, 3), (4, 5, 6)))
    ack = [p for t, p in fr if t == "A"]
    assert ack and struct.unpack(">3h3h", ack[0][:12]) == (1, 2, 3, 4, 5, 6)
    line_s = (len(junk) + 18) * 10e-6
    first_int_s = h.events.int_cycles[0] / 16e6
    assert line_s < first_int_s < line_s + 0.005


def _small_buffer_client(h, first):
    """A TCP client of the harness that reads slowly (a 4 kB receive buffer), connected before
    the first samples and the firmware's configuration go in."""
    host, port = h.url[len("socket://"):].rsplit(":", 1)
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect((host, int(port)))
    sock.settimeout(30)
    h.send_samples(first)
    h.send_uart(config_cmd())
    return sock


def _read_to_end(sock) -> bytes:
    data = bytearray()
    while chunk := sock.recv(65536):
        data += chunk
    return bytes(data)


def test_a_lagging_uart_reader_loses_nothing():
    """1.2 MB of output to a client that does not read for a while: the harness buffers 64 kB,
    then holds the simulation (lockstep) until the client catches up; every frame arrives."""
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (1000, 1))
    with Harness(fw_elf("mpu_raw")) as h:
        sock = _small_buffer_client(h, x[:1])

        def feed():
            for _ in range(60):
                h.send_samples(x)
            h.end()

        feeder = threading.Thread(target=feed)
        feeder.start()
        time.sleep(1.0)  # the harness runs into its limit meanwhile
        data = _read_to_end(sock)
        feeder.join()
        h.wait()
    seq, *_ = sample_frames(frames(data))
    assert len(seq) == len(h.events.int_cycles) > 59_000
    assert (seq == np.arange(len(seq)) % 65536).all()


def test_a_uart_reader_late_at_the_end_gets_everything():
    """The client reads nothing for 2 s, by when the run is over: 140 kB of output, more than
    the socket buffers hold, less than the harness holds the run for. The harness waits at its
    exit for the client however long it takes; it used to give up after 1 s without room and
    drop the rest, which a reader only slowed down by a loaded machine also lost (the lagging
    reader test's intermittent "bad checksum": the last frame cut)."""
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (7000, 1))
    with Harness(fw_elf("mpu_raw")) as h:
        sock = _small_buffer_client(h, x[:1])
        h.send_samples(x[1:])
        h.end()
        time.sleep(2.0)
        data = _read_to_end(sock)
        h.wait()
    seq, *_ = sample_frames(frames(data))
    assert len(seq) == len(h.events.int_cycles) > 6_900
    assert (seq == np.arange(len(seq))).all()


def test_a_complete_short_stream_runs_without_a_uart_client():
    """Nobody connects: once stdin closes on a whole stream, the harness runs it anyway."""
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (50, 1))
    with Harness(fw_elf("watchdog"), drain_ms=0) as h:
        h.send_samples(x)
        h.end()
        h.wait()
    assert h.events.exit_cycle == 50 * CYCLES_PER_SAMPLE and len(h.events.resets) >= 3


def test_losing_the_uart_client_is_exit_5():
    with Harness(fw_elf("idle")) as h:
        host, port = h.url[len("socket://"):].rsplit(":", 1)
        socket.create_connection((host, int(port))).close()
        for _ in range(50):  # keep streaming until the harness notices
            h.send_samples(np.zeros((100, 7)))
        h.end()
        with pytest.raises(RigError, match="UART client disconnected"):
            h.wait()
    assert h.returncode == 5


def test_pyserial_url_and_tcp_client_input():
    """The announced URL works with pyserial; bytes from the TCP client reach the firmware."""
    x = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (10, 1))
    with Harness(fw_elf("mpu_raw")) as h:
        ser = h.open_uart(timeout=5)
        h.send_samples(x)
        boot = ser.read(11)
        assert frames(boot)[0][0] == "B"
        ser.write(config_cmd())
        ser.timeout = 0.05
        ack = b""
        for _ in range(200):  # lockstep: the host keeps streaming while it waits
            h.send_samples(x)
            ack += ser.read(17 - len(ack))
            if len(ack) == 17:
                break
        assert frames(ack)[0][0] == "A"
        h.end()
        h.wait()  # the rest of the output waits in the socket buffer


def test_bad_elf_and_options_are_clear_errors(tmp_path):
    with pytest.raises(RigError, match="cannot open the firmware .*missing.elf"):
        Harness(tmp_path / "missing.elf").start()
    hexfile = tmp_path / "fw.hex"
    hexfile.write_text(":00000001FF\n")
    with pytest.raises(RigError, match="not an ELF file"):
        Harness(hexfile).start()
    with pytest.raises(RigError, match="for another machine, not AVR"):
        Harness("/bin/true").start()
    with pytest.raises(RigError, match="unknown or incomplete option --bogus"):
        Harness(fw_elf("idle"), extra_args=["--bogus"]).start()
    with pytest.raises(RigError, match="--mpu-addr must be 0x68 or 0x69"):
        Harness(fw_elf("idle"), mpu_addr=0x50).start()


def test_stream_ending_early_is_exit_3():
    with Harness(fw_elf("idle")) as h:
        h.capture_uart()
        h.send_samples(np.zeros((10, 7)))
        h.end(close=False)
        with pytest.raises(RigError, match="ended without an E record .*after 10 samples"):
            h.wait()
    assert h.returncode == 3 and h.events.exit_status == 3


def test_bad_stream_header_and_crash():
    with Harness(fw_elf("idle")) as h:
        h.capture_uart()
        h.send_raw(b"X")
        h.end()
        with pytest.raises(RigError, match="unknown record type"):
            h.wait()
    with Harness(fw_elf("crash")) as h:
        h.capture_uart()
        h.send_samples(np.zeros((10, 7)))
        h.end()
        with pytest.raises(RigError, match="crashed at PC 0x"):
            h.wait()
    assert h.returncode == 4 and h.events.crash is not None


def test_cleanup_kills_the_harness_and_frees_the_port():
    h = Harness(fw_elf("idle"))
    with pytest.raises(KeyboardInterrupt), h:
        port = int(h.url.rsplit(":", 1)[1])
        pid = h._proc.pid
        raise KeyboardInterrupt
    assert h._proc.returncode is not None  # reaped
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=1)


def test_a_uno_starts_the_app_at_once_on_power_on_and_after_optiboots_wait_on_an_open():
    """Optiboot in the boot section, BOOTRST: a power-on (and the watchdog's resets) go straight
    to the application; the host's open (the TCP client here) is an external reset, after
    which Optiboot waits for STK500 (its LED flashes, then its 1 s watchdog) first. Stock
    Optiboot 4.4 clears MCUSR and passes nothing on: the application reads 0."""
    def boots(reset_on_open):
        with Harness(fw_elf("watchdog"), uno=True, reset_on_open=reset_on_open,
                     drain_ms=0) as h:
            h.capture_uart()
            h.send_samples(np.zeros((1600, 7)))
            h.end()
            events = h.wait()
        return events, frames(h.uart_bytes, cut_ok=True)

    events, got = boots(False)
    assert events.tx[0, 0] < 2 * CYCLES_PER_SAMPLE  # within 2 ms of power-on
    assert got and all(f == ("R", b"\0") for f in got)
    assert [c for _, c in events.resets[1:]] == ["watchdog"] * (len(events.resets) - 1)
    events, got = boots(True)
    first_s = events.tx[0, 0] / 16e6
    assert 1.39 < first_s < 1.41, first_s  # 6 LED toggles of 62.5 ms, then 1.024 s
    assert got and all(f == ("R", b"\0") for f in got)


def test_uno_options_are_checked(tmp_path):
    with pytest.raises(RigError, match="--blank, --bootloader and --flash need --uno"):
        Harness(None, extra_args=["--blank"]).start()
    with pytest.raises(RigError, match="--elf and --blank exclude each other"):
        Harness(fw_elf("idle"), blank=True).start()
    with pytest.raises(RigError, match="--elf FILE is required"):
        Harness(None, uno=True, flash=tmp_path / "none.bin").start()
    # the HEX beside Debian's Optiboot source is 532 B: past the boot section and the flash
    debian = "/usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot/optiboot_atmega328.hex"
    if os.path.exists(debian):
        with pytest.raises(RigError, match="data outside the boot section"):
            Harness(fw_elf("idle"), uno=True, bootloader=debian).start()
