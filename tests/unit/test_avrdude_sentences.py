"""avrdude's verify error as one sentence, from what Debian's avrdude 7.1 printed verifying
build/firmware/ins.hex against a blank emulated Uno (the session of `rig sim serve --blank`).
The live cases, avrdude against a worn flash page and another chip's signature, are in
tests/hil/test_uno_boot.py."""

from pathlib import Path

from rig.targets.avrdude import avrdude_failure, sync_lost_without_dtr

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


# what avrdude 7.1 printed on the pty of a blank emulated Uno slower than real time (a load of
# 12 on 2 cores, two boards flashed at once): Optiboot's answers to its first syncs came after
# avrdude had stopped draining them
OUT_OF_STEP = """\
avrdude OS error: ioctl("TIOCMGET"): Inappropriate ioctl for device
avrdude OS error: ioctl("TIOCMGET"): Inappropriate ioctl for device


avrdude error: protocol expects OK byte 0x10 but got 0x14

avrdude error: protocol expects sync byte 0x14 but got 0x04
avrdude error: protocol expects sync byte 0x14 but got 0x10
avrdude error: initialization failed, rc=-1
        - double check the connections and try again
        - use -B to set lower ISP clock frequency, e.g. -B 125kHz
        - use -F to override this check

avrdude error: unknown response=0x04
avrdude OS error: ioctl("TIOCMGET"): Inappropriate ioctl for device

avrdude done.  Thank you.
"""


def test_avrdude_out_of_step_on_a_port_without_dtr_is_a_reopen_then_one_sentence():
    assert sync_lost_without_dtr(OUT_OF_STEP)  # rig flash opens the port again
    assert not sync_lost_without_dtr(VERIFY_ERROR)  # written, read back: no reopen
    assert not sync_lost_without_dtr(OUT_OF_STEP.replace('ioctl("TIOCMGET")', "x"))  # DTR
    said = avrdude_failure(OUT_OF_STEP, "/dev/pts/3", Path("ins.hex"))
    assert said == ("avrdude lost step with the bootloader on /dev/pts/3 (it read the answer "
                    "to an earlier command): another program may be reading the port, or an "
                    "emulated board runs slower than real time; close that and flash again")
