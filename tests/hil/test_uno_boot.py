"""A real Uno's boot path, emulated: Optiboot at the boot section, reset when the port opens,
`rig flash` through stock avrdude, the flash kept across power cycles (`rig sim serve`)."""

import os
import re
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import pytest
from intelhex import IntelHex

from rig import RigError, paths
from rig.procedures.run import RunOptions, run_profile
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
    the 16U2's bursts."""
    from usb_bridge import bridged

    from rig.model import motion
    still = motion.from_dict({"name": "still", "segments": [
        {"type": "still", "duration": 2.0}]}, source="<test>")
    with served("--tcp", "127.0.0.1:0", "--records") as line:
        url = "socket://" + re.search(r"tcp:(127\.0\.0\.1:\d+)", line).group(1)
        with bridged(url) as through_usb, SerialTarget(through_usb) as target:
            assert target.boot.fw_hash == build_hash()
            result = run_profile(target, RunOptions(still, calibrate=False))
            booted = target.boot.boot_count  # the session's reboot counted too
        with bridged(url) as through_usb, SerialTarget(through_usb) as again:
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
# The whole bench suite (16 tests) takes about 10 minutes of real time: `make bench-uno`.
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
