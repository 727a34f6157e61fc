"""A person at a terminal, played by a test: the program under test gets a new pty as its
controlling terminal and each of its "press Enter" prompts is answered."""

import codecs
import os
import pty
import re
import select
import subprocess
import time
from collections.abc import Callable

from rig import paths

PROMPT = "press Enter"


def at_a_terminal(argv: list[str], answer: Callable[[int, str], bytes],
                  answered: Callable[[int], None] | None = None,
                  timeout: float = 60.0) -> tuple[str, int]:
    """Run argv with a new pty as its terminal. At the k-th prompt (from 0) the person types
    answer(k, asked), asked being what the terminal showed since the previous prompt; then
    answered(k) is called. Returns everything the terminal showed (without colours) and the
    exit status (-9: killed after `timeout` s)."""
    master, slave = pty.openpty()
    # setsid makes the pty the child's controlling terminal (its /dev/tty); subprocess starts it
    # without running Python in a fork of the test process, whose threads (the emulated
    # fixture's feeder) may hold locks. A person's Ctrl-C interrupts: SIGINT back to its default,
    # as a shell that runs the suite in the background (CI may) leaves it ignored for its jobs.
    child = subprocess.Popen(["setsid", "--wait", "--ctty", "env", "--default-signal=INT", *argv],
                             stdin=slave, stdout=slave, stderr=slave, cwd=paths.ROOT)
    # Our end of the slave stays open until the child is gone: a pty whose slave closes hangs
    # up, and Linux may then drop what the child wrote last (the master reads EIO); its exit is
    # told by poll() once nothing is left to read.
    shown, k, deadline = "", 0, time.monotonic() + timeout
    text = codecs.getincrementaldecoder("utf-8")(errors="replace")   # "°" may span two reads
    try:
        while time.monotonic() < deadline:
            asked = shown.split(PROMPT)
            if len(asked) - 1 > k:
                os.write(master, answer(k, asked[k]))
                if answered is not None:
                    answered(k)
                k += 1
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                shown += text.decode(os.read(master, 4096))
            elif child.poll() is not None:
                break
    finally:
        if child.poll() is None:
            child.kill()
        status = child.wait(timeout=10)
        os.close(master)
        os.close(slave)
    return re.sub(r"\x1b\[[0-9;]*m", "", shown), status
