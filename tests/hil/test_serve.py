"""`rig sim serve`: a stock MAVLink client (pymavlink's mavutil with the common dialect) sees
the emulated Uno: heartbeat, live attitude, parameters, refusals, calibration; reconnects."""

import os
import re
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common

pytestmark = pytest.mark.sim_only


@pytest.fixture
def served():
    proc = subprocess.Popen([sys.executable, "-m", "rig", "sim", "serve", "--tcp",
                             "127.0.0.1:0", "--realtime"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        line = ""
        while "serves MAVLink" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                pytest.fail(f"rig sim serve exited: {proc.stderr.read()}")
        port = int(re.search(r"tcp:127\.0\.0\.1:(\d+)", line).group(1))
        yield port, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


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


def test_reconnect_and_a_second_client(served):
    port, proc = served
    first = connect(port, proc)
    second = socket.create_connection(("127.0.0.1", port), timeout=5)
    second.settimeout(5)
    try:  # refused: closed at once (a reset if our bytes were unread), one station at a time
        assert second.recv(1024) == b""
    except ConnectionResetError:
        pass
    second.close()
    first.close()
    again = connect(port, proc)  # a reconnect sees the Uno again
    again.close()
    assert proc.poll() is None
