"""Any firmware on the emulated Uno: boot it in the harness, feed it a profile, read what it
sends as its description says (text lines, standard MAVLink, variables from its memory) and
judge that against the profile's truth in the metrics JSON (docs/any-firmware.md).

Output latency is cycle-exact: from the data-ready of the newest sample the chip had latched
when the firmware wrote the first byte of a line or frame, to the end of the stop bit of its
last byte (the harness logs both: `sample` and `txb` events).
"""

from __future__ import annotations

import struct
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig import RigError, analysis
from rig.analysis import chip
from rig.model import description as describe
from rig.model import imu, motion
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.sim import Harness
from rig.sim.probes import Elf, Probe, Variable
from rig.targets.base import CYCLES_PER_SAMPLE, concat_truth

CPU_HZ = 16_000_000
APP_FLASH = 32256
"""The Uno's application flash, below Optiboot's 512 B."""
EM_AVR = 83
AVR5 = 5  # e_flags architecture of the ATmega328P (avr5)
DISCOVER_S = 5.0
"""Simulated seconds a firmware without a description runs so that rig can say what it sends."""
LAG_MAX_MS = 500
ANGLE_KEYS = ("tilt_err_still_deg", "tilt_err_peak_deg", "tilt_err_steady_deg",
              "yaw_err_peak_deg", "yaw_err_steady_deg")
STEADY_SKIP_S = 1.0


@dataclass
class Output:
    """One line or frame the firmware sent."""

    first: int  # cycle at which its first byte was written to UDR
    end: int  # cycle at which its last byte's stop bit ends
    values: dict = field(default_factory=dict)
    kind: str = "line"  # "line" or a MAVLink message name


# --- the firmware file -----------------------------------------------------------------------

def _hex_records(path: Path) -> list[tuple[int, bytes]]:
    """(address, data) of an Intel HEX's data records; RigError for a broken file."""
    out, base = [], 0
    for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        try:
            raw = bytes.fromhex(line[1:]) if line[0] == ":" else None
        except ValueError:
            raw = None
        if raw is None or len(raw) < 5 or len(raw) != 5 + raw[0] or sum(raw) & 0xFF:
            raise RigError(f"{path} line {n} is not an Intel HEX record (or its checksum is "
                           "wrong); export the image again")
        kind, addr, data = raw[3], raw[1] << 8 | raw[2], raw[4:-1]
        if kind == 0:
            out.append((base + addr, data))
        elif kind == 1:
            break
        elif kind == 2:
            base = (data[0] << 8 | data[1]) << 4
        elif kind == 4:
            base = (data[0] << 8 | data[1]) << 16
    return out


def firmware_elf(path: Path, workdir: Path) -> tuple[Path, bool]:
    """An ELF the harness can run, and whether it has symbols. An Intel HEX becomes a
    one-section ELF (avr-objcopy); an ELF is checked to be an ATmega328P program that fits."""
    path = Path(path)
    if not path.is_file():
        raise RigError(f"firmware {path} does not exist; give the path of its .elf or .hex")
    head = path.read_bytes()[:64]
    if head[:4] == b"\x7fELF":
        machine = struct.unpack_from("<H", head, 18)[0]
        if machine != EM_AVR:
            raise RigError(f"{path} is an ELF for another machine (e_machine {machine}), not "
                           "the Uno's AVR; build it for the Uno (avr-gcc -mmcu=atmega328p, or "
                           "board Arduino Uno)")
        flags = struct.unpack_from("<I", head, 36)[0]
        if flags & 0x7F != AVR5:
            raise RigError(f"{path} is built for another AVR (architecture avr{flags & 0x7F}), "
                           "not the Uno's ATmega328P (avr5); build it with -mmcu=atmega328p")
        size = _elf_flash_size(path)
        if size > APP_FLASH:
            raise RigError(f"{path} takes {size} B of flash, past the {APP_FLASH} B a Uno has "
                           "below its bootloader; make it smaller")
        return path, True
    if head[:1] == b":":
        records = _hex_records(path)
        if not records:
            raise RigError(f"{path} holds no data; export the compiled binary again")
        end = max(a + len(d) for a, d in records)
        if end > APP_FLASH:
            raise RigError(f"{path} reaches flash address {end:#x}, past the {APP_FLASH} B a "
                           "Uno has below its bootloader: it does not fit (export it without "
                           "the bootloader)")
        elf = workdir / (path.stem + ".hex.elf")
        r = subprocess.run(["avr-objcopy", "-I", "ihex", "-O", "elf32-avr",
                            "--rename-section", ".sec1=.text,contents,alloc,load,readonly,code",
                            str(path), str(elf)], capture_output=True, text=True)
        if r.returncode != 0:
            raise RigError(f"avr-objcopy could not read {path} as Intel HEX: "
                           f"{r.stderr.strip()}")
        return elf, False
    raise RigError(f"{path} is neither an ELF nor an Intel HEX; give the .elf or .hex the "
                   "build made")


def _elf_flash_size(path: Path) -> int:
    from elftools.elf.elffile import ELFFile
    with open(path, "rb") as f:
        elf = ELFFile(f)
        return sum(s["sh_size"] for s in elf.iter_sections()
                   if s.name in (".text", ".data"))


def is_ours(elf: Path) -> bool:
    """Our INS firmware (its boot info symbol), read through its own protocol by default."""
    from elftools.elf.elffile import ELFFile
    from elftools.elf.sections import SymbolTableSection
    if Path(elf).read_bytes()[:4] != b"\x7fELF":
        return False
    with open(elf, "rb") as f:
        for s in ELFFile(f).iter_sections():
            if isinstance(s, SymbolTableSection) and s.get_symbol_by_name("boot_send_info"):
                return True
    return False


# --- reading what it sends -------------------------------------------------------------------

def parse_line(line: str, desc: describe.Description) -> dict | None:
    """A text line's values by column name, or None if it does not parse into the columns."""
    fields = line.split(desc.separator) if desc.separator else line.split()
    try:
        values = [float(f) for f in fields]
    except ValueError:
        return None
    if len(values) != len(desc.columns):
        return None
    return dict(zip(desc.columns, values, strict=True))


def text_outputs(data: bytes, tx: np.ndarray, desc: describe.Description) -> tuple[list, int]:
    """The lines that parse into the description's columns, and how many did not."""
    outputs, bad, start = [], 0, 0
    while (nl := data.find(b"\n", start)) >= 0:
        line = data[start:nl].decode("ascii", errors="replace").strip()
        first, last = start, nl
        start = nl + 1
        if not line:
            continue
        values = parse_line(line, desc)
        if values is None or last >= len(tx):
            bad += 1
            continue
        outputs.append(Output(int(tx[first, 0]), int(tx[last, 1]), values))
    return outputs, bad


def _mavlink():
    from pymavlink.dialects.v20 import common
    return common.MAVLink(None)


def mavlink_outputs(data: bytes, tx: np.ndarray) -> tuple[list, int]:
    """Every valid MAVLink 1 or 2 frame of common.xml, and the bytes outside frames."""
    mav, out, i, stray = _mavlink(), [], 0, 0
    while i < len(data):
        magic = data[i]
        if magic == 0xFD and i + 3 <= len(data):
            n = 12 + data[i + 1] + (13 if data[i + 2] & 1 else 0)
        elif magic == 0xFE and i + 2 <= len(data):
            n = 8 + data[i + 1]
        else:
            i, stray = i + 1, stray + 1
            continue
        try:
            msg = mav.decode(bytearray(data[i:i + n]))
        except Exception:  # pymavlink raises its own and struct errors for a bad frame
            i, stray = i + 1, stray + 1
            continue
        last = i + n - 1
        if last < len(tx):
            out.append(Output(int(tx[i, 0]), int(tx[last, 1]), msg.to_dict(), msg.get_type()))
        i += n
    return out, stray


def _value(values: dict, f: describe.Field | None):
    if f is None or f.name not in values:
        return None
    v = values[f.name]
    return -v if f.negate else v


def roll_pitch(values: dict, kind: str, desc: describe.Description) -> tuple | None:
    """Roll and pitch (rad) of one output (a text line's values or a MAVLink message's
    fields), or None if it has no attitude the description names."""
    if kind == "ATTITUDE_QUATERNION":
        q = np.array([values[k] for k in ("q1", "q2", "q3", "q4")])
    elif kind == "line" and desc.quaternion:
        q = np.array([_value(values, f) for f in desc.quaternion])
    elif kind in ("line", "ATTITUDE"):
        roll, pitch = _value(values, desc.roll), _value(values, desc.pitch)
        if roll is None or pitch is None:
            return None
        if desc.radians or desc.protocol == "mavlink":
            return roll, pitch
        return np.radians(roll), np.radians(pitch)
    else:
        return None
    roll, pitch, _ = motion.euler_from_quat(q / np.linalg.norm(q))
    return roll, pitch


def yaw_of(values: dict, kind: str, desc: describe.Description) -> float | None:
    """Yaw (rad) of one output where the description declares it, else None: right-handed
    about the sensor's z as roll and pitch are about x and y."""
    if desc.yaw is None or kind not in ("line", "ATTITUDE"):
        return None
    yaw = _value(values, desc.yaw)
    if yaw is None or desc.radians or desc.protocol == "mavlink":
        return yaw
    return float(np.radians(yaw))


def position(values: dict, kind: str, desc: describe.Description) -> tuple | None:
    """Position (m) of one output in the navigation frame (x along the rail, z up), or None:
    text columns as named, LOCAL_POSITION_NED turned from north-east-down (x, -y, -z)."""
    if kind == "LOCAL_POSITION_NED":
        return values["x"], -values["y"], -values["z"]
    if kind == "line" and desc.position:
        return tuple(_value(values, f) for f in desc.position)
    return None


def _rows(outputs: list, desc: describe.Description, read, width: int) -> tuple[np.ndarray, list]:
    """(N, width) of what `read` finds in each output, and the outputs it found it in."""
    found = [(row, o) for o in outputs if (row := read(o.values, o.kind, desc)) is not None]
    return np.array([r for r, _ in found], float).reshape(-1, width), [o for _, o in found]


def positions(outputs: list, desc: describe.Description) -> tuple[np.ndarray, list]:
    """(N, 3) positions (m) and the outputs they came from."""
    return _rows(outputs, desc, position, 3)


def attitude(outputs: list, desc: describe.Description) -> tuple[np.ndarray, list]:
    """(N, 3) roll, pitch and yaw in radians (yaw NaN where the description declares none)
    and the outputs they came from."""
    def read(values, kind, d):
        rp = roll_pitch(values, kind, d)
        if rp is None:
            return None
        yaw = yaw_of(values, kind, d)
        return (*rp, np.nan if yaw is None else yaw)
    return _rows(outputs, desc, read, 3)


def up_of(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Up in sensor axes for Z-Y-X roll and pitch (MAVLink's ATTITUDE convention; a flat
    sensor reads +1 g on z): what an accelerometer's atan2(ay, az), atan2(-ax, ...) gives."""
    return np.stack([-np.sin(pitch), np.sin(roll) * np.cos(pitch),
                     np.cos(roll) * np.cos(pitch)], axis=-1)


# --- running ---------------------------------------------------------------------------------

@dataclass
class Session:
    data: bytes
    events: object
    truth: motion.Truth
    input_accel: np.ndarray
    input_gyro: np.ndarray
    accel_factory: tuple
    probe_records: list | None
    wall_s: float
    error: str | None


def session(elf: Path, profile: motion.Profile, seed: int, preset: str, sends=(),
            probes=()) -> Session:
    """One emulated run of `elf` through the profile from power-on."""
    sensor = imu.Sensor(preset, seed)
    truth_parts, accel, gyro = [], [], []
    sends = sorted(sends, key=lambda s: s.at_s)
    started = time.monotonic()

    def produce(harness):
        pending = list(sends)
        for truth, inputs in sensor.stream(profile, chunk=50):
            stim = inputs.stimulus()
            idx = truth.index
            cut = 0
            while pending and pending[0].at_s * INTERNAL_RATE_HZ <= idx[-1]:
                k = int(np.searchsorted(idx, pending[0].at_s * INTERNAL_RATE_HZ))
                if k > cut:
                    harness.send_samples(stim[cut:k])
                    cut = k
                harness.send_uart(pending.pop(0).data)
            harness.send_samples(stim[cut:])
            truth_parts.append(truth)
            accel.append(inputs.accel)
            gyro.append(inputs.gyro)
        harness.end()

    error = None
    with Harness(elf, accel_factory=sensor.chip.accel_factory_offsets, tx_bytes=True,
                 probes=probes) as h:
        h.capture_uart()
        producer = threading.Thread(target=produce, args=(h,), name="rig-foreign", daemon=True)
        producer.start()
        try:
            # lockstep: the run ends with the stimulus whatever the firmware does; this bounds
            # only a harness that stopped (the emulator runs at a third of real time or more)
            events = h.wait(timeout=max(120.0, 30 * profile.duration))
        except RigError as e:
            events, error = h.events, str(e)
        producer.join(timeout=10)
        data, records = h.uart_bytes, h.probe_records
    return Session(data, events, concat_truth(truth_parts),
                   np.concatenate(accel) if accel else np.zeros((0, 3)),
                   np.concatenate(gyro) if gyro else np.zeros((0, 3)),
                   sensor.chip.accel_factory_offsets, records,
                   time.monotonic() - started, error)


PORT_ADDR = {"B": 0x25, "C": 0x28, "D": 0x2B}
"""Data-space address of PORTB, PORTC, PORTD: what a sample pin's probe copies (any image, a
HEX too: no symbol needed)."""


def _probes(elf: Path, has_symbols: bool, desc: describe.Description) -> list:
    """The description's [probes] as one probe every 10 ms of simulated time, and its
    sample_pin's edges as another (last)."""
    out = []
    if desc.probes:
        if not has_symbols:
            raise RigError(f"{elf} is an Intel HEX, which has no symbols for [probes]; give "
                           f"the ELF the build made, or remove [probes] from {desc.source}")
        image = Elf(elf)
        out.append(Probe(f"every:{10 * CYCLES_PER_SAMPLE}",
                         [image.variable(symbol) for symbol in desc.probes.values()]))
    if desc.sample_pin:
        port = desc.sample_pin[0]
        out.append(Probe(f"edge:{desc.sample_pin}",
                         [Variable(f"PORT{port}", PORT_ADDR[port], np.dtype("u1"))]))
    return out


def compute_latency(edges: np.ndarray, latched: np.ndarray) -> dict:
    """latency.compute_cycles_* and p99_us from a sample pin: each edge (the firmware toggles
    the pin once per sample processed) against the data-ready of the newest sample latched
    before it. Edges before the first sample (the firmware's setup) do not count."""
    j = np.searchsorted(latched, edges, side="right") - 1
    cycles = (edges[j >= 0] - latched[j[j >= 0]]).astype(np.int64)
    p99 = analysis.percentile(cycles, 99)
    return {"compute_cycles_p50": analysis.percentile(cycles, 50),
            "compute_cycles_p99": p99,
            "compute_cycles_max": float(cycles.max()) if cycles.size else None,
            "p99_us": None if p99 is None else p99 * 1e6 / CPU_HZ}


def discover(elf: Path, source: Path, seed: int, preset: str) -> str:
    """What a firmware without a description sent in its first seconds, and how to describe
    it: the sentence of the error that asks for a description."""
    still = motion.from_dict({"segments": [{"type": "still", "duration": DISCOVER_S}]},
                             name="discover")
    s = session(elf, still, seed, preset)
    what, hint = seen(s.data, s.events.tx_bytes if s.events else np.zeros((0, 2)))
    return (f"{source} has no description: in {DISCOVER_S:g} s it sent {what}; "
            f"{len(s.data)} bytes from the UART; write a description ([output] {hint}, see "
            f"docs/any-firmware.md) and pass it with --describe FILE.toml")


def seen(data: bytes, tx: np.ndarray) -> tuple[str, str]:
    """What a firmware sent, in words, and the [output] keys that would read it."""
    frames, _ = mavlink_outputs(data, tx)
    lines = [ln for ln in data.split(b"\n") if ln.strip()]
    if frames:
        kinds = {}
        for f in frames:
            kinds[f.kind] = kinds.get(f.kind, 0) + 1
        listed = ", ".join(f"{k} x{n}" for k, n in sorted(kinds.items()))
        return f"MAVLink ({listed})", 'protocol = "mavlink"'
    if lines:
        return (f"{len(lines)} text lines, the last {lines[-1][:60].decode(errors='replace')!r}",
                'protocol = "text", separator, columns = [...], roll and pitch')
    return "no MAVLink and no text lines", 'protocol, and [[send]] if it waits for a key'


def read_outputs(data: bytes, tx: np.ndarray, desc: describe.Description) -> tuple[list, int]:
    """The lines or frames of `data` as the description's protocol reads them, and how many
    lines did not parse (text) or bytes were outside frames (MAVLink). tx: each byte's
    (first, end) stamps, which the outputs carry."""
    if desc.protocol == "text":
        return text_outputs(data, tx, desc)
    return mavlink_outputs(data, tx)


def metrics_skeleton(desc: describe.Description, profile: motion.Profile, outputs: list,
                     unparsed: int, used: list, judged: list, *, rig: str, seed, preset,
                     firmware, hz: float = CPU_HZ) -> dict:
    """The metrics JSON of a described firmware with what its outputs alone tell (output.*,
    samples.received) and every other key of the contract null. hz: the unit of the outputs'
    stamps per second (cycles on the emulator; a bench's host clock in ns)."""
    m = {
        "profile": profile.name, "seed": seed, "rig": rig, "rate_hz": None, "filter": None,
        "imu": preset, "firmware": None if firmware is None else str(firmware),
        "description": desc.source,
        "samples": {"sent": None, "due": None, "record_every": None,
                    "instrument": desc.protocol, "received": len(outputs), "lost": None,
                    "overruns": None},
        "calibration": {"converged": None, "iterations": None, "still_s": None,
                        "residual_accel_mg": None, "residual_gyro_dps": None},
        "latency": dict.fromkeys(("compute_cycles_p50", "compute_cycles_p99",
                                  "compute_cycles_max", "p99_us", "cpu_duty", "output_p50_us",
                                  "output_p99_us", "output_max_us", "estimate_lag_ms")),
        "displacement": dict.fromkeys(analysis.DISPLACEMENT_KEYS),
        "angle": dict.fromkeys(ANGLE_KEYS),
        "probe_angle": dict.fromkeys(ANGLE_KEYS),
        "noise": {"accel_lsb_sigma": None, "gyro_lsb_sigma": None},
        "output": {"protocol": desc.protocol, "bytes": None, "outputs": len(outputs),
                   "unparsed": unparsed, "attitudes": len(used), "rate_hz": None,
                   "first_s": None, "kinds": {}},
        "chip": None,
        "link": None,
        "sim": {"sim_s": None, "wall_s": None, "rtf": None},
    }
    for o in outputs:
        m["output"]["kinds"][o.kind] = m["output"]["kinds"].get(o.kind, 0) + 1
    if len(judged) >= 2:
        span = (judged[-1].end - judged[0].end) / hz
        m["output"]["rate_hz"] = (len(judged) - 1) / span if span > 0 else None
        m["output"]["first_s"] = judged[0].end / hz
    return m


def metrics(s: Session, desc: describe.Description, profile: motion.Profile, *, seed: int,
            preset: str, firmware: Path) -> dict:
    """The metrics JSON of a foreign firmware's run: the contract's keys (null where they do
    not apply) plus output.*, chip.* and latency.output_*."""
    ev = s.events
    empty = np.zeros((0, 2), np.int64)
    tx = ev.tx_bytes if ev is not None else empty
    outputs, unparsed = read_outputs(s.data, tx, desc)
    rp, used = attitude(outputs, desc)
    pos, with_pos = positions(outputs, desc)
    # rate and latency of the outputs that carry the estimate (not a HEARTBEAT beside them)
    judged = sorted({id(o): o for o in used + with_pos}.values(), key=lambda o: o.first) \
        or outputs
    n_truth = len(s.truth)
    latched = ev.sample_cycles if ev is not None else np.zeros(0, np.int64)

    m = metrics_skeleton(desc, profile, outputs, unparsed, used, judged, rig="sim", seed=seed,
                         preset=preset, firmware=firmware)
    m["samples"]["sent"] = int(latched.size)
    m["output"]["bytes"] = len(s.data)
    m["sim"] = {"sim_s": n_truth / INTERNAL_RATE_HZ, "wall_s": s.wall_s,
                "rtf": n_truth / INTERNAL_RATE_HZ / s.wall_s if s.wall_s else None}
    if ev is not None:
        reg, changes = chip.replay(ev.reg_writes, s.accel_factory)
        m["chip"] = chip.configuration(reg, ev.reg_writes, changes)
        still = analysis.windows(_moving(s.truth)).still
        err_a, err_g = chip.still_input_error(s.truth, s.input_accel, s.input_gyro, still)
        m["calibration"] = chip.calibration(reg, changes, err_a, err_g,
                                            desc.residual_accel_mg_max,
                                            desc.residual_gyro_dps_max)

    # each output against the newest sample latched before its first byte
    if judged and latched.size:
        first = np.array([o.first for o in judged])
        j = np.searchsorted(latched, first, side="right") - 1
        ok = j >= 0
        lat_us = (np.array([o.end for o in judged])[ok] - latched[j[ok]]) * 1e6 / CPU_HZ
        if lat_us.size:
            m["latency"]["output_p50_us"] = float(np.percentile(lat_us, 50))
            m["latency"]["output_p99_us"] = float(np.percentile(lat_us, 99))
            m["latency"]["output_max_us"] = float(lat_us.max())
    if used and latched.size:
        k, sel = _based_on(used, latched, n_truth)
        m["angle"], lag = judge_attitude(s.truth, k[sel], rp[sel])
        m["latency"]["estimate_lag_ms"] = lag
    if with_pos and latched.size:
        k, sel = _based_on(with_pos, latched, n_truth)
        m["displacement"] = judge_position(s.truth, k[sel], pos[sel])
    records = list(s.probe_records or [])
    if desc.sample_pin and records and latched.size:
        m["latency"] |= compute_latency(records.pop()["cycle"].astype(np.int64), latched)
    if desc.probes and records and records[0].size:
        rec, names = records[0], list(desc.probes)
        if "roll" in names and "pitch" in names:
            vals = [rec[rec.dtype.names[1 + names.index(n)]].astype(float) if n in names
                    else np.full(rec.size, np.nan) for n in ("roll", "pitch", "yaw")]
            prpy = np.column_stack(vals if desc.radians else [np.radians(v) for v in vals])
            k = (rec["cycle"] // CYCLES_PER_SAMPLE).astype(np.int64)
            sel = k < n_truth
            m["probe_angle"], _ = judge_attitude(s.truth, k[sel], prpy[sel])
    return m


def _based_on(outputs: list, latched: np.ndarray, n_truth: int) -> tuple[np.ndarray, np.ndarray]:
    """The truth sample each output could be based on (the newest the chip latched before its
    first byte), and which of them are within the profile."""
    j = np.searchsorted(latched, np.array([o.first for o in outputs]), side="right") - 1
    k = np.where(j >= 0, latched[np.maximum(j, 0)] // CYCLES_PER_SAMPLE, -1)
    return k, (k >= 0) & (k < n_truth)


def _output_rate(k: np.ndarray) -> float:
    return len(k) / max((k[-1] - k[0]) / INTERNAL_RATE_HZ, 1e-9) if len(k) > 1 else 1.0


def judge_position(truth: motion.Truth, k: np.ndarray, pos: np.ndarray) -> dict:
    """displacement.* of positions taken from truth samples k (null without a translation)."""
    translating = np.linalg.norm(truth.vel[k], axis=1) > 1e-9
    if not len(k) or not translating.any():
        return dict.fromkeys(analysis.DISPLACEMENT_KEYS)
    w = analysis.windows(_moving(truth)[k])
    return analysis.displacement(pos, truth.pos[k] - truth.pos[k[0]], w, _output_rate(k))


def _moving(truth: motion.Truth) -> np.ndarray:
    return (np.linalg.norm(truth.vel, axis=1) > 1e-9) | (np.linalg.norm(truth.rate, axis=1) > 1e-9)


def judge_attitude(truth: motion.Truth, k: np.ndarray, rpy: np.ndarray, *,
                   at_rest_only: bool = False) -> tuple[dict, float | None]:
    """angle.* of estimates rpy (roll, pitch, yaw; rad; yaw NaN where none is declared) taken
    from truth samples k, and the lag (ms) that best aligns them with truth while it turns
    (None without a turn). at_rest_only: the truth is known at the fixtures' stops only (a
    bench), so nothing is judged in motion (peaks and lag null)."""
    up_true = truth.up()
    rotating_all = np.linalg.norm(truth.rate, axis=1) > 1e-9
    est = up_of(rpy[:, 0], rpy[:, 1])
    moving = _moving(truth)[k]
    w = analysis.windows(moving)
    rate_hz = _output_rate(k)
    out = analysis.angle(est, up_true[k], w, rotating_all[k], rate_hz, STEADY_SKIP_S)
    out |= _judge_yaw(truth, k, rpy[:, 2], w, rate_hz)
    if at_rest_only:
        out["tilt_err_peak_deg"] = out["yaw_err_peak_deg"] = None
        return out, None
    lag = None
    if rotating_all[k].any():
        # the turn and the first second after it: where a lag shows
        turn = np.flatnonzero(rotating_all[k])
        sel = np.arange(turn[0], min(len(k), turn[-1] + int(rate_hz)))
        errs = [analysis.tilt_error_deg(est[sel], up_true[np.maximum(k[sel] - d, 0)]).mean()
                for d in range(LAG_MAX_MS + 1)]
        lag = float(np.argmin(errs)) * 1000 / INTERNAL_RATE_HZ
    return out, lag


def turning_about_z(truth: motion.Truth) -> np.ndarray:
    """(N,) the samples where the sensor turns mostly about the vertical (a heading change)."""
    rate = np.linalg.norm(truth.rate, axis=1)
    vertical = np.abs(motion.quat_rotate(truth.quat, truth.rate)[:, 2])
    return (rate > 1e-9) & (vertical > 0.5 * rate)


def _judge_yaw(truth: motion.Truth, k: np.ndarray, yaw: np.ndarray, w: analysis.Windows,
               rate_hz: float) -> dict:
    """yaw_err_peak_deg (during the turns about z) and yaw_err_steady_deg (the hold from 1 s
    after the last motion) of the estimate's heading change from its first output against
    truth's: no magnetometer gives an absolute heading. Null without a declared yaw or a turn
    about z."""
    out = {"yaw_err_peak_deg": None, "yaw_err_steady_deg": None}
    turning = turning_about_z(truth)[k] if len(k) else np.zeros(0, bool)
    if not turning.any() or np.isnan(yaw).any():
        return out
    true, est = np.unwrap(truth.rpy[k, 2]), np.unwrap(yaw)
    diff = (est - est[0]) - (true - true[0])
    err = np.degrees(np.abs((diff + np.pi) % (2 * np.pi) - np.pi))
    out["yaw_err_peak_deg"] = float(err[turning].max())
    steady = err[w.hold.start + int(round(STEADY_SKIP_S * rate_hz)):w.hold.stop]
    if steady.size:
        out["yaw_err_steady_deg"] = float(steady.mean())
    return out


def run(firmware: Path, desc: describe.Description | None, profile_name: str, *, seed: int = 1,
        preset: str = "typical") -> tuple[dict, str | None]:
    """Run a foreign firmware through a profile; (metrics, error or None)."""
    profile = motion.load(profile_name)
    with tempfile.TemporaryDirectory(prefix="rig-fw-") as tmp:
        elf, has_symbols = firmware_elf(firmware, Path(tmp))
        if desc is None:
            raise RigError(discover(elf, firmware, seed, preset))
        probes = _probes(elf, has_symbols, desc)
        s = session(elf, profile, seed, preset, desc.send, probes)
    m = metrics(s, desc, profile, seed=seed, preset=preset, firmware=firmware)
    error = s.error
    if error is None and desc.protocol == "text" and m["output"]["outputs"] == 0:
        error = (f"none of the {m['output']['unparsed']} lines from {firmware} has the "
                 f"{len(desc.columns)} numeric fields of columns {desc.columns} "
                 f"({desc.source}); fix separator or columns")
    elif error is None and not m["output"]["attitudes"] and desc.reads_attitude \
            and not desc.probes:
        error = f"{firmware} sent no attitude that {desc.source} names ({m['output']['kinds']})"
    return m, error


def default_description(firmware: Path | None) -> describe.Description | None:
    """Ours for our firmware (or no --firmware), else None (and for a file that is not there:
    firmware_elf says so)."""
    if firmware is None or (Path(firmware).is_file() and is_ours(Path(firmware))):
        return describe.load(describe.OURS)
    return None

