"""The firmware platform on the emulated Uno: bring-up, parameters, commands, injection,
overruns, EEPROM. Each test boots build/firmware/ins.elf in rig-harness with a scripted
stimulus (stream-ordered, so deterministic) and reads back what the firmware sent.

RIG_FIRMWARE_ELF overrides the image (e.g. a build with other flags)."""

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from rig import paths
from rig.mavlink import dialect
from rig.mavlink.link import HOST_COMPONENT, HOST_SYSTEM, Parser
from rig.sim import CYCLES_PER_SAMPLE, Events, Harness
from rig.sim import faults as F

pytestmark = [pytest.mark.hil, pytest.mark.sim_only]

ELF = Path(os.environ.get("RIG_FIRMWARE_ELF", paths.FIRMWARE_ELF))
G = 9.80665
STILL = (0.0, 0.0, G, 0.0, 0.0, 0.0, 25.0)  # level, z up, 25 °C
# Sensor noise, about the datasheet's (accel 400 ug/rtHz, gyro 0.005 dps/rtHz at ~100 Hz): a
# noiseless unit at rest repeats its counts exactly, which is the stuck-data fault.
NOISE = (0.04, 0.04, 0.04, 0.001, 0.001, 0.001, 0.0)
EXPECTED_PARAMS = {
    "RATE_HZ", "ACC_FS", "GYR_FS", "DLPF_CFG", "PIPELINE", "FILTER", "SMA_N", "KF_Q", "KF_R",
    "NF_HI", "NF_LO", "NF_NPL", "ATT_Q_ANG", "ATT_Q_BIAS", "ATT_R", "ZUPT_ACC_MG",
    "ZUPT_GYR_DPS", "ZUPT_MS", "DRIFT_MODE", "DRIFT_ALPHA", "CAL_MODE", "TLM_DIV", "STUCK_N",
    "BAUD",
}

mod = dialect.module()
REQUEST_MESSAGE = mod.MAV_CMD_REQUEST_MESSAGE


class Host:
    """Frames from the host (system 255, component 190) to the firmware."""

    def __init__(self):
        self.mav = mod.MAVLink(None, HOST_SYSTEM, HOST_COMPONENT)

    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) & 0xFF
        return buf

    def command(self, cmd, *params) -> bytes:
        p = list(params) + [0.0] * (7 - len(params))
        return self.pack(mod.MAVLink_command_long_message(1, 1, cmd, 0, *p))

    def param_set(self, name, value) -> bytes:
        return self.pack(mod.MAVLink_param_set_message(1, 1, name.encode(), float(value),
                                                       mod.MAV_PARAM_TYPE_REAL32))

    def param_read(self, name) -> bytes:
        return self.pack(mod.MAVLink_param_request_read_message(1, 1, name.encode(), -1))

    def param_list(self) -> bytes:
        return self.pack(mod.MAVLink_param_request_list_message(1, 1))

    def inject(self, index, acc, gyro, temp) -> bytes:
        return self.pack(mod.MAVLink_rig_inject_message(index, list(acc), list(gyro), temp))


@dataclass
class Run:
    msgs: list
    events: Events
    uart: bytes = field(repr=False)

    def of(self, kind):
        return [m for m in self.msgs if m.get_type() == kind]

    def texts(self):
        """STATUSTEXTs while the stimulus ran: in the drain after its end the emulated chip
        has no samples, so data-ready stops and the firmware rightly says so."""
        recs = [i for i, m in enumerate(self.msgs) if m.get_type() == "RIG_SAMPLE"]
        last = recs[-25]  # 20 ms of drain, and a record or two sent late
        return [m.text for m in self.msgs[:last] if m.get_type() == "STATUSTEXT"]

    def acks(self, cmd):
        return [m.result for m in self.of("COMMAND_ACK") if m.command == cmd]

    def after_ack(self, cmd, kind):
        """Messages of kind sent after the first COMMAND_ACK for cmd."""
        i = next(i for i, m in enumerate(self.msgs)
                 if m.get_type() == "COMMAND_ACK" and m.command == cmd)
        return [m for m in self.msgs[i + 1:] if m.get_type() == kind]

    def at_rate(self, kind, rate=None):
        """Messages of kind sent after the firmware answered at_rate()'s RATE_HZ: from then on
        it runs at that rate (its answer follows the core's restart)."""
        rate = RATE if rate is None else rate
        i = next(i for i, m in enumerate(self.msgs) if m.get_type() == "PARAM_VALUE")
        assert (self.msgs[i].param_id, self.msgs[i].param_value) == ("RATE_HZ", rate)
        return [m for m in self.msgs[i + 1:] if m.get_type() == kind]


_rng = np.random.default_rng(7)


# The rate of the platform tests that are not about 1 kHz (those say so in their names): 500 Hz,
# so that each session also starts with a change of RATE_HZ and the core's restart on it. The
# harness's stimulus stays 1 kHz internal samples (1 ms each): the chip decimates, so n ms of
# stimulus are samples(n) data-readies.
RATE = 500
SETTLE = 500  # ms of still: bring-up (~0.29 s), then the RATE_HZ restart
ANSWERED = 470  # ms: the firmware has answered RATE_HZ by then (~0.46 s)


def samples(ms, rate=RATE):
    """Data-readies at rate in ms of stimulus."""
    return ms * rate // 1000


def at_rate(host, rate=RATE) -> list:
    """A session's start at rate: RATE_HZ the moment the firmware listens (its core restarts on
    it, the loop stalls ~0.2 s and frames that come meanwhile are lost), then still samples until
    it has answered; check the answer with Run.at_rate()."""
    return [host.param_set("RATE_HZ", rate), SETTLE]


def still(n):
    """n samples (1 ms each) of a level unit at rest, with sensor noise."""
    return np.tile(STILL, (n, 1)) + _rng.normal(size=(n, 7)) * NOISE


def run(script, **harness_args) -> Run:
    """Boot the firmware and play script: ints are that many still samples (1 ms each),
    bytes go to the firmware's UART at that point of the stream, (fault id, value) tuples are
    fault records (rig.sim.faults), arrays are samples."""
    with Harness(ELF, **harness_args) as h:
        h.capture_uart()
        for item in script:
            if isinstance(item, int):
                h.send_samples(still(item))
            elif isinstance(item, bytes | bytearray):
                h.send_uart(item)
            elif isinstance(item, tuple):
                h.send_fault(*item)
            else:
                h.send_samples(item)
        h.end()
        events = h.wait()
        uart = h.uart_bytes
    parser = Parser()
    msgs = parser.feed(uart)
    assert parser.stats.crc_errors == 0
    if len(events.resets) == 1:  # a reboot restarts the sequence numbers
        assert parser.stats.lost == 0
    return Run(msgs, events, uart)


def temp_out(t_c):
    """TEMP_OUT counts for t_c (docs/interfaces.md)."""
    return int(np.floor((t_c - 36.53) * 340 + 0.5))


def params_of(r: Run) -> dict:
    return {m.param_id: m.param_value for m in r.of("PARAM_VALUE")}


# --- bring-up ------------------------------------------------------------------------------


GCS_KINDS = ("ATTITUDE", "LOCAL_POSITION_NED", "RAW_IMU")
GCS_HZ = 10  # each of them (firmware/sample.c SAMPLE_GCS_HZ)
DROPPED = "telemetry behind: "      # "telemetry behind: N frames dropped"
GCS_SKIPPED = "GCS messages skipped: "  # "GCS messages skipped: N"


def reported(r: Run, prefix: str) -> int:
    """The sum of the counts the firmware's STATUSTEXTs starting with prefix gave."""
    return sum(int(t[len(prefix):].split()[0]) for t in (m.text for m in r.of("STATUSTEXT"))
               if t.startswith(prefix))


def test_boot_genuine_chip_at_1khz():
    """Bring-up at the default 1 kHz: every data-ready processed, and a record the CPU could
    not fit would be dropped and counted, never silent (that there are none is
    test_a_record_per_sample_at_1khz)."""
    factory = (-2408, 1046, 1241)  # XA/YA/ZA_OFFS at power-on, this chip's
    r = run([2000], accel_factory=factory)
    (boot,) = r.of("RIG_BOOT_INFO")
    assert boot.who_am_i == 0x68
    assert boot.eeprom_state == 1  # erased EEPROM: no record
    assert boot.boot_count == 1
    assert boot.reset_cause & 1  # power-on
    assert boot.rate_hz == 1000
    if ELF == paths.FIRMWARE_ELF:  # the Makefile's build names its sources and dialect
        assert boot.fw_hash == int(paths.FIRMWARE_HASH.read_text(), 16)
        assert boot.dialect_hash == dialect.dialect_hash()
    assert boot.stack_free >= 256
    hb = r.of("HEARTBEAT")
    assert len(hb) >= 2 and all(m.system_status == mod.MAV_STATE_STANDBY for m in hb)
    assert not [t for t in r.texts() if "fault" in t or "WHO_AM_I" in t]
    # data-ready at 1 kHz, so the chip was configured (SMPLRT_DIV, DLPF, INT_ENABLE)
    ints = r.events.int_cycles
    assert np.median(np.diff(ints)) == CYCLES_PER_SAMPLE
    # every data-ready from the first the firmware took is processed: a PB0 pulse each
    rises = r.events.pin_cycles[r.events.pin_levels == 1]
    assert len(rises) == np.count_nonzero(ints >= rises[0] - 200)
    samples = r.of("RIG_SAMPLE")
    idx = np.array([m.sample for m in samples])
    assert idx[0] == 0 and (np.diff(idx) >= 1).all() and idx[-1] >= len(rises) - 5
    # the records missing from the stream are the frames reported dropped (once a RIG_TIMING
    # window, ~1 s: the last window's are not reported yet)
    (timing, *_) = r.of("RIG_TIMING")[-1:]
    sent = idx[idx < timing.samples]
    missing = timing.samples - len(sent)
    assert missing <= reported(r, DROPPED) <= missing + 3
    # level at rest: 1 g on z plus the chip's factory offsets (in 8 counts at ±2 g: the
    # register's LSB is 0.98 mg; bit 0 is reserved)
    acc = np.array([m.acc for m in samples[-200:]], float).mean(axis=0)
    expected = np.array([0, 0, 16384]) + 8 * (np.array(factory) // 2 * 2)
    assert np.abs(acc - expected).max() < 20
    for kind in GCS_KINDS:
        assert 1.6 * GCS_HZ <= len(r.of(kind)) <= 2.2 * GCS_HZ, kind  # over 2 s
    assert reported(r, GCS_SKIPPED) == 0  # the loop has a turn for each of them
    assert timing.stack_free >= 256


def test_a_record_per_sample_at_1khz():
    """The 1 kHz target: a record per data-ready, consecutive, and no overrun (the loop keeps
    its longer pieces of work off the samples: docs/interfaces.md, "Samples before
    telemetry")."""
    r = run([2000])
    samples = r.of("RIG_SAMPLE")
    # one record per data-ready from the first the firmware took (before, it was still
    # booting; a few at the end are still in the TX ring)
    ints = r.events.int_cycles
    start = r.events.pin_cycles[r.events.pin_levels == 1][0]
    assert len(samples) >= np.count_nonzero(ints >= start - 200) - 5
    idx = np.array([m.sample for m in samples])
    assert (np.diff(idx) == 1).all()
    assert not [m.sample for m in samples if m.flags & mod.RIG_SAMPLE_OVERRUN]
    assert not any("telemetry behind" in t for t in r.texts())


def test_boot_clone_who_am_i_is_named_and_tolerated():
    host = Host()
    r = run([*at_rate(host), 1200], who_am_i=0x98)
    (boot,) = r.of("RIG_BOOT_INFO")
    assert boot.who_am_i == 0x98
    assert any("WHO_AM_I 0x98" in t for t in r.texts())
    assert all(m.system_status == mod.MAV_STATE_STANDBY for m in r.of("HEARTBEAT"))
    # it streams like the genuine chip: a record per sample
    idx = [m.sample for m in r.at_rate("RIG_SAMPLE")]
    assert (np.diff(idx) == 1).all() and len(idx) >= samples(SETTLE - ANSWERED + 1200)


def test_boot_at_alternate_address():
    host = Host()
    r = run([*at_rate(host), 500], mpu_addr=0x69)
    assert r.of("RIG_BOOT_INFO")[0].who_am_i == 0x68
    idx = [m.sample for m in r.at_rate("RIG_SAMPLE")]
    assert (np.diff(idx) == 1).all() and len(idx) >= samples(SETTLE - ANSWERED + 500)


def test_stuck_data_is_a_fault_until_the_data_move_again():
    host = Host()
    frozen = np.tile(STILL, (1500, 1))
    r = run([*at_rate(host), frozen, 1500])
    texts = r.texts()
    assert "MPU6050 fault: stuck data" in texts and "MPU6050 recovered" in texts
    assert texts.index("MPU6050 fault: stuck data") < texts.index("MPU6050 recovered")
    states = [m.system_status for m in r.of("HEARTBEAT")]
    assert mod.MAV_STATE_CRITICAL in states and states[-1] == mod.MAV_STATE_STANDBY
    # SYS_STATUS with each HEARTBEAT: the accelerometer and gyro unhealthy while it is critical
    health = [m.onboard_control_sensors_health for m in r.of("SYS_STATUS")]
    assert len(health) == len(states)
    imu = mod.MAV_SYS_STATUS_SENSOR_3D_GYRO | mod.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    assert [h == 0xFFFFFFFF & ~imu for h in health] == [st == mod.MAV_STATE_CRITICAL
                                                       for st in states]
    assert set(health) == {0xFFFFFFFF, 0xFFFFFFFF & ~imu}
    s = r.at_rate("RIG_SAMPLE")
    assert (np.diff([m.sample for m in s]) == 1).all()  # every record sent
    stale = [m.sample for m in s if m.flags & mod.RIG_SAMPLE_STALE]
    faulty = [m.sample for m in s if m.flags & mod.RIG_SAMPLE_SENSOR_FAULT]
    # the DLPF settles within a few samples, then every sample repeats until the noise is back
    runs = np.split(np.array(stale), np.where(np.diff(stale) != 1)[0] + 1)
    stale = list(max(runs, key=len))
    assert samples(1500) - 10 <= len(stale) <= samples(1500)
    # the fault stands at the 4th repeat (STUCK_N = 4 data-readies), ends 100 good samples after
    assert faulty[0] - stale[0] == 3
    assert 99 <= faulty[-1] - stale[-1] <= 101


# --- parameters ------------------------------------------------------------------------------


def test_param_list_covers_every_tunable():
    host = Host()
    r = run([300, host.param_list(), 300])
    values = r.of("PARAM_VALUE")
    n = values[0].param_count
    assert sorted(m.param_index for m in values) == list(range(n))
    names = {m.param_id for m in values}
    assert len(names) == n and names == EXPECTED_PARAMS
    p = params_of(r)
    assert p["RATE_HZ"] == 1000 and p["TLM_DIV"] == 1 and p["BAUD"] == 1_000_000


def test_param_set_applies_and_refuses_out_of_range():
    host = Host()
    r = run([300,
             host.param_set("RATE_HZ", 300), 20,       # not a chip rate
             host.param_set("SMA_N", 0), 20,           # below range
             host.param_set("TLM_DIV", 2.5), 20,       # not an integer
             host.param_set("NO_SUCH", 1), 20,
             host.param_set("RATE_HZ", 250), 1000,     # reconfigures the chip
             host.param_set("TLM_DIV", 5), 1000,
             host.param_read("TLM_DIV"), 20])
    vals = [(m.param_id, m.param_value) for m in r.of("PARAM_VALUE")]
    assert vals[:3] == [("RATE_HZ", 1000), ("SMA_N", 3), ("TLM_DIV", 1)]
    assert vals[3:] == [("RATE_HZ", 250), ("TLM_DIV", 5), ("TLM_DIV", 5)]
    texts = r.texts()
    assert any(t.startswith("RATE_HZ refused") for t in texts)
    assert any(t.startswith("SMA_N refused: out of range") for t in texts)
    assert any(t.startswith("TLM_DIV refused: not an integer") for t in texts)
    assert any("no parameter NO_SUCH" in t for t in texts)
    # data-ready every 4 ms after the change
    ints = r.events.int_cycles
    late = ints[ints > ints[-1] - 500 * CYCLES_PER_SAMPLE]
    assert np.median(np.diff(late)) == 4 * CYCLES_PER_SAMPLE
    # one record per 5 samples at the end: indices step by 5
    tail = [m.sample for m in r.of("RIG_SAMPLE")][-20:]
    assert (np.diff(tail) == 5).all()


# --- commands -------------------------------------------------------------------------------


def test_stream_source_and_unknown_commands():
    host = Host()
    r = run([300,
             host.command(mod.MAV_CMD_RIG_STREAM, 0), 300,
             host.command(mod.MAV_CMD_RIG_STREAM, 1), 100,
             host.command(mod.MAV_CMD_RIG_SET_SOURCE, 7), 20,
             host.command(mod.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 2), 20,  # shutdown: no
             host.command(mod.MAV_CMD_PREFLIGHT_STORAGE, 0), 20,  # read back: no user, no
             host.command(4242), 20])
    assert r.acks(mod.MAV_CMD_RIG_STREAM) == [mod.MAV_RESULT_ACCEPTED] * 2
    assert r.acks(mod.MAV_CMD_PREFLIGHT_STORAGE) == [mod.MAV_RESULT_DENIED]
    assert r.acks(mod.MAV_CMD_RIG_SET_SOURCE) == [mod.MAV_RESULT_DENIED]
    assert r.acks(mod.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) == [mod.MAV_RESULT_UNSUPPORTED]
    assert r.acks(4242) == [mod.MAV_RESULT_UNSUPPORTED]
    idx = np.array([m.sample for m in r.of("RIG_SAMPLE")])
    gap = np.diff(idx).max()
    assert 250 <= gap <= 320  # the stream stopped for ~300 samples, counting went on


def test_without_the_instrument_stream_only_ground_station_messages_go():
    """RIG_STREAM 0, as `rig sim serve` runs the unit: no records and no RIG_TIMING, which a
    stock dialect takes for lost frames; a RIG_TIMING asked for still comes, once."""
    host = Host()
    r = run([300, host.command(mod.MAV_CMD_RIG_STREAM, 0), 2500,
             host.command(REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_RIG_TIMING), 1500])
    assert len(r.after_ack(mod.MAV_CMD_RIG_STREAM, "RIG_SAMPLE")) <= 1  # one due may follow
    timing = r.after_ack(mod.MAV_CMD_RIG_STREAM, "RIG_TIMING")
    assert len(timing) == 1 and timing == r.after_ack(REQUEST_MESSAGE, "RIG_TIMING")
    for kind in GCS_KINDS:
        assert len(r.after_ack(mod.MAV_CMD_RIG_STREAM, kind)) >= 3.5 * GCS_HZ, kind


def test_ground_station_status_and_version():
    """SYS_STATUS each second with HEARTBEAT (STANDBY while idle), and on request, as
    AUTOPILOT_VERSION: MAVLink 2, integer parameters cast to float (not bytewise), no FTP."""
    host = Host()
    r = run([300, host.command(REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_SYS_STATUS), 20,
             host.command(REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 20,
             host.command(REQUEST_MESSAGE, 4242), 2000])
    assert r.acks(REQUEST_MESSAGE) == [mod.MAV_RESULT_ACCEPTED] * 2 + [mod.MAV_RESULT_UNSUPPORTED]
    hb, st = r.of("HEARTBEAT"), r.of("SYS_STATUS")
    assert len(hb) >= 2 and len(st) == len(hb) + 1  # one each second, and the one asked for
    imu = mod.MAV_SYS_STATUS_SENSOR_3D_GYRO | mod.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    for m in st:
        # healthy: no part has an error (absent ones neither)
        assert (m.onboard_control_sensors_present, m.onboard_control_sensors_enabled,
                m.onboard_control_sensors_health) == (imu, imu, 0xFFFFFFFF)
        assert (m.voltage_battery, m.current_battery, m.battery_remaining) == (0xFFFF, -1, -1)
    assert all(m.system_status == mod.MAV_STATE_STANDBY for m in hb)
    (version,) = r.after_ack(REQUEST_MESSAGE, "AUTOPILOT_VERSION")
    assert version.capabilities == (mod.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                                    | mod.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    (boot,) = r.of("RIG_BOOT_INFO")
    assert bytes(version.flight_custom_version[:4]) == struct.pack("<I", boot.fw_hash)


def test_calibration_of_parts_it_does_not_have_is_unsupported():
    """Magnetometer, barometer, radio, airspeed, ESC: MAV_RESULT_UNSUPPORTED, not a cancel
    (all seven zero); HEARTBEAT says CALIBRATING while the gyro calibrates."""
    host = Host()
    others = [[0, 1], [0, 0, 1], [0, 0, 0, 1], [0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1],
              [1, 0, 1]]  # the last: gyro and barometer together
    script = [300]
    for p in others:
        script += [host.command(mod.MAV_CMD_PREFLIGHT_CALIBRATION, *p), 20]
    script += [host.command(mod.MAV_CMD_PREFLIGHT_CALIBRATION), 20,  # cancel: nothing runs
               host.command(mod.MAV_CMD_PREFLIGHT_CALIBRATION, 1), 1500]
    r = run(script)
    acks = r.acks(mod.MAV_CMD_PREFLIGHT_CALIBRATION)
    assert acks[:len(others) + 2] == [mod.MAV_RESULT_UNSUPPORTED] * len(others) + [
        mod.MAV_RESULT_ACCEPTED, mod.MAV_RESULT_IN_PROGRESS]
    assert r.of("RIG_CAL_STATUS")  # the gyro's ran
    states = [m.system_status for m in r.after_ack(mod.MAV_CMD_PREFLIGHT_CALIBRATION,
                                                   "HEARTBEAT")]
    assert mod.MAV_STATE_CALIBRATING in states


def ftp(host, opcode, seq, session, data=b"", crc_ok=True) -> bytes:
    """A FILE_TRANSFER_PROTOCOL request (header: seq, session, opcode, size, req_opcode,
    burst_complete, padding, offset, then data)."""
    payload = struct.pack("<HBBBBBBI", seq, session, opcode, len(data), 0, 0, 0, 0) + data
    frame = bytearray(host.pack(mod.MAVLink_file_transfer_protocol_message(
        0, 1, 1, list(payload.ljust(251, b"\0")))))
    if not crc_ok:
        frame[-1] ^= 0xFF
    return bytes(frame)


def test_ftp_is_answered_as_a_server_without_it():
    """MAVLink FTP (MAVProxy asks for its parameter file at every connect): each request gets
    a NAK, ERR_UnknownCommand, at once, so the client falls back; the request's frame is
    CRC-checked however long (this one is longer than any other message the firmware takes)."""
    host = Host()
    name = b"@PARAM/param.pck?withdefaults=1"
    r = run([300, ftp(host, 4, 41, 3, name), 20,            # OpenFileRO
             ftp(host, 4, 50, 3, name, crc_ok=False), 20,   # corrupted: no answer
             ftp(host, 1, 77, 3, bytes(200)), 20,           # TerminateSession, 215 bytes
             20])
    naks = [m for m in r.of("FILE_TRANSFER_PROTOCOL")]
    assert len(naks) == 2
    for m, (seq, req) in zip(naks, [(42, 4), (78, 1)], strict=True):
        assert (m.target_system, m.target_component) == (HOST_SYSTEM, HOST_COMPONENT)
        head = struct.unpack_from("<HBBBBBBI", bytes(m.payload))
        assert head[:5] == (seq, 3, 129, 1, req)  # seq + 1, session, NAK, size 1, req_opcode
        assert m.payload[12] == 7  # ERR_UnknownCommand


def test_reboot_through_the_watchdog():
    host = Host()
    # the reset comes ~0.5 s after the ACK, then the bring-up (~0.3 s) before the boot info
    r = run([*at_rate(host), 300, host.command(mod.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1), 1000])
    assert r.acks(mod.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) == [mod.MAV_RESULT_ACCEPTED]
    assert [c for _, c in r.events.resets] == ["power-on", "watchdog"]
    first, second = r.of("RIG_BOOT_INFO")
    assert second.reset_cause & 8 and second.boot_count == first.boot_count + 1
    assert second.rate_hz == 1000  # a reboot goes back to the defaults (nothing was stored)


CAL_SAMPLES = 4000  # the calibration counts samples: it converges after ~2900 of a still unit


def test_calibration_converges_and_writes_the_offset_registers():
    host = Host()
    r = run([*at_rate(host), host.command(mod.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 0, 0, 1),
             CAL_SAMPLES * 1000 // RATE], accel_factory=(-2408, 1046, 1241))
    acks = r.acks(mod.MAV_CMD_PREFLIGHT_CALIBRATION)
    assert acks == [mod.MAV_RESULT_IN_PROGRESS, mod.MAV_RESULT_ACCEPTED]
    status = r.of("RIG_CAL_STATUS")
    assert status and [m.iteration for m in status] == list(range(1, len(status) + 1))
    assert status[-1].state == mod.RIG_CAL_CONVERGED
    # the registers now cancel the chip's bias: level and still reads (0, 0, 1 g)
    recs = r.at_rate("RIG_SAMPLE")
    # the core restarts with the result (~0.2 s without samples), then every record is sent
    tail = r.after_ack(mod.MAV_CMD_PREFLIGHT_CALIBRATION, "RIG_SAMPLE")[-200:]
    assert len(tail) == 200 and (np.diff([m.sample for m in tail]) == 1).all()
    acc = np.array([m.acc for m in tail], float).mean(axis=0)
    assert abs(acc[0]) < 16 and abs(acc[1]) < 16 and abs(acc[2] - 16384) < 16
    assert not any(m.flags & mod.RIG_SAMPLE_CALIBRATING for m in tail)
    assert any(m.flags & mod.RIG_SAMPLE_CALIBRATING for m in recs)


# --- injection ------------------------------------------------------------------------------


def motion(n, seed=0):
    """A little of everything: tilt, rotation rates, a push, noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    a = np.stack([0.8 * np.sin(2 * np.pi * 0.7 * t), 0.3 * np.cos(2 * np.pi * 1.3 * t),
                  G + 0.2 * np.sin(2 * np.pi * 2.1 * t)], axis=1)
    w = np.stack([0.3 * np.sin(2 * np.pi * 0.5 * t), -0.2 * np.sin(2 * np.pi * 0.9 * t),
                  0.1 * np.cos(2 * np.pi * 0.3 * t)], axis=1)
    a += rng.normal(0, 0.02, a.shape)
    w += rng.normal(0, 0.002, w.shape)
    return np.column_stack([a, w, np.full(n, 25.0)])


SWITCH = 300  # ms: a source switch restarts the core and is answered after it (~0.23 s)


def test_injection_gives_the_same_estimates_as_i2c():
    n = 1000
    period = 1000 // RATE  # ms: one injection per sample period
    stim = motion(SWITCH + n * period + 100)
    host = Host()
    # Switching the source restarts the core: both runs start from its initial state, and
    # every record after the switch's COMMAND_ACK comes from the restarted core.
    i2c = run([*at_rate(host), host.command(mod.MAV_CMD_RIG_SET_SOURCE, 0), stim, 50])
    assert i2c.at_rate("COMMAND_ACK")  # the switch came after the rate
    rec = i2c.after_ack(mod.MAV_CMD_RIG_SET_SOURCE, "RIG_SAMPLE")[:n]
    assert len(rec) == n and (np.diff([m.sample for m in rec]) == 1).all()
    # the same counts, injected once a sample period (at 1 kHz, parsing plus a record per
    # message does not fit in 1 ms: the firmware counts the messages it loses as overruns)
    host = Host()
    script = [*at_rate(host), host.command(mod.MAV_CMD_RIG_SET_SOURCE, 1), SWITCH]
    for k, m in enumerate(rec):
        script += [host.inject(k, m.acc, m.gyro, temp_out(25.0)), period]
    inj = run(script + [50])
    assert inj.acks(mod.MAV_CMD_RIG_SET_SOURCE) == [mod.MAV_RESULT_ACCEPTED]
    assert inj.at_rate("COMMAND_ACK")
    got = inj.after_ack(mod.MAV_CMD_RIG_SET_SOURCE, "RIG_SAMPLE")
    assert [m.sample for m in got] == list(range(n))
    assert inj.events.rx_lost == 0   # the firmware read every byte in time
    assert all(m.flags & mod.RIG_SAMPLE_INJECTED for m in got)
    assert not any(m.flags & mod.RIG_SAMPLE_OVERRUN for m in got)
    for g, m in zip(got, rec, strict=True):
        assert (g.acc, g.gyro) == (m.acc, m.gyro)
        assert (g.acc_f, g.vel, g.pos) == (m.acc_f, m.vel, m.pos), g.sample
        assert g.up == m.up, g.sample


def test_injection_applies_the_offset_registers_like_the_chip():
    """Calibration on injected counts: the firmware plays the chip's offset registers."""
    host = Host()
    bias = (-300, 200, 16384 + 150)   # accel counts at ±2 g, a level still unit
    gyro = (40, -24, 12)
    period = 1000 // RATE
    script = [*at_rate(host), host.command(mod.MAV_CMD_RIG_SET_SOURCE, 1), SWITCH,
              host.command(mod.MAV_CMD_PREFLIGHT_CALIBRATION, 0, 0, 0, 0, 1), period]
    rng = np.random.default_rng(1)
    for k in range(CAL_SAMPLES + 500):  # converged after ~2900
        acc = [int(b + rng.integers(-3, 4)) for b in bias]
        script += [host.inject(k, acc, gyro, temp_out(25.0)), period]
    r = run(script + [20])
    assert r.at_rate("COMMAND_ACK")
    assert r.acks(mod.MAV_CMD_PREFLIGHT_CALIBRATION) == [mod.MAV_RESULT_IN_PROGRESS,
                                                         mod.MAV_RESULT_ACCEPTED]
    # the core restarts with the result (the injections meanwhile are lost), then every
    # injection has its record up to the last
    n = CAL_SAMPLES + 500
    tail = r.after_ack(mod.MAV_CMD_PREFLIGHT_CALIBRATION, "RIG_SAMPLE")[-200:]
    assert [m.sample for m in tail] == list(range(n - 200, n))
    assert all(m.flags & mod.RIG_SAMPLE_INJECTED for m in tail)
    assert not any(m.flags & mod.RIG_SAMPLE_CALIBRATING for m in tail)
    acc = np.array([m.acc for m in tail], float).mean(axis=0)
    gyr = np.array([m.gyro for m in tail], float).mean(axis=0)
    assert abs(acc[0]) < 16 and abs(acc[1]) < 16 and abs(acc[2] - 16384) < 16
    assert np.abs(gyr).max() < 4


# --- overruns ------------------------------------------------------------------------------


def test_lost_injections_are_counted_and_flagged():
    """Three RIG_INJECT a millisecond is beyond the loop (parse, estimate, a record each): the
    messages the RX ring cannot hold are lost, and each gap in the indices is flagged on the
    next record and counted in RIG_TIMING.overruns, never silent."""
    host = Host()
    script = [*at_rate(host), host.command(mod.MAV_CMD_RIG_SET_SOURCE, 1), SWITCH]
    n = 1500
    for k in range(0, n, 3):
        script += [b"".join(host.inject(k + j, (k + j, 2, 16384), (4, 5, 6), 0)
                            for j in range(3)), 1]
    # back to the sensor for a RIG_TIMING; twice, as the parser may still be inside the
    # frame a lost byte cut short when the first arrives
    script += [20, host.command(mod.MAV_CMD_RIG_SET_SOURCE, 0), 20,
               host.command(mod.MAV_CMD_RIG_SET_SOURCE, 0), 1300]
    r = run(script)
    assert r.at_rate("COMMAND_ACK")
    got = [m for m in r.of("RIG_SAMPLE") if m.flags & mod.RIG_SAMPLE_INJECTED]
    idx = [m.sample for m in got]
    assert idx == sorted(idx) and len(idx) < n * 0.8  # the loop did fall behind
    for prev, m in zip(got, got[1:], strict=False):
        assert bool(m.flags & mod.RIG_SAMPLE_OVERRUN) == (m.sample != prev.sample + 1), m.sample
    lost = n - len(idx) - idx[0]  # injections before the first received are lost too
    if idx[-1] != n - 1:
        lost -= n - 1 - idx[-1]  # the tail was not lost: it never got a successor
    assert r.of("RIG_TIMING")[-1].overruns >= lost


def test_a_loop_that_cannot_keep_up_counts_and_flags_its_overruns():
    """At 1 kHz the loop keeps up (above); on a bus twice as slow (a slave stretching SCL: the
    read alone takes ~0.85 ms of the 1 ms period) it cannot. Every data-ready is then processed
    or counted as an overrun (one that came while a sample was in process), the records the
    loop has no time for are dropped and counted, each sample read late is flagged, and once
    the bus is fast again every sample has its record again."""
    host = Host()
    slow = F.KINDS["bus-slow"].id
    r = run([300, (slow, 2), 600, (slow, 0), 600,
             host.command(REQUEST_MESSAGE, mod.MAVLINK_MSG_ID_RIG_TIMING), 30])
    timing = r.after_ack(REQUEST_MESSAGE, "RIG_TIMING")[0]
    # the data-ready events from the first the firmware took (its debug pin's first rise:
    # before, it was still booting and not listening) to the request, at the start of ms 1500
    ints = r.events.int_cycles
    ints = ints[ints >= r.events.pin_cycles[r.events.pin_levels == 1][0] - 200]
    asked = np.count_nonzero(ints < 1500 * CYCLES_PER_SAMPLE)
    # it fell behind, and each data-ready that got no sample of its own is an overrun (those
    # that did, read late, are overruns too: the one data-ready waiting is read when it can be)
    assert 0 < asked - timing.samples <= timing.overruns
    assert timing.samples <= len(ints)
    # the samples come first: a late sample's record is dropped, and counted ("telemetry
    # behind"), so that a sample read late is flagged only after a gap
    recs = r.of("RIG_SAMPLE")
    idx = np.array([m.sample for m in recs if m.sample < timing.samples])
    flagged = np.array([bool(m.flags & mod.RIG_SAMPLE_OVERRUN) for m in recs
                        if m.sample < timing.samples])
    after_gap = np.concatenate([[False], np.diff(idx) != 1])
    assert not (flagged & ~after_gap).any()
    assert flagged.sum() <= timing.overruns
    missing = timing.samples - len(idx)
    assert missing > 100 and missing <= reported(r, DROPPED) <= missing + 3
    assert {m.severity for m in r.of("STATUSTEXT") if m.text.startswith(DROPPED)} == {
        mod.MAV_SEVERITY_INFO}
    # from 100 ms after the bus is fast again to the request (whose answer, a RIG_TIMING cut
    # short, divides): a record per sample, none late, but for one: at a record per sample the
    # loop is ~96 % busy, and the once-a-second messages (HEARTBEAT, SYS_STATUS) can push one
    # sample late, its record dropped and counted (above)
    later = [m for m in recs if timing.samples - 500 < m.sample < timing.samples - 20]
    assert (np.diff([m.sample for m in later]) - 1).sum() <= 1
    assert sum(bool(m.flags & mod.RIG_SAMPLE_OVERRUN) for m in later) <= 1
    assert not [t for t in r.texts() if "fault" in t]  # slow is not broken: every read ends
    # the loop sheds records, not the ground-station messages: up to that RIG_TIMING each cycle
    # of 1000 / GCS_HZ samples scheduled one of each kind, and all went but the last cycle's
    upto = r.msgs.index(timing)
    sent = sum(1 for m in r.msgs[:upto] if m.get_type() in GCS_KINDS)
    assert sent >= len(GCS_KINDS) * (timing.samples * GCS_HZ // 1000 - 1)
    assert reported(r, GCS_SKIPPED) == 0


NOISE_BYTES = b"\x55" * 12  # a millisecond of line noise: bytes that start no frame


def test_ground_station_messages_the_loop_has_no_turn_for_are_counted_and_said():
    """Line noise, 12 bytes a millisecond (~1k cycles a sample in the RX interrupt and the
    parser; under the receiver's pause, 64 in a 4 ms tick, but for the odd tick whose bytes the
    busy loop parses late), leaves the loop at 1 kHz no turn for most of the 10 Hz messages
    before they are due again. Each of those is skipped, counted and said once the report has
    a turn (after HEARTBEAT and RIG_TIMING, which go first: every second, every window, and no
    sample late for them); here once the noise stops."""
    r = run([300, *[NOISE_BYTES, 1] * 3000, 1500])
    at, times = 0, []  # a message's time: the sample index of the record before it
    for m in r.msgs:
        at = m.sample if m.get_type() == "RIG_SAMPLE" else at
        times.append(at)
    beats, windows = (np.array([t for m, t in zip(r.msgs, times, strict=True)
                                if m.get_type() == kind]) for kind in ("HEARTBEAT", "RIG_TIMING"))
    assert len(beats) >= 4 and np.diff(beats).max() < 1100
    assert len(windows) >= 4 and np.diff(windows).max() < 1100  # 1,024 samples each
    assert r.of("RIG_TIMING")[-1].overruns == 0
    said = [i for i, m in enumerate(r.msgs)
            if m.get_type() == "STATUSTEXT" and m.text.startswith(GCS_SKIPPED)]
    assert said
    # up to the last report each cycle of 1000 / GCS_HZ samples scheduled one of each kind;
    # those neither sent by then nor skipped are still pending (one of each kind at most)
    upto = said[-1]
    scheduled = len(GCS_KINDS) * (times[upto] * GCS_HZ // 1000 + 1)
    sent = sum(1 for m in r.msgs[:upto] if m.get_type() in GCS_KINDS)
    skipped = reported(r, GCS_SKIPPED)
    assert scheduled - sent - 2 * len(GCS_KINDS) <= skipped <= scheduled - sent
    assert skipped > len(GCS_KINDS) * 20  # most of the 3 s of noise's
    assert {r.msgs[i].severity for i in said} == {mod.MAV_SEVERITY_DEBUG}  # best-effort ones


def test_without_the_stream_the_reports_go_every_eighth_window():
    """In service (RIG_STREAM 0: `rig sim serve`) a console is not a log: the reports go every
    8th window (~8 s), their counts summed meanwhile; with the stream, every window. Here 100
    bytes of line noise every 0.5 s, each a pause of the receiver (WARNING: a link to look at)."""
    host = Host()
    reports = {}
    for stream in (0, 1):
        r = run([300, host.command(mod.MAV_CMD_RIG_STREAM, stream), 100,
                 *[b"\x55" * 100, 500] * 20, 1000])
        reports[stream] = [m for m in r.of("STATUSTEXT") if m.text.startswith("link noise")]
        assert {m.severity for m in reports[stream]} == {mod.MAV_SEVERITY_WARNING}
    paused = [int(m.text.split()[4]) for m in reports[0]]
    assert paused == [16]  # the bursts of the first 8 windows, in one
    assert len(reports[1]) >= 8


# --- EEPROM ----------------------------------------------------------------------------------


REC = 16  # record address in the EEPROM image (firmware/store.c)


def test_eeprom_round_trip_and_corrupt_or_old_records_are_ignored(tmp_path):
    host = Host()
    ee = tmp_path / "eeprom.bin"
    # KF_Q restarts the core: the next frame waits for its answer (~0.16 s)
    first = run([*at_rate(host), host.param_set("KF_Q", 100), 300, host.param_set("TLM_DIV", 3),
                 20, host.command(mod.MAV_CMD_PREFLIGHT_STORAGE, 1), 1500], eeprom=ee)
    assert [(m.param_id, m.param_value) for m in first.at_rate("PARAM_VALUE")] == [
        ("KF_Q", 100.0), ("TLM_DIV", 3.0)]
    assert first.acks(mod.MAV_CMD_PREFLIGHT_STORAGE) == [mod.MAV_RESULT_IN_PROGRESS,
                                                         mod.MAV_RESULT_ACCEPTED]
    image = bytearray(ee.read_bytes())
    assert image[REC:REC + 2] == b"RG"

    second = run([300, host.param_read("KF_Q"), host.param_read("TLM_DIV"), 20], eeprom=ee)
    boot = second.of("RIG_BOOT_INFO")[0]
    assert boot.eeprom_state == 0 and boot.boot_count == 2
    assert boot.rate_hz == RATE  # stored with the rest
    assert params_of(second) == {"KF_Q": 100.0, "TLM_DIV": 3.0}

    # a flipped bit in the body: corrupt, ignored (defaults), reported
    bad = bytearray(image)
    bad[REC + 9] ^= 0x04
    ee.write_bytes(bad)
    third = run([300, host.param_read("KF_Q"), 20], eeprom=ee)
    assert third.of("RIG_BOOT_INFO")[0].eeprom_state == 2
    assert params_of(third)["KF_Q"] != 100.0

    # another layout version with a valid CRC: old, ignored
    old = bytearray(image)
    old[REC + 2] ^= 0xFF
    length = struct.unpack_from("<H", old, REC + 5)[0]
    struct.pack_into("<H", old, REC + 7 + length, crc16_arc(old[REC:REC + 7 + length]))
    ee.write_bytes(old)
    fourth = run([300, host.param_read("KF_Q"), 20], eeprom=ee)
    assert fourth.of("RIG_BOOT_INFO")[0].eeprom_state == 3
    assert params_of(fourth)["KF_Q"] != 100.0

    # erase: the record is gone and the parameters are back to defaults
    ee.write_bytes(image)
    # (back to the defaults restarts the core: answered after it, ~0.2 s)
    fifth = run([300, host.command(mod.MAV_CMD_PREFLIGHT_STORAGE, 2), 300,
                 host.param_read("KF_Q"), 20], eeprom=ee)
    assert fifth.acks(mod.MAV_CMD_PREFLIGHT_STORAGE)[-1] == mod.MAV_RESULT_ACCEPTED
    assert params_of(fifth)["KF_Q"] != 100.0
    assert run([300], eeprom=ee).of("RIG_BOOT_INFO")[0].eeprom_state == 1  # boot: ~0.3 s


def crc16_arc(data: bytes) -> int:
    """avr-libc's _crc16_update (poly 0xA001, reflected), from 0xFFFF."""
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc
