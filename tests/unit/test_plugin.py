"""The pytest plugin's session-level errors: a bench target that does not answer, or one board
shared by pytest-xdist workers, is one sentence for the session, not an error under every
test."""

import os
import subprocess
import sys

TWO_HIL_TESTS = """
import pytest

@pytest.mark.hil
def test_one(rig):
    pass

@pytest.mark.hil
def test_two(rig):
    pass
"""


def pytest_in(tmp_path, *args):
    """A pytest session of its own in tmp_path, with the installed plugin (its entry point)."""
    (tmp_path / "test_two.py").write_text(TWO_HIL_TESTS)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "test_two.py", *args], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)


def test_a_board_that_does_not_answer_ends_the_session_with_one_sentence(tmp_path):
    controller, port = os.openpty()  # a serial port with nothing behind it
    name = os.ttyname(port)
    try:
        proc = pytest_in(tmp_path, f"--rig=serial:{name}")
    finally:
        os.close(controller)
        os.close(port)
    assert proc.returncode == 4, proc.stdout + proc.stderr
    out = proc.stdout + proc.stderr
    assert f"--rig=serial:{name}: timed out" in out
    assert "waiting for HEARTBEAT or RIG_BOOT_INFO" in out  # the firmware never spoke
    assert "ERROR at setup" not in out and "Traceback" not in out


def test_one_board_is_refused_to_xdist_workers(tmp_path):
    proc = pytest_in(tmp_path, "-n", "2", "--rig=serial:/dev/ttyACM0")
    assert proc.returncode == 4
    assert "run without -n (pytest-xdist)" in proc.stderr


def test_a_baud_rate_the_firmware_does_not_speak_is_refused(tmp_path):
    proc = pytest_in(tmp_path, "--rig-baud=9600")
    assert proc.returncode == 4
    assert "--rig-baud: invalid choice: 9600" in proc.stderr
