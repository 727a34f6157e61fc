"""Flashing a Uno through its bootloader with stock avrdude (`rig flash`): the image checked
first, and every avrdude failure said in one sentence."""

import re
import shutil
import subprocess
from pathlib import Path

from intelhex import IntelHex, IntelHexError

from rig import RigError, paths


def flash(port: str, hex_file: Path | None = None) -> str:
    """Flash an image with avrdude through the Uno's Optiboot bootloader; says what it did and
    how long writing and verifying took."""
    image = Path(hex_file) if hex_file else paths.built(paths.FIRMWARE_HEX)
    check_image(image)
    if not Path(port).exists():
        raise RigError(f"--port {port}: no such port; `rig ports` lists the serial ports")
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise RigError("avrdude is not installed; `make setup` installs it")
    cmd = [avrdude, "-c", "arduino", "-p", "m328p", "-P", port, "-b", "115200", "-D",
           "-U", f"flash:w:{image}:i"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=FLASH_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise RigError(f"avrdude did not finish flashing {port} within {FLASH_TIMEOUT_S:g} s; "
                       "is another program holding the port?") from None
    if proc.returncode != 0:
        raise RigError(avrdude_failure(proc.stderr, port, image))
    written = re.search(r"(\d+) bytes of flash written", proc.stderr)
    took = re.findall(r"(Writing|Reading) \|[ #]*\| 100% ([\d.]+)s", proc.stderr)
    times = dict(took)
    return (f"flashed {image} onto {port}: {written.group(1) if written else '?'} B written in "
            f"{times.get('Writing', '?')} s, verified in {times.get('Reading', '?')} s")


FLASH_TIMEOUT_S = 180
"""A whole 32 KB image takes about 10 s to write and as long to verify at 115200 baud."""


def avrdude_failure(stderr: str, port: str, image: Path) -> str:
    """avrdude's complaint as one sentence: what went wrong and what to do."""
    text = stderr.lower()
    if "not in sync" in text or "not responding" in text:
        return (f"no bootloader answered avrdude on {port} (no STK500 sync): the wrong port, a "
                "board without Optiboot, or a bootloader at another baud rate than 115200")
    if "expected signature" in text or "double check chip" in text:
        found = re.search(r"device signature = (0x[0-9a-f]+)", text)
        return (f"the chip on {port} is not an ATmega328P (its signature is "
                f"{found.group(1) if found else 'another'}, an ATmega328P's 0x1e950f); "
                "flash it with its own board's image")
    if "verification" in text and ("mismatch" in text or "error" in text):
        where = re.search(r"(device 0x[0-9a-f]+ != input 0x[0-9a-f]+ at addr 0x[0-9a-f]+|"
                          r"first mismatch at byte 0x[0-9a-f]+|page addr 0x[0-9a-f]+)", text)
        return (f"the flash of the Uno on {port} does not read back as {image} "
                f"({where.group(1) if where else 'verification mismatch'}): flash it again, "
                "and if it persists the chip's flash is worn")
    if "out of range" in text:
        return (f"{image} does not fit the ATmega328P's flash below the bootloader; rebuild it "
                "within 32,256 B")
    tail = stderr.strip().splitlines()[-1] if stderr.strip() else "no message"
    return f"avrdude failed to flash {port} ({tail}); check the port and close any program " \
           "holding it"


APPLICATION_BYTES = 32_256
"""The ATmega328P's flash below Optiboot (which has the top 512 B)."""


def check_image(image: Path) -> None:
    """An Intel HEX that avrdude can write below the bootloader, or RigError saying what it is
    not (checked before avrdude, which takes a minute to fail on a wrong file)."""
    if image.is_dir():
        raise RigError(f"--hex {image}: is a directory; give the .hex file (build/firmware/"
                       "ins.hex, or the Arduino IDE's \"Export compiled binary\")")
    if not image.is_file():
        raise RigError(f"--hex {image}: no such file; build it with `make firmware`")
    try:
        data = IntelHex(str(image))
    except (IntelHexError, UnicodeDecodeError, OSError) as e:
        raise RigError(f"--hex {image}: not a valid Intel HEX file ({e}); give the .hex "
                       "the build made (avr-objcopy -O ihex)") from None
    if not len(data):
        raise RigError(f"--hex {image}: holds no data to flash")
    if data.maxaddr() >= APPLICATION_BYTES:
        raise RigError(f"--hex {image}: reaches address {data.maxaddr():#06x}, past the "
                       f"{APPLICATION_BYTES} B below the Uno's bootloader")
