"""The `rig` command's surface: help, argument errors, bench commands without a board."""

import os
import subprocess
import sys

import pytest

from rig.targets.ports import guess_uno


def rig(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("command", [[], ["run"], ["accept"], ["sim", "serve"], ["flash"], ["live"],
                                     ["ports"]])
def test_every_command_has_help(command):
    proc = rig(*command, "--help")
    assert proc.returncode == 0
    assert "usage: rig" in proc.stdout


@pytest.mark.parametrize("args, named", [
    (["run", "still", "--param", "ACC_FS"], "--param 'ACC_FS' is not NAME=VALUE"),
    (["run", "still", "--param", "ACC_FS=eight"], "--param ACC_FS: 'eight' is not a number"),
    (["run", "still", "--rig", "usb"], "--rig 'usb': use `sim`"),
    (["accept", "--rig", "serial:"], "--rig 'serial:'"),
    (["bogus"], "invalid choice: 'bogus'"),
    (["run", "still", "--baud", "9600"], "--baud 9600: the firmware speaks 1000000"),
    (["live", "--seconds", "0"], "--seconds 0: give a positive number of seconds"),
    (["live", "--seconds", "-3"], "--seconds -3: give a positive number of seconds"),
    (["live", "--save", "/nonexistent/live.png"], "--save /nonexistent/live.png: /nonexistent is "
                                                  "not a writable directory"),
])
def test_bad_arguments_get_one_clear_sentence_and_exit_2(args, named):
    proc = rig(*args)
    assert proc.returncode == 2
    assert named in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("option, given, said", [
    ("--json", "dir", "is a directory; give a file name"),
    ("--tlog", "dir", "is a directory; give a file name"),
    ("--report", "file", "is a file; give a directory"),
])
def test_an_output_of_the_wrong_kind_is_refused_before_the_run(tmp_path, option, given, said):
    (tmp_path / "file").write_text("kept\n")
    (tmp_path / "dir").mkdir()
    proc = rig("run", "still", option, str(tmp_path / given), timeout=20)
    assert proc.returncode == 2
    assert f"{option} {tmp_path / given}: {said}" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert (tmp_path / "file").read_text() == "kept\n"


def test_live_without_a_display_asks_for_save_before_it_starts():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY",
                                                            "MPLBACKEND")}
    proc = subprocess.run([sys.executable, "-m", "rig", "live", "--seconds", "30"],
                          capture_output=True, text=True, timeout=20, env=env)
    assert proc.returncode == 2
    assert "no display to plot on" in proc.stderr and "--save FILE.png" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_flash_names_a_missing_port(tmp_path):
    hex_file = tmp_path / "fw.hex"
    hex_file.write_text(":040000000C94340028\n:00000001FF\n")  # a jump at the reset vector
    proc = rig("flash", "--port", "/dev/ttyNOPE", "--hex", str(hex_file))
    assert proc.returncode == 2
    assert "--port /dev/ttyNOPE: no such port" in proc.stderr
    assert "rig ports" in proc.stderr


def test_flash_names_a_missing_image():
    proc = rig("flash", "--port", "/dev/null", "--hex", "/nonexistent/fw.hex")
    assert proc.returncode == 2
    assert "--hex /nonexistent/fw.hex: no such file" in proc.stderr


def test_ports_lists_every_port_pyserial_sees_or_says_none():
    from serial.tools import list_ports
    proc = rig("ports")
    assert proc.returncode == 0
    lines = proc.stdout.strip().splitlines()
    devices = sorted(p.device for p in list_ports.comports())
    if devices:
        assert [line.split("\t")[0] for line in lines] == devices
    else:
        assert lines == ["no serial ports found (is the Uno plugged in? `dmesg | tail` tells)"]


def test_uno_bridges_are_recognised():
    assert "Uno" in guess_uno(0x2341, 0x0043)
    assert "CH340" in guess_uno(0x1A86, 0x7523)
    assert guess_uno(0x046D, 0xC52B) is None
    assert guess_uno(None, None) is None


@pytest.mark.parametrize("args, named", [
    (["run", "tilt", "--mode", "physical"], "--mode physical: a person moves a board on the "
                                            "fixtures; give --rig serial:PORT"),
    (["run", "tilt", "--rig", "serial:/dev/null", "--describe", "examples/mpu_angles.toml"],
     "takes no injected samples; it reads its own sensor while you move the unit: add --mode "
     "physical"),
    (["run", "tilt", "--rig", "labgrid:place", "--describe", "examples/mpu_angles.toml"],
     "a board on its port (--rig serial:PORT --mode physical)"),
    (["run", "tilt", "--rig", "serial:/dev/null", "--mode", "physical", "--firmware",
      "build/examples/mpu_angles.elf"], "say how the board's firmware speaks with --describe"),
])
def test_a_described_firmware_on_a_bench_is_refused_before_the_port_opens(args, named):
    proc = rig(*args)
    assert proc.returncode == 2, proc.stderr
    assert named in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1
