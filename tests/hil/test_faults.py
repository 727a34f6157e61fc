"""Fault injection on the emulated Uno (issue 10, docs/faults.md): each fault of the harness
against the real firmware (build/firmware/ins.elf, or RIG_FIRMWARE_ELF), and what the host
makes of it. Detection times are measured in simulated time, from the fault's cycle in the
events file to the first report the firmware sent after it (the `tx` events place every
frame in simulated time, rig.sim.faults.message_cycles)."""

import json
import os
import re
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from rig import paths
from rig.mavlink import dialect, tlog
from rig.mavlink.link import HOST_COMPONENT, HOST_SYSTEM, Parser
from rig.procedures.run import RunOptions, run_profile
from rig.procedures.session import BOOT_S, still_profile
from rig.sim import CYCLES_PER_SAMPLE, Events, Harness, fw_elf
from rig.sim import faults as F
from rig.targets.base import Plan, Unit
from rig.targets.sim import SimTarget

pytestmark = [pytest.mark.hil, pytest.mark.sim_only]

ELF = Path(os.environ.get("RIG_FIRMWARE_ELF", paths.FIRMWARE_ELF))
G = 9.80665
STILL = (0.0, 0.0, G, 0.0, 0.0, 0.0, 25.0)
NOISE = (0.04, 0.04, 0.04, 0.001, 0.001, 0.001, 0.0)  # a noiseless chip would be "stuck"
BOOT = 300  # ms of still before any fault: firmware boot and sensor bring-up
DETECT_MS = 10.0  # the bound on sensor fault detection
mod = dialect.module()
FLAG_FAULT, FLAG_SATURATED, FLAG_STALE = (mod.RIG_SAMPLE_SENSOR_FAULT, mod.RIG_SAMPLE_SATURATED,
                                          mod.RIG_SAMPLE_STALE)


def still(n, seed=5):
    rng = np.random.default_rng(seed)
    return np.tile(STILL, (n, 1)) + rng.normal(size=(n, 7)) * NOISE


@dataclass
class Session:
    msgs: list
    cycles: np.ndarray  # per message: cycle by which the harness had handed it to the host
    events: Events
    stats: dict
    end: int  # cycle at which the stimulus ended (then data-ready stops, by design)
    uart: bytes = field(repr=False)

    def of(self, kind):
        return [m for m in self.msgs if m.get_type() == kind]

    def first_after(self, cycle, match):
        """(ms after cycle, message) of the first message matching after cycle, sent while the
        stimulus ran."""
        for m, c in zip(self.msgs, self.cycles, strict=True):
            if cycle < c <= self.end and match(m):
                return (c - cycle) / (CYCLES_PER_SAMPLE), m
        return None, None

    def fault_cycle(self, fid, value=None):
        return next(c for c, i, v in self.events.faults if i == fid and (value is None or
                                                                        v == value))


def session(script, **harness_args) -> Session:
    """Boot the firmware and play script: an int is that many noisy still samples, (id, value)
    a fault record, bytes go to the firmware's UART, arrays are samples."""
    k = n = 0
    with Harness(ELF, **harness_args) as h:
        h.capture_uart()
        for item in script:
            if isinstance(item, int):
                h.send_samples(still(item, seed=k))
                k, n = k + 1, n + item
            elif isinstance(item, tuple):
                h.send_fault(*item)
            elif isinstance(item, bytes | bytearray):
                h.send_uart(item)
            else:
                h.send_samples(item)
                n += len(item)
        h.end()
        events = h.wait()
        uart = h.uart_bytes
    parser = Parser()
    msgs = parser.feed(uart)
    cycles = np.array(F.message_cycles(msgs, events.tx))
    return Session(msgs, cycles, events, parser.stats.as_dict(), n * CYCLES_PER_SAMPLE, uart)


def kind(name):
    return F.KINDS[name].id


def is_fault_report(m):
    return ((m.get_type() == "STATUSTEXT" and m.text.startswith("MPU6050 fault"))
            or (m.get_type() == "RIG_SAMPLE" and m.flags & FLAG_FAULT)
            or (m.get_type() == "HEARTBEAT" and m.system_status == mod.MAV_STATE_CRITICAL))


DETECTED = {}  # fault name -> ms, printed at the end of the module (the closing note's table)


@pytest.fixture(scope="module", autouse=True)
def detection_table():
    yield
    if DETECTED:
        print("\nfault detection (simulated ms from the fault to the firmware's first report):")
        for name, ms in DETECTED.items():
            print(f"  {name:14s} {ms}")


# --- the harness applies each fault exactly (test firmware mpu_raw: raw counts out) ----------


def mpu_raw(script):
    """Run firmware/testfw/mpu_raw (DLPF_CFG 1, +-2 g, +-250 dps) on script items as
    session() takes them; its 'S' frames as (seq, 7 raw int16 counts) and the events."""
    config = b"C" + bytes([0, 1, 0, 0, 0]) + bytes(12)
    with Harness(fw_elf("mpu_raw")) as h:
        h.capture_uart()
        h.send_samples(still(1))
        h.send_uart(config)
        for k, item in enumerate(script):
            if isinstance(item, int):
                h.send_samples(still(item, seed=100 + k))
            else:
                h.send_fault(*item)
        h.end()
        events = h.wait()
    data, out, i = h.uart_bytes, [], 0
    while i + 3 <= len(data):
        kind_, n = data[i + 1], data[i + 2]
        if kind_ == ord("S"):
            p = data[i + 3 : i + 3 + n]
            out.append((struct.unpack("<H", p[:2])[0], struct.unpack(">7h", p[2:16])))
        i += 4 + n
    return out, events


def test_harness_freezes_saturates_steps_and_silences_exactly():
    ids = {n: kind(n) for n in ("stuck", "saturate", "temp-step", "int-stop")}
    frames, ev = mpu_raw([20, (ids["stuck"], 1.0), 10, (ids["stuck"], 0.0), 10,
                          (ids["saturate"], 32.0), 10, (ids["saturate"], 0.0), 30,
                          (ids["temp-step"], 15.0), 10, (ids["temp-step"], 0.0), 10,
                          (ids["int-stop"], 1.0), 10, (ids["int-stop"], 0.0), 10])
    at = {(i, v): c // CYCLES_PER_SAMPLE for c, i, v in ev.faults}
    ints = ev.int_cycles // CYCLES_PER_SAMPLE
    counts = dict(zip(ints, (c for _, c in frames), strict=False))  # sample -> counts

    def phase(fid, hold=10):
        on = at[(fid, max(v for i, v in at if i == fid))]
        return [counts[k] for k in range(on, on + hold) if k in counts]

    stuck = phase(ids["stuck"])
    assert len(stuck) == 10 and len(set(stuck)) == 1  # frozen, data-ready still comes
    assert stuck[0] == counts[at[(ids["stuck"], 1.0)] - 1]  # holding the last fresh sample
    assert max(c[0] for c in phase(ids["saturate"])) == 32767  # through the DLPF, clipped
    temp = phase(ids["temp-step"])
    before = counts[at[(ids["temp-step"], 15.0)] - 1][3]
    assert all(c[3] - before == 15 * 340 for c in temp)  # TEMP_OUT: 340 LSB per degree
    off = at[(ids["int-stop"], 1.0)], at[(ids["int-stop"], 0.0)]
    assert not ((ints >= off[0]) & (ints < off[1])).any()  # no data-ready while stopped
    assert (ints >= off[1]).sum() >= 9


def test_faulted_runs_are_deterministic():
    """Which bits flip and which bytes drop follow the record, not the host or the clock."""
    script = [BOOT, (kind("bit-errors"), 1e-3), (kind("drop-bytes"), 1e-3),
              (kind("garbage"), 50), 100]
    a, b = session(script), session(script)
    assert a.uart == b.uart and a.stats["crc_errors"] > 0


# --- sensor faults: detected within 10 ms, reported, recovered ------------------------------


@pytest.mark.parametrize("name, value, text", [
    ("nack", 1.0, "MPU6050 fault: I2C NACK"),
    ("bus-low", 1.0, "MPU6050 fault: I2C timeout"),
    ("int-stop", 1.0, "MPU6050 fault: no data-ready"),
    ("stuck", 1.0, "MPU6050 fault: stuck data"),
    ("temp-step", 15.0, "MPU6050 fault: temperature step"),  # +15 °C within 1 ms
])
def test_sensor_fault_is_detected_within_10ms_reported_and_recovered(name, value, text):
    fid = kind(name)
    s = session([BOOT, (fid, value), 900, (fid, 0.0), 600])  # a heartbeat falls inside
    start = s.fault_cycle(fid, value)
    ms, report = s.first_after(start, is_fault_report)
    DETECTED[name] = ms
    assert report is not None, f"{name}: the firmware never reported the fault"
    assert ms <= DETECT_MS, f"{name}: first report {report} after {ms} ms"
    texts = [m.text for m in s.of("STATUSTEXT")]
    assert any(t.startswith(text) for t in texts), texts
    _, critical = s.first_after(start, lambda m: m.get_type() == "HEARTBEAT"
                                and m.system_status == mod.MAV_STATE_CRITICAL)
    assert critical is not None, "the heartbeat never said CRITICAL"
    # recovered: the fault cleared, the firmware says so and samples are clean again
    clear = s.fault_cycle(fid, 0.0)
    _, back = s.first_after(clear, lambda m: m.get_type() == "STATUSTEXT"
                            and m.text == "MPU6050 recovered")
    assert back is not None, f"{name}: no recovery reported after the fault cleared: {texts}"
    tail = [m for m, c in zip(s.msgs, s.cycles, strict=True)
            if c > s.cycles[s.msgs.index(back)] and m.get_type() == "RIG_SAMPLE"]
    assert len(tail) > 50 and not any(m.flags & FLAG_FAULT for m in tail)


@pytest.mark.parametrize("rate", [100, 250])
def test_a_missing_data_ready_is_declared_two_and_a_half_periods_after_the_last(rate):
    """The data-ready deadline is in sample periods at every rate, on the Timer1 alarm: not
    before two data-readies are missed, not later than the read and the report after that."""
    host = mod.MAVLink(None, HOST_SYSTEM, HOST_COMPONENT)
    rate_set = mod.MAVLink_param_set_message(1, 1, b"RATE_HZ", float(rate),
                                             mod.MAV_PARAM_TYPE_REAL32).pack(host)
    fid = kind("int-stop")
    s = session([rate_set, 800, (fid, 1.0), 200])  # the rate is applied by ~500 ms
    ints = s.events.int_cycles
    last = ints[ints < s.fault_cycle(fid)][-1]
    ms, report = s.first_after(last, is_fault_report)
    assert report is not None and report.get_type() == "STATUSTEXT"
    assert 2.5 * 1000 / rate <= ms <= 2.5 * 1000 / rate + 3, ms


def test_stuck_data_is_flagged_stale_from_the_second_repeat():
    fid = kind("stuck")
    s = session([BOOT, (fid, 1.0), 50])
    ms, rec = s.first_after(s.fault_cycle(fid), lambda m: m.get_type() == "RIG_SAMPLE"
                            and m.flags & FLAG_STALE)
    assert rec is not None and ms <= DETECT_MS
    frozen = [m for m in s.of("RIG_SAMPLE") if m.flags & FLAG_STALE]
    assert len({tuple(m.acc) + tuple(m.gyro) for m in frozen}) == 1


def test_saturation_is_flagged_within_10ms():
    fid = kind("saturate")
    s = session([BOOT, (fid, 32.0), 100, (fid, 0.0), 100])
    ms, rec = s.first_after(s.fault_cycle(fid, 32.0), lambda m: m.get_type() == "RIG_SAMPLE"
                            and m.flags & FLAG_SATURATED)
    DETECTED["saturate"] = ms
    assert rec is not None and ms <= DETECT_MS
    assert max(rec.acc) == 32767  # full scale, all axes pushed up
    late = [m for m, c in zip(s.msgs, s.cycles, strict=True) if m.get_type() == "RIG_SAMPLE"
            and c > s.fault_cycle(fid, 0.0) + 50 * CYCLES_PER_SAMPLE]
    assert late and not any(m.flags & FLAG_SATURATED for m in late)


def test_clone_who_am_i_is_reported_at_boot_and_the_clone_works():
    s = session([(kind("clone-whoami"), 0x98), BOOT, 200])
    genuine = session([BOOT, 200])
    boot = s.of("RIG_BOOT_INFO")[0]
    assert boot.who_am_i == 0x98
    assert "MPU6050 WHO_AM_I 0x98, expected 0x68" in [m.text for m in s.of("STATUSTEXT")]
    # it streams like the genuine chip (the warning at boot shifts it by a few samples)
    assert len(s.of("RIG_SAMPLE")) >= 0.9 * len(genuine.of("RIG_SAMPLE")) > 0
    assert not any(m.flags & FLAG_FAULT for m in s.of("RIG_SAMPLE"))


def test_a_slow_temperature_drift_is_no_fault():
    """The temperature check is a step beyond 2 °C from the last plausible reading: the die
    warming by 20 °C over a second (far faster than it can) passes."""
    ramp = still(1000)
    ramp[:, 6] += np.linspace(0.0, 20.0, len(ramp))
    s = session([BOOT, ramp])
    sent = [m for m, c in zip(s.msgs, s.cycles, strict=True) if c <= s.end]  # then INT stops
    assert sum(m.get_type() == "RIG_SAMPLE" for m in sent) > 500
    assert not any(is_fault_report(m) for m in sent)


# --- link faults: corrupted frames rejected, lost frames counted exactly --------------------


@pytest.fixture(scope="module")
def clean():
    """The same session without a fault: link faults act after the firmware, so it sent
    exactly these frames in the faulted runs too."""
    return session([BOOT, 400])


@pytest.mark.parametrize("fault", [("bit-errors", 1e-4), ("drop-bytes", 0.002),
                                   ("garbage", 300)])
def test_link_fault_frames_rejected_and_losses_counted_exactly(clean, fault):
    name, value = fault
    s = session([BOOT, (kind(name), value), 400])
    sent = [bytes(m.get_msgbuf()) for m in clean.msgs]
    accepted = [bytes(m.get_msgbuf()) for m in s.msgs]
    assert all(b in sent for b in accepted), "a damaged frame was accepted"
    # sequence numbers count every frame lost before the last one received (one lost after
    # it has no successor to show the gap)
    last = sent.index(accepted[-1])
    assert s.stats["lost"] == last + 1 - s.stats["frames"]
    if name == "garbage":  # between frames it damages none: all of it is discarded
        assert s.stats["bytes_discarded"] >= value
    else:
        assert s.stats["frames"] < clean.stats["frames"] and s.stats["bytes_discarded"] > 0


def test_bit_errors_flip_the_expected_share_of_bits(clean):
    s = session([BOOT, (kind("bit-errors"), 1e-3), 400])
    n = min(len(s.uart), len(clean.uart))
    start = clean.events.tx[np.searchsorted(clean.events.tx[:, 0], BOOT * CYCLES_PER_SAMPLE)][1]
    a = np.frombuffer(clean.uart[start:n], np.uint8)
    b = np.frombuffer(s.uart[start:n], np.uint8)
    flipped = np.unpackbits(a ^ b).sum()
    assert s.uart[:start] == clean.uart[:start]  # nothing before the fault
    assert flipped == pytest.approx(1e-3 * 8 * len(a), rel=0.25)


def test_a_flood_to_the_firmware_loses_no_sample_and_it_still_answers():
    """5000 random bytes at line rate (50 ms): parsing them all would take over half of the
    CPU at 1 kHz; the firmware pauses its receiver on noise (the bytes are lost in the USART,
    as on the chip), keeps every sample, answers once the line is quiet and says so."""
    host = mod.MAVLink(None, HOST_SYSTEM, HOST_COMPONENT)
    ask = mod.MAVLink_param_request_read_message(1, 1, b"RATE_HZ", -1).pack(host)
    s = session([BOOT, (kind("flood"), 5000), 100, ask, 1200])
    ref = session([BOOT, 100, ask, 1200])
    assert len(s.events.resets) == 1 and s.events.crash is None
    assert [m.param_id for m in s.of("PARAM_VALUE")] == ["RATE_HZ"]
    # every sample processed (records may be dropped under load, and are counted)
    assert s.of("RIG_SAMPLE")[-1].sample == ref.of("RIG_SAMPLE")[-1].sample
    assert len(s.of("RIG_SAMPLE")) >= 0.9 * len(ref.of("RIG_SAMPLE"))
    # at least three quarters never read: each pause lets in what the RX ring and the noise
    # limit take, and what comes while the loop gets to the parser (5,000 - 3,880 = 160 bytes
    # for each of 7 pauses at this writing; the code layout alone moved it from 4,009)
    assert s.events.rx_lost > 0.75 * 5000 and ref.events.rx_lost == 0
    assert any(m.text.startswith("link noise: receiver paused") for m in s.of("STATUSTEXT"))


# --- board faults: resets detected and kept apart, EEPROM corruption ------------------------


@pytest.mark.parametrize("name, cause, mcusr", [("wdt-reset", "watchdog", 0x08),
                                                ("ext-reset", "external", 0x02),
                                                ("brownout", "brown-out", 0x04)])
def test_reset_fault_restarts_the_firmware_with_its_cause(name, cause, mcusr):
    s = session([BOOT, (kind(name), 1.0), BOOT])
    at = s.fault_cycle(kind(name))
    assert [c for _, c in s.events.resets] == ["power-on", cause]
    assert at <= s.events.resets[1][0] < at + 100  # at the sample boundary, deterministic
    boots = s.of("RIG_BOOT_INFO")
    assert [b.reset_cause for b in boots] == [0x01, mcusr]
    assert boots[1].boot_count == boots[0].boot_count + 1
    assert boots[1].get_seq() <= 2  # sequence numbers start again


def test_eeprom_corruption_before_boot_is_found(tmp_path):
    host = mod.MAVLink(None, HOST_SYSTEM, HOST_COMPONENT)
    store = mod.MAVLink_command_long_message(1, 1, mod.MAV_CMD_PREFLIGHT_STORAGE, 0, 1,
                                             0, 0, 0, 0, 0, 0).pack(host)
    ee = tmp_path / "eeprom.bin"
    session([BOOT, store, 1500], eeprom=ee)
    image = ee.read_bytes()
    good = session([BOOT], eeprom=ee)
    assert good.of("RIG_BOOT_INFO")[0].eeprom_state == 0
    ee.write_bytes(image)
    bad = session([(kind("eeprom-corrupt"), 4.0), BOOT], eeprom=ee)
    assert bad.of("RIG_BOOT_INFO")[0].eeprom_state == 2
    assert ee.read_bytes() != image  # the corrupted image is what the unit now holds


# --- the host: a faulted run ends with an error naming the fault, nothing lost --------------


def run(faults, seconds=1.0, tlog=None, calibrate=False):
    opts = RunOptions(still_profile(seconds), faults=faults, calibrate=calibrate,
                             tlog=tlog)
    return run_profile(SimTarget(ELF), opts)


def test_a_sensor_fault_ends_the_run_with_an_error_naming_it(tmp_path):
    tlog = tmp_path / "run.tlog"
    result = run(["nack@0.5-0.7"], tlog=tlog)
    assert result.error and result.error.startswith(
        "fault nack@0.5-0.7: the firmware reported 'MPU6050 fault: I2C NACK'")
    block = result.metrics["faults"]
    assert block[0]["name"] == "nack" and block[0]["applied_s"] == pytest.approx([0.5, 0.7])
    json.dumps(result.metrics)  # the partial metrics are writable as they are
    after = F.message_cycles(result.capture.messages, result.capture.events.tx)
    clear = result.capture.events.faults[-1][0]
    assert sum(c > clear and m.get_type() == "RIG_SAMPLE"
               for m, c in zip(result.capture.messages, after, strict=True)) > 50  # not cut short
    frames = Parser().feed(_tlog_frames(tlog))
    assert len(frames) == len(result.capture.messages)


def _tlog_frames(path) -> bytes:
    """The raw frames of a .tlog, back to back."""
    return b"".join(frame for _, frame in tlog.records(path.read_bytes()))


@pytest.mark.parametrize("spec, says", [
    ("clone-whoami:0x98", "the firmware reported 'MPU6050 WHO_AM_I 0x98, expected 0x68'"),
    ("saturate@0.5-0.6", "the firmware reported saturated samples (RIG_SAMPLE flag)"),
    ("temp-step@0.5:+15", "the firmware reported 'MPU6050 fault: temperature step'"),
])
def test_every_sensor_fault_ends_the_run_naming_it(spec, says):
    result = run([spec], seconds=0.8)
    timed = re.fullmatch(rf"fault {re.escape(spec)}: {re.escape(says)}"
                         r"(?:, (\d+\.\d) ms after it began)?", result.error)
    assert timed, result.error
    if spec != "clone-whoami:0x98":  # before boot: no time to tell
        assert 0 < float(timed[1]) <= 10  # issue 10's bound, from the events file's cycles


def test_a_corrupted_calibration_record_ends_the_run_naming_it():
    """The calibrated unit's EEPROM (a record) with bits flipped before boot."""
    result = run(["eeprom-corrupt"], seconds=0.5, calibrate=True)
    assert result.error == ("fault eeprom-corrupt: the firmware found its EEPROM record "
                            "corrupt and booted with defaults")
    assert result.capture.of_type("RIG_BOOT_INFO")[0].eeprom_state == 2


def test_faults_combine_and_each_is_named():
    result = run(["stuck@0.3-0.5", "bit-errors@0:1e-5", "nack@0.6"])
    parts = result.error.split("; ")
    assert parts[0].startswith("fault stuck@0.3-0.5: the firmware reported 'MPU6050 fault: "
                               "stuck data', ")
    # the chip is gone while the firmware may still be re-initialising it: NACK or no answer
    assert parts[1].startswith("fault nack@0.6: the firmware reported 'MPU6050 fault: ")
    assert len(parts) == 2  # the bit errors were tolerable: counted in `link`, no error
    assert [f["name"] for f in result.metrics["faults"]] == ["stuck", "bit-errors", "nack"]


def test_a_reset_mid_run_is_reported_and_never_merged():
    result = run(["wdt-reset@0.5"])
    assert "fault wdt-reset@0.5: the firmware restarted" in result.error
    assert "reset cause watchdog" in result.error
    assert "the firmware restarted during the run" in result.error
    cap = result.capture
    stim = cap.sample_stim
    assert (stim[stim >= 0] < (0.5 + BOOT_S) * 1000 + 1).all()
    assert (stim < 0).sum() > 100  # the samples after the restart, kept apart
    assert cap.link["lost"] <= 2  # the restart's sequence jump is no loss


def test_tolerable_link_loss_completes_and_says_how_much():
    result = run(["bit-errors@0.2:2e-5"])
    assert result.error is None
    link = result.metrics["link"]
    assert link["crc_errors"] > 0 and 0 < link["lost"] <= 0.05 * link["frames"]
    # the sample records among the frames lost, counted against those due
    samples = result.metrics["samples"]
    assert 0 < samples["lost"] == samples["due"] - samples["received"] <= link["lost"]
    said = result.metrics["faults"][0]
    assert said["frames_lost"] == link["lost"] and said["frames_rejected"] >= link["crc_errors"]


def test_intolerable_link_loss_ends_the_run_with_the_share_lost():
    result = run(["drop-bytes@0.2:0.01"])
    assert result.error and result.error.startswith("fault drop-bytes@0.2:0.01: ")
    assert "frames lost" in result.error and "beyond the 5% a run tolerates" in result.error


def test_rig_run_exits_1_naming_the_fault_and_writes_json_and_tlog(tmp_path):
    profile = tmp_path / "short.toml"
    profile.write_text('name = "short"\n[[segments]]\ntype = "still"\nduration = 1.0\n')
    out, tlog = tmp_path / "m.json", tmp_path / "r.tlog"
    proc = subprocess.run([sys.executable, "-m", "rig", "run", str(profile), "--no-calibrate",
                           "--firmware", str(ELF), "--fault", "stuck@0.4", "--json", str(out),
                           "--tlog", str(tlog)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "rig: fault stuck@0.4: the firmware reported 'MPU6050 fault: stuck data'" in \
        proc.stderr
    metrics = json.loads(out.read_text())
    assert metrics["faults"][0]["spec"] == "stuck@0.4"
    assert Parser().feed(_tlog_frames(tlog))


# --- bench: a port unplugged mid-run -----------------------------------------------------------


def test_a_closed_pty_mid_run_is_a_clear_error_and_the_log_is_complete(tmp_path):
    """The bench path (SerialTarget, injection) against the emulator on a pty, paced at real
    time; killing the emulator closes the pty as pulling the cable would."""
    from rig.targets.board import SerialTarget

    with Harness(ELF, uart="pty", realtime=True) as h:
        def feed():
            for i in range(100):
                h.send_samples(still(100, seed=i))

        threading.Thread(target=feed, daemon=True).start()
        target = SerialTarget(h.url, firmware=ELF)
        tlog = tmp_path / "bench.tlog"

        def unplug():  # once the run is well under way, whatever the machine's speed
            while not (tlog.exists() and tlog.stat().st_size > 300 * 71):
                time.sleep(0.01)
            h._proc.kill()
        threading.Thread(target=unplug, daemon=True).start()
        try:
            capture = target.execute(Plan(still_profile(5.0)), Unit(), tlog=tlog)
        finally:
            target.close()
    assert capture.error and capture.error.startswith("link closed by the other end")
    assert "unplugged" in capture.error
    assert len(capture.of_type("RIG_SAMPLE")) > 200
    logged = Parser().feed(_tlog_frames(tlog))
    assert [m.get_msgbuf() for m in logged] == [m.get_msgbuf() for m in capture.messages]
