"""`rig sim serve`: stock MAVLink clients (pymavlink's mavutil with the common dialect, MAVProxy)
see the emulated Uno as a well-behaved vehicle: heartbeat, live attitude, parameters, refusals,
calibration, SYS_STATUS, AUTOPILOT_VERSION, no lost frames; several clients at once, TCP and
UDP, reconnects; real time."""

import os
import queue
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common

from rig.mavlink.link import Parser

pytestmark = pytest.mark.sim_only

CAPABILITIES = (common.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | common.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


def start_serve(*args):
    """`rig sim serve --tcp 127.0.0.1:0 ARGS`, once it serves: (process, its TCP port)."""
    proc = subprocess.Popen([sys.executable, "-m", "rig", "sim", "serve", "--tcp",
                             "127.0.0.1:0", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    line = ""
    while "serves MAVLink" not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            pytest.fail(f"rig sim serve exited: {proc.stderr.read()}")
    proc.serving = line  # every address it listens on
    return proc, int(re.search(r"tcp:127\.0\.0\.1:(\d+)", line).group(1))


def stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.fixture
def served():
    proc, port = start_serve()
    yield port, proc
    stop(proc)


def connect(port, proc):
    os.environ["MAVLINK20"] = "1"
    conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", dialect="common",
                                      source_system=255, source_component=190)
    if conn.wait_heartbeat(timeout=10) is None:
        proc.terminate()
        out, err = proc.communicate(timeout=10)
        pytest.fail(f"no heartbeat from rig sim serve: {out} {err}")
    return conn


def test_a_ground_station_sees_lists_sets_and_calibrates(served):
    port, proc = served
    conn = connect(port, proc)
    att = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5)
    assert att is not None and abs(att.roll) < 0.1 and abs(att.pitch) < 0.1
    conn.mav.param_request_list_send(1, 1)
    names, count = set(), None
    deadline = time.monotonic() + 15
    while (count is None or len(names) < count) and time.monotonic() < deadline:
        p = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
        if p is not None:
            names.add(p.param_id)
            count = p.param_count
    assert count and len(names) == count and "RATE_HZ" in names
    # out of range: refused, the reply carries the unchanged value, a status text says why
    conn.mav.param_set_send(1, 1, b"SMA_N", 40.0, common.MAV_PARAM_TYPE_REAL32)
    reply = text = None
    deadline = time.monotonic() + 5
    while (reply is None or text is None) and time.monotonic() < deadline:
        m = conn.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=1)
        if m is not None and m.get_type() == "PARAM_VALUE" and m.param_id == "SMA_N":
            reply = m
        elif m is not None and m.get_type() == "STATUSTEXT" and "SMA_N" in m.text:
            text = m
    assert reply is not None and reply.param_value != 40.0
    assert text is not None
    conn.mav.command_long_send(1, 1, common.MAV_CMD_PREFLIGHT_CALIBRATION, 0,
                               1, 0, 0, 0, 1, 0, 0)
    ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
    assert ack is not None and ack.command == common.MAV_CMD_PREFLIGHT_CALIBRATION
    assert ack.result in (common.MAV_RESULT_IN_PROGRESS, common.MAV_RESULT_ACCEPTED)
    conn.close()


def test_the_stock_view_loses_nothing_and_runs_at_real_time(served):
    """In service (no per-sample records) every frame is one the common dialect knows: no
    UNKNOWN, loss by sequence numbers 0 (<= 1 %). The firmware's clock runs no faster than
    the wall's (serve ran ~1.9x before real time was its default)."""
    port, proc = served
    conn = connect(port, proc)
    first = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5)
    t0 = time.monotonic()
    kinds, n = set(), 0
    while n < 300:
        m = conn.recv_match(blocking=True, timeout=5)
        assert m is not None
        kinds.add(m.get_type())
        n += 1
    last = conn.recv_match(type="ATTITUDE", blocking=True, timeout=5)
    wall = time.monotonic() - t0
    assert not [k for k in kinds if k.startswith("UNKNOWN")], kinds
    assert {"HEARTBEAT", "SYS_STATUS", "ATTITUDE", "RAW_IMU"} <= kinds
    assert conn.packet_loss() <= 1.0
    sim = (last.time_boot_ms - first.time_boot_ms) / 1000
    assert sim <= wall * 1.05 + 0.1, (sim, wall)
    conn.close()


def test_several_clients_at_once_and_reconnects(served):
    port, proc = served
    first, second = connect(port, proc), connect(port, proc)
    for conn in (first, second):  # both are answered, each its own reply
        conn.mav.param_request_read_send(1, 1, b"RATE_HZ", -1)
        assert conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5).param_value == 1000
    first.close()
    assert second.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
    again = connect(port, proc)  # a reconnect sees the Uno again
    again.close()
    second.close()
    assert proc.poll() is None


def test_udp_out_reaches_a_station_and_takes_its_answers():
    """--out udp:HOST:PORT, where QGroundControl listens (14550 by default): whole frames as
    datagrams, and what the station sends back goes to the Uno."""
    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.settimeout(10)
    proc, _ = start_serve("--out", f"udp:127.0.0.1:{station.getsockname()[1]}")
    try:
        mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
        got, sender = set(), None
        while not {"HEARTBEAT", "ATTITUDE"} <= got:
            data, sender = station.recvfrom(65536)
            (m,) = mav.parse_buffer(data)  # one frame a datagram
            got.add(m.get_type())
        station.sendto(common.MAVLink_param_request_read_message(1, 1, b"RATE_HZ", -1)
                       .pack(mav), sender)
        while True:
            (m,) = mav.parse_buffer(station.recvfrom(65536)[0])
            if m.get_type() == "PARAM_VALUE":
                break
        assert (m.param_id, m.param_value) == ("RATE_HZ", 1000)
    finally:
        stop(proc)
        station.close()


class Console:
    """MAVProxy on a pipe: its lines as they come, commands typed on its stdin."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen(args, cwd=cwd, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.lines: queue.Queue = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def wait_for(self, pattern, timeout=30.0, fail=True):
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            self.seen.append(line)
            if (m := re.search(pattern, line)) is not None:
                return m
        if fail:
            pytest.fail(f"MAVProxy never printed /{pattern}/; it printed:\n"
                        + "\n".join(self.seen))
        return None

    def status(self, message, pattern, timeout=30.0):
        """`status MESSAGE` until it shows the message: MAVProxy shows only what it has
        received, and the message may still be on its way (a loaded machine)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.type(f"status {message}")
            if (m := self.wait_for(pattern, timeout=1.0, fail=False)) is not None:
                return m
        return self.wait_for(pattern, timeout=0.0)

    def type(self, command):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def close(self):
        self.type("exit")
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def test_stock_mavproxy_headless(served, tmp_path):
    """MAVProxy (pinned in requirements.txt) against `rig sim serve`: it fetches the
    parameters (its FTP request NAKed: it falls back to the parameter protocol at once, one
    request, no retries), sees SYS_STATUS and AUTOPILOT_VERSION, is refused a barometer
    calibration, and counts no lost frames (<= 1 %)."""
    port, _ = served
    mavproxy = Path(sys.executable).parent / "mavproxy.py"
    con = Console([sys.executable, str(mavproxy), f"--master=tcp:127.0.0.1:{port}", "--nodtr",
                   f"--state-basedir={tmp_path}"], cwd=tmp_path)
    try:
        con.wait_for(r"Detected vehicle 1:1")
        count = int(con.wait_for(r"Received (\d+) parameters(?! \(ftp\))").group(1))
        assert count == 24
        con.type("calpress")
        con.wait_for(r"Got COMMAND_ACK: PREFLIGHT_CALIBRATION: UNSUPPORTED")
        con.type("version")
        con.wait_for(r"Got COMMAND_ACK: REQUEST_MESSAGE: ACCEPTED")
        caps = int(con.status("AUTOPILOT_VERSION",
                              r"AUTOPILOT_VERSION \{capabilities : (\d+)").group(1))
        assert caps == CAPABILITIES
        present = con.status("SYS_STATUS", r"SYS_STATUS \{onboard_control_sensors_present : (\d+)")
        assert int(present.group(1)) == (common.MAV_SYS_STATUS_SENSOR_3D_GYRO
                                         | common.MAV_SYS_STATUS_SENSOR_3D_ACCEL)
        packets = 0
        while packets < 300:  # enough frames for a loss figure (~40 a second)
            con.type("link")
            link = con.wait_for(r"link 1 OK \((\d+) packets.*?(\d+) lost, ([\d.]+)% loss")
            packets = int(link.group(1))
        assert float(link.group(3)) <= 1.0, link.group(0)
        assert not [s for s in con.seen if "ftp" in s.lower() or "timeout" in s.lower()]
    finally:
        con.close()
    # its telemetry log holds what it sent: one FTP open, NAKed, no retry
    log = mavutil.mavlink_connection(str(tmp_path / "mav.tlog"), dialect="common")
    opens, naks = 0, 0
    while (m := log.recv_match(type="FILE_TRANSFER_PROTOCOL")) is not None:
        opcode = m.payload[3]  # after seq (2) and session
        opens += m.get_srcSystem() == 255 and opcode == 4  # OpenFileRO
        naks += m.get_srcSystem() == 1 and opcode == 129
    assert opens == 1 and naks >= 1



def test_an_ipv6_loopback_address_is_served():
    proc, _ = start_serve("--tcp", "[::1]:0")
    try:
        port = int(re.search(r"tcp:::1:(\d+)", proc.serving).group(1))
        with socket.create_connection(("::1", port), timeout=10) as sock:
            parser, seen = Parser(), []
            while "HEARTBEAT" not in seen:
                seen += [m.get_type() for m in parser.feed(sock.recv(4096))]
    finally:
        stop(proc)
