"""avrdude's verify error as one sentence, from what Debian's avrdude 7.1 printed verifying
build/firmware/ins.hex against a blank emulated Uno (the session of `rig sim serve --blank`;
run live, avrdude against the emulator's running firmware loses Optiboot's sync on a loaded
host, so the live case is not in CI)."""

from pathlib import Path

from rig.targets.avrdude import avrdude_failure

VERIFY_ERROR = """\
avrdude: AVR device initialized and ready to accept instructions
avrdude: device signature = 0x1e950f (probably m328p)
avrdude: verifying flash memory against build/firmware/ins.hex

Reading | ################################################## | 100% 10.06s

avrdude warning: verification mismatch
        device 0xff != input 0x43 at addr 0x0000 (error)
avrdude error: verification mismatch
avrdude OS error: ioctl("TIOCMGET"): Inappropriate ioctl for device

avrdude done.  Thank you.
"""


def test_a_verify_error_names_the_first_byte_that_differs():
    said = avrdude_failure(VERIFY_ERROR, "/dev/ttyACM0", Path("ins.hex"))
    assert said == ("the flash of the Uno on /dev/ttyACM0 does not read back as ins.hex "
                    "(device 0xff != input 0x43 at addr 0x0000): flash it again, and if it "
                    "persists the chip's flash is worn")
