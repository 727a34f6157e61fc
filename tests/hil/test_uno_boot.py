"""A real Uno's boot path, emulated: Optiboot at the boot section, reset when the port opens,
`rig flash` through stock avrdude, the flash kept across power cycles (`rig sim serve`)."""

import os
import re
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import serial
from intelhex import IntelHex

from rig import RigError, paths
from rig.procedures.run import RunOptions, run_profile
from rig.sim import Events, Harness
from rig.targets.avrdude import avrdude_failure
from rig.targets.board import SerialTarget

pytestmark = pytest.mark.sim_only

SERVE_START_S = 120  # bounds for a loaded machine (the unit may be calibrated first), not rates


@contextmanager
def served(*args):
    """`rig sim serve ARGS` in a subprocess: yields the line it announced itself with."""
    proc = subprocess.Popen([sys.executable, "-m", "rig", "sim", "serve", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, line = time.monotonic() + SERVE_START_S, ""
        while "Ctrl-C stops" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                pytest.fail(f"rig sim serve exited: {proc.stderr.read()}")
        yield line
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the board is switched off, its flash saved
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextmanager
def powered(board: Harness):
    """A started board's clock running: its (still) sensor fed from a thread until the block
    ends, then the board switched off, its flash file saved."""
    stop = threading.Event()
    still = np.tile([0.0, 0.0, 9.80665, 0.0, 0.0, 0.0, 25.0], (100, 1))

    def feed():
        while not stop.is_set():
            board.send_samples(still)

    feeder = threading.Thread(target=feed, name="test-still", daemon=True)
    feeder.start()
    try:
        yield board
    finally:
        stop.set()
        board.power_off()
        feeder.join(timeout=10)


def rig_flash(port) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rig", "flash", "--port", str(port)],
                          capture_output=True, text=True, timeout=300)


def build_hash() -> int:
    return int(paths.FIRMWARE_HASH.read_text(), 16)


def test_rig_flash_makes_a_blank_uno_boot_the_build_and_it_stays_flashed(tmp_path):
    link, flash = tmp_path / "uno", tmp_path / "flash.bin"
    with served("--blank", "--pty", link, "--flash", flash) as line:
        assert os.readlink(link).startswith("/dev/pts/") and str(link) in line
        # a blank board: Optiboot only, so nothing answers MAVLink
        with pytest.raises(RigError, match="RIG_BOOT_INFO"):
            SerialTarget(str(link), handshake_s=6.0)
        started = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "rig", "flash", "--port", str(link)],
                              capture_output=True, text=True, timeout=300)
        print(f"{done.stdout.strip()} ({time.monotonic() - started:.1f} s wall in all)")
        assert done.returncode == 0, done.stderr
        size = len(IntelHex(str(paths.FIRMWARE_HEX)))
        assert re.fullmatch(rf"rig: flashed \S+ onto {link}: {size} B written in [\d.]+ s, "
                            r"verified in [\d.]+ s\n", done.stdout), done.stdout
        # each open is an external reset: Optiboot waits, then starts the new firmware, which
        # counts the boot in its EEPROM
        with SerialTarget(str(link), firmware=paths.FIRMWARE_ELF) as first:
            assert first.boot.fw_hash == build_hash()
        with SerialTarget(str(link), firmware=paths.FIRMWARE_ELF) as second:
            assert second.boot.boot_count == first.boot.boot_count + 1
    assert not link.exists()  # the link goes with the board
    # the flash holds the image, byte for byte, as Optiboot wrote it page by page with SPM
    image = IntelHex(str(paths.FIRMWARE_HEX))
    written = flash.read_bytes()
    assert written[:image.maxaddr() + 1] == image.tobinstr(start=0, end=image.maxaddr())
    assert set(written[image.maxaddr() + 1:0x7E00]) == {0xFF}
    # a power cycle: the board comes back with what was flashed, no firmware given
    with served("--pty", link, "--flash", flash), \
            SerialTarget(str(link), firmware=paths.FIRMWARE_ELF) as again:
        assert again.boot.fw_hash == build_hash()


def test_the_bench_path_runs_on_a_uno_served_on_tcp_behind_its_usb_bridge(tmp_path):
    """The ground-station side of `rig sim serve`: a Uno booted through Optiboot, whose
    connections do not reset it (several stations share it); the injection path runs behind
    the 16U2's bursts (the harness's USB bridge)."""
    from rig.model import motion
    still = motion.from_dict({"name": "still", "segments": [
        {"type": "still", "duration": 2.0}]}, source="<test>")
    with served("--tcp", "127.0.0.1:0", "--records") as line:
        url = "socket://" + re.search(r"tcp:(127\.0\.0\.1:\d+)", line).group(1)
        with SerialTarget(url) as target:
            assert target.boot.fw_hash == build_hash()
            result = run_profile(target, RunOptions(still, calibrate=False))
            booted = target.boot.boot_count  # the session's reboot counted too
        with SerialTarget(url) as again:
            assert again.boot.boot_count == booted  # the connection did not reset it
    assert result.error is None
    samples = result.metrics["samples"]
    assert samples["lost"] == 0 and samples["received"] >= samples["sent"] - 1


def test_avrdude_without_a_bootloader_on_the_port_is_one_sentence(tmp_path):
    """No sync: stock avrdude on a port where nothing answers STK500 (one attempt here; `rig
    flash` keeps avrdude's ten)."""
    master, slave = os.openpty()
    try:
        port = os.ttyname(slave)
        done = subprocess.run(["avrdude", "-c", "arduino", "-p", "m328p", "-P", port, "-b",
                               "115200", "-x", "attempts=1", "-U",
                               f"flash:v:{paths.FIRMWARE_HEX}:i"],
                              capture_output=True, text=True, timeout=60)
    finally:
        os.close(master)
        os.close(slave)
    assert done.returncode != 0
    said = avrdude_failure(done.stderr, port, paths.FIRMWARE_HEX)
    assert said.startswith(f"no bootloader answered avrdude on {port}")
    assert "\n" not in said


def test_rig_flash_on_a_uno_with_another_chip_is_the_signature_sentence_and_writes_nothing(
        tmp_path):
    """Optiboot built for the ATmega328 (not P) answers avrdude's STK_READ_SIGN with that
    chip's 1E 95 14, as on a Uno-like board carrying it: avrdude stops before any write."""
    link, flash = tmp_path / "uno", tmp_path / "flash.bin"
    with served("--blank", "--pty", link, "--flash", flash,
                "--bootloader", paths.OPTIBOOT_NON_P_HEX):
        done = rig_flash(link)
    assert done.returncode == 2, done.stderr
    assert done.stderr == (f"rig: the chip on {link} is not an ATmega328P (its signature is "
                           "0x1e9514, an ATmega328P's 0x1e950f); flash it with its own board's "
                           "image\n")
    assert set(flash.read_bytes()[:0x7E00]) == {0xFF}


def test_rig_flash_on_a_worn_flash_page_is_the_verify_sentence(tmp_path):
    """A page that no longer takes a write (the harness's --flash-worn): avrdude writes the
    whole image, reads it back and finds the bit that stayed erased."""
    flash, worn = tmp_path / "flash.bin", 0x0100
    with Harness(None, uart="pty", blank=True, flash=flash, realtime=True,
                 flash_worn=worn) as board, powered(board):
        done = rig_flash(board.url)
    assert done.returncode == 2, done.stderr
    said = re.fullmatch(rf"rig: the flash of the Uno on {board.url} does not read back as "
                        rf"{paths.FIRMWARE_HEX} \(device (0x[0-9a-f]+) != input (0x[0-9a-f]+) "
                        r"at addr (0x[0-9a-f]+)\): flash it again, and if it persists the "
                        r"chip's flash is worn\n", done.stderr)
    assert said, done.stderr
    device, wanted, at = (int(v, 16) for v in said.groups())
    assert worn <= at < worn + 128
    assert device == wanted | (~wanted & -~wanted & 0xFF)  # its first bit to clear stayed 1
    # the flash holds the image but for that one bit
    image = IntelHex(str(paths.FIRMWARE_HEX)).tobinstr(start=0)
    written = bytearray(flash.read_bytes()[:len(image)])
    assert written != image
    written[at] = wanted
    assert written == image


STK_GET_SYNC, STK_INSYNC_OK = b"\x30\x20", b"\x14\x10"


def wait_cpu_s(pid: int, seconds: float, bound_s: float = 60.0) -> float:
    """Waits until the process has used that much CPU time (bounded); returns it."""
    deadline = time.monotonic() + bound_s
    while True:
        utime, stime = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[11:13]
        used = (int(utime) + int(stime)) / os.sysconf("SC_CLK_TCK")
        if used >= seconds or time.monotonic() > deadline:
            return used
        time.sleep(0.05)


def test_an_open_gets_optiboots_whole_window_however_far_the_emulator_had_fallen_behind():
    """A loaded host starves the emulator, which then catches up on the wall clock at several
    times real time; carried into an open, that lag made Optiboot's 1.4 s window pass in a
    fraction of it, before avrdude's first sync (~0.55 s after its open: its DTR pulse and two
    drains): two farm places flashed at once lost sync so. The open anchors real time again,
    so 0.8 s after it Optiboot still answers: 0.6 s of its window left for this process to be
    late in (the harness runs ahead of it, rig.sim.REALTIME_NICE)."""
    with Harness(None, uart="pty", blank=True, realtime=True) as board:
        with powered(board):
            running_s = wait_cpu_s(board._proc.pid, 0.3)  # its clock runs (it paces itself)
            board._proc.send_signal(signal.SIGSTOP)  # starved, as on a loaded host
            time.sleep(3.0)
            board._proc.send_signal(signal.SIGCONT)
            with serial.Serial(board.url, 115200, timeout=5) as port:
                time.sleep(0.8)
                port.write(STK_GET_SYNC)
                answer = port.read(2)
        events = Events.parse(Path(board.events_path).read_text())  # its events, saved
    [(_, lag_s)] = events.opens
    assert running_s >= 0.3 and lag_s > 1.0  # the open found it behind
    assert answer == STK_INSYNC_OK


def test_a_slow_emulator_sees_the_hosts_bytes_no_earlier_than_the_host_sent_them():
    """An emulator slower than real time (a loaded host) read the host's bytes as soon as they
    came, early in its own time: avrdude's first two syncs, 0.25 s apart, landed in Optiboot's
    LED flashes (0.375 s), the USART's three bytes overran and Optiboot read a torn command, so
    avrdude lost sync. A host byte now reaches the board no earlier than the simulated instant
    the wall clock stood at when it was read: stopped through the first 0.6 s after the open
    (as a starved process), the board still takes both syncs whole, after its LED flashes, and
    answers each. (Not a race: a slower emulator can only receive them later.)"""
    with Harness(None, uart="pty", blank=True, realtime=True) as board:
        with powered(board):
            wait_cpu_s(board._proc.pid, 0.3)
            with serial.Serial(board.url, 115200, timeout=5) as port:
                deadline = time.monotonic() + 60
                while "open " not in Path(board.events_path).read_text():  # the reset is done
                    assert time.monotonic() < deadline
                    time.sleep(0.01)
                board._proc.send_signal(signal.SIGSTOP)
                port.write(STK_GET_SYNC)
                time.sleep(0.25)
                port.write(STK_GET_SYNC)
                time.sleep(0.35)
                board._proc.send_signal(signal.SIGCONT)
                answers = port.read(4)
    assert answers == STK_INSYNC_OK * 2


def test_a_hex_past_the_bootloader_is_refused_before_avrdude(tmp_path):
    big = IntelHex()
    big[0x7E00] = 0x00  # Optiboot's first byte
    path = tmp_path / "big.hex"
    big.write_hex_file(str(path))
    done = subprocess.run([sys.executable, "-m", "rig", "flash", "--port", "/dev/null", "--hex",
                           str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "past the 32256 B below the Uno's bootloader" in done.stderr


# The bench suite's selection a flashed board runs here (the plugin skips the emulator-only
# tests on a bench): the tilt table injected at 500 Hz, within its angle and sample limits.
# The whole bench suite (35 tests) takes about 20 minutes of real time: `make bench-uno`.
BENCH_SELECTION = "tests/hil/test_tilt.py::test_tilt_error[seed1-tilt]"


def test_the_bench_suite_runs_on_a_blank_uno_flashed_by_rig_flash(tmp_path):
    """`pytest -m hil --rig=serial:LINK --rig-flash` as a bench runs it: avrdude flashes the
    blank board through Optiboot, the session's own open resets it once more, then the tests."""
    link = tmp_path / "uno"
    with served("--blank", "--pty", link):
        done = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:xdist", "-q", "-m",
                               "hil", BENCH_SELECTION, f"--rig=serial:{link}", "--rig-flash"],
                              capture_output=True, text=True, timeout=900, cwd=paths.ROOT)
    assert done.returncode == 0 and re.search(r"^1 passed", done.stdout, re.M), \
        done.stdout + done.stderr
