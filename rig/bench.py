"""A real Uno on the bench: finding it and flashing it."""

import shutil
import subprocess
from pathlib import Path

from serial.tools import list_ports

from rig import RigError, paths

# USB bridges found on Unos and their clones: (VID, PID or None for any) -> description.
UNO_BRIDGES = {
    (0x2341, 0x0043): "Arduino Uno (ATmega16U2)",
    (0x2341, 0x0001): "Arduino Uno (ATmega8U2)",
    (0x2341, 0x0243): "Arduino Uno R3 (ATmega16U2)",
    (0x2A03, 0x0043): "Arduino Uno (arduino.org)",
    (0x1A86, 0x7523): "Uno clone (CH340)",
    (0x0403, 0x6001): "Uno clone or FTDI adapter (FT232R)",
}


def guess_uno(vid: int | None, pid: int | None) -> str | None:
    """What a USB VID/PID says about a board, or None if it is not a known Uno bridge."""
    if vid is None:
        return None
    return UNO_BRIDGES.get((vid, pid))


def describe_ports() -> list[str]:
    """One line per serial port: device, VID:PID, description, and whether it looks like a Uno."""
    lines = []
    for port in sorted(list_ports.comports(), key=lambda p: p.device):
        ids = f"{port.vid:04x}:{port.pid:04x}" if port.vid is not None else "-"
        guess = guess_uno(port.vid, port.pid)
        lines.append(f"{port.device}\t{ids}\t{port.description}"
                     + (f"\t<- {guess}" if guess else ""))
    return lines or ["no serial ports found (is the Uno plugged in? `dmesg | tail` tells)"]


def flash(port: str, hex_file: Path | None = None) -> None:
    """Flash an image with avrdude through the Uno's Optiboot bootloader."""
    image = Path(hex_file) if hex_file else paths.built(paths.FIRMWARE_HEX)
    if not image.is_file():
        raise RigError(f"--hex {image}: no such file; build it with `make firmware`")
    if not Path(port).exists():
        raise RigError(f"--port {port}: no such port; `rig ports` lists the serial ports")
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise RigError("avrdude is not installed; `make setup` installs it")
    cmd = [avrdude, "-c", "arduino", "-p", "m328p", "-P", port, "-b", "115200", "-D",
           "-U", f"flash:w:{image}:i"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise RigError(f"avrdude failed to flash {port}:\n{tail}\nhint: check the port, press "
                       "reset just before flashing, or close any program holding the port")
