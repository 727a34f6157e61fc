""".tlog recording by rig.mavlink.link: the standard layout, read back by stock pymavlink tools with
the common dialect; reproducible stamps; nothing lost when the process dies."""

import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from rig import RigError
from rig.mavlink import dialect
from rig.mavlink.link import Link
from rig.mavlink.tlog import SampleClock, TlogWriter, wall_clock_us

MOD = dialect.module()
ROOT = Path(__file__).resolve().parents[2]


def traffic():
    """One of each standard message the firmware may send, plus custom RIG_SAMPLEs."""
    m = MOD
    out = [
        m.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3),
        m.MAVLink_statustext_message(6, b"rig firmware up"),
    ]
    for k in range(5):
        out += [
            m.MAVLink_rig_sample_message(k, [1, 2, 3], [4, 5, 6], [7, 8, 9], [1, 1, 1],
                                         [10, 20, 30], [-327, 164 * k, 16380], 900, 1200, 2),
            m.MAVLink_raw_imu_message(k * 1000, 100 + k, -200, 16384, 3, -4, 5, 0, 0, 0),
            m.MAVLink_attitude_message(k, 0.1 * k, -0.2, 0.0, 0.0, 0.0, 0.0),
        ]
    out += [
        m.MAVLink_scaled_imu_message(5, 1, 2, 1000, 4, 5, 6, 0, 0, 0),
        m.MAVLink_local_position_ned_message(5, 1.5, 0.0, 0.0, 0.25, 0.0, 0.0),
        m.MAVLink_hil_sensor_message(5000, 0.0, 0.0, -9.81, 0.0, 0.0, 0.1, 0, 0, 0, 0, 0, 0,
                                     25.0, 0x1FFF),
        m.MAVLink_param_value_message(b"RIG_RATE_HZ", 200.0, 9, 12, 3),
        m.MAVLink_command_ack_message(241, 0),
    ]
    return out


@pytest.fixture
def stock_mavutil(monkeypatch):
    """mavutil with the common dialect, its process-wide choice restored afterwards."""
    saved = mavutil.current_dialect
    monkeypatch.setenv("MAVLINK20", "1")
    yield mavutil
    monkeypatch.delenv("MAVLINK20")
    mavutil.set_dialect(saved)


def record(path, msgs, clock, pieces=1):
    """Send msgs through a loop:// Link that logs to path, written in `pieces` bursts."""
    with Link("loop://", tlog=path, clock=clock) as link:
        frames = b"".join(link.pack(m) for m in msgs)
        step = -(-len(frames) // pieces)
        got = []
        for i in range(0, len(frames), step):
            link.port.write(frames[i : i + step])
            while link.port.in_waiting:
                got += link.recv(0)
        assert len(got) == len(msgs)
        return got


def read_back(mavutil_, path):
    log = mavutil_.mavlink_connection(str(path), dialect="common")
    out = []
    while (m := log.recv_msg()) is not None:
        out.append(m)
    log.close()
    return out


def test_stock_mavutil_reads_the_log(tmp_path, stock_mavutil):
    path = tmp_path / "run.tlog"
    record(path, traffic(), SampleClock(rate_hz=1000, start_us=1_700_000_000_000_000))
    got = read_back(stock_mavutil, path)
    kinds = [m.get_type() for m in got]
    assert kinds.count("UNKNOWN_48000") == 5  # RIG_SAMPLE is not in common.xml
    std = [m for m in got if not m.get_type().startswith("UNKNOWN")]
    assert [m.get_type() for m in std] == [m.get_type() for m in traffic()
                                           if m.get_type() != "RIG_SAMPLE"]
    by = {}
    for m in std:
        by.setdefault(m.get_type(), []).append(m)
    assert by["HEARTBEAT"][0].type == 18 and by["HEARTBEAT"][0].mavlink_version == 3
    assert [m.xacc for m in by["RAW_IMU"]] == [100, 101, 102, 103, 104]
    assert by["RAW_IMU"][0].zacc == 16384
    assert by["ATTITUDE"][2].roll == pytest.approx(0.2)
    assert by["STATUSTEXT"][0].text == "rig firmware up"
    assert by["PARAM_VALUE"][0].param_id == "RIG_RATE_HZ"
    assert by["PARAM_VALUE"][0].param_value == 200.0
    assert by["HIL_SENSOR"][0].zacc == pytest.approx(-9.81)
    assert by["LOCAL_POSITION_NED"][0].x == 1.5
    assert by["COMMAND_ACK"][0].command == 241
    # Stamps: the sample index at 1 kHz after the start time.
    t0 = 1_700_000_000.0
    assert by["RAW_IMU"][3]._timestamp == pytest.approx(t0 + 0.003)
    assert by["HEARTBEAT"][0]._timestamp == pytest.approx(t0)


def test_layout_is_stamp_then_frame(tmp_path):
    path = tmp_path / "run.tlog"
    stamps = iter(range(10**6, 10**7, 1234))
    got = record(path, traffic(), lambda msg: next(stamps))
    expect = b"".join(struct.pack(">Q", 10**6 + 1234 * i) + bytes(m.get_msgbuf())
                      for i, m in enumerate(got))
    assert path.read_bytes() == expect


def test_simulated_clock_gives_byte_identical_logs(tmp_path):
    # The same frames arriving in different bursts (as socket reads do) must log the same.
    a, b = tmp_path / "a.tlog", tmp_path / "b.tlog"
    record(a, traffic(), SampleClock(500), pieces=1)
    record(b, traffic(), SampleClock(500), pieces=37)
    assert a.read_bytes() == b.read_bytes()
    assert len(a.read_bytes()) > 500  # all of traffic(), not an empty log


def test_mavlogdump_reads_the_log(tmp_path):
    path = tmp_path / "run.tlog"
    record(path, traffic(), SampleClock(1000))
    dump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(dump), "--dialect", "common", "--types",
                          "RAW_IMU,ATTITUDE,HEARTBEAT", str(path)],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    lines = out.splitlines()
    assert sum("RAW_IMU {" in x for x in lines) == 5
    assert sum("ATTITUDE {" in x for x in lines) == 5
    assert sum("HEARTBEAT {" in x for x in lines) == 1


KILLED_RUN = """
import os, signal, sys
from rig.mavlink import dialect
from rig.mavlink.link import Link
m = dialect.module()
link = Link("loop://", tlog=sys.argv[1])
for k in range(50):
    link.send(m.MAVLink_raw_imu_message(k, k, 0, 0, 0, 0, 0, 0, 0, 0))
got = 0
while got < 50:
    got += len(link.recv(1.0))
os.kill(os.getpid(), signal.SIGKILL)  # no close(), no exit handlers: a crash
"""


def test_a_crash_loses_nothing_received(tmp_path, stock_mavutil):
    path = tmp_path / "crash.tlog"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", KILLED_RUN, str(path)], env=env, cwd=ROOT,
                       capture_output=True, timeout=60)
    assert r.returncode == -9, r.stderr.decode()
    got = read_back(stock_mavutil, path)
    assert [m.time_usec for m in got] == list(range(50))


def test_wall_clock_by_default(tmp_path):
    path = tmp_path / "wall.tlog"
    before = wall_clock_us()
    record(path, traffic()[:2], wall_clock_us)
    after = wall_clock_us()
    data = path.read_bytes()
    (first,) = struct.unpack(">Q", data[:8])
    assert before <= first <= after
    assert abs(first / 1e6 - time.time()) < 60


def test_bad_clock_and_bad_path(tmp_path):
    w = TlogWriter(tmp_path / "x.tlog", clock=lambda msg: -1)
    with pytest.raises(RigError, match="out of range"):
        w.write([MOD.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 3)])
    w.close()
    with pytest.raises(RigError, match="cannot write the .tlog .*nodir"):
        Link("loop://", tlog=tmp_path / "nodir" / "x.tlog")


@pytest.fixture
def own_pymavlink(tmp_path):
    """The environment's pymavlink laid out anew in tmp_path (links to its files, a real folder
    of its v2.0 dialects), first on PYTHONPATH: what `rig dialect --install` writes into it
    stays in the test."""
    import pymavlink
    src, site = Path(pymavlink.__file__).parent, tmp_path / "site"

    def mirror(a: Path, b: Path, real: set):
        b.mkdir(parents=True)
        for p in a.iterdir():
            if p.name == "__pycache__":
                continue
            if p.name in real:
                mirror(p, b / p.name, {"v20"})
            else:
                (b / p.name).symlink_to(p)

    mirror(src, site / "pymavlink", {"dialects"})
    return site


def test_stock_tools_read_rig_messages_by_the_documented_recipe(tmp_path, own_pymavlink):
    """`rig dialect --install`, then `MAVLINK20=1 mavlogdump.py --dialect rig FILE.tlog`
    decodes RIG_SAMPLE; emulated logs start at the fixed epoch, 2026-01-01 UTC."""
    path = tmp_path / "run.tlog"
    record(path, traffic(), SampleClock(1000))
    env = dict(os.environ, PYTHONPATH=f"{own_pymavlink}{os.pathsep}{ROOT}", MAVLINK20="1",
               TZ="UTC")
    dump = [sys.executable, str(Path(sys.executable).parent / "mavlogdump.py"), "--dialect",
            "rig", "--types", "RIG_SAMPLE", str(path)]
    before = subprocess.run(dump, env=env, capture_output=True, text=True, timeout=60)
    assert before.returncode != 0 and "RIG_SAMPLE {" not in before.stdout
    inst = subprocess.run([sys.executable, "-m", "rig", "dialect", "--install"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)
    assert inst.returncode == 0, inst.stderr
    assert str(own_pymavlink / "pymavlink" / "dialects" / "v20" / "rig.py") in inst.stdout
    out = subprocess.run(dump, env=env, capture_output=True, text=True, timeout=60,
                         check=True).stdout
    lines = [x for x in out.splitlines() if "RIG_SAMPLE {" in x]
    assert len(lines) == 5
    assert "compute_cycles : 900" in lines[0] and "sample : 4" in lines[4]
    assert lines[0].startswith("2026-01-01 00:00:00") and lines[4].startswith("2026-01-01 00:00:00")

