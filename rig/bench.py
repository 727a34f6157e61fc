"""A real Uno on the bench: finding it, flashing it, and running plans on it (injected counts,
or a person on the fixtures while the firmware reads its own sensor)."""

import bisect
import itertools
import os
import re
import select
import shutil
import subprocess
import termios
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from intelhex import IntelHex, IntelHexError
from serial.tools import list_ports

from rig import FixtureNotPerformed, RigError, motion, mpu6050, paths
from rig.link import Link, LinkClosed
from rig.target import INTERNAL_RATE_HZ, Capture, capabilities, concat_truth
from rig.tlog import TlogWriter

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
        where = re.search(r"(first mismatch at byte 0x[0-9a-f]+|page addr 0x[0-9a-f]+)", text)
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


class SerialTarget:
    """A real Uno on a serial port (or anything that speaks like one: the emulator on a pty).

    `inject` mode sets the plan's parameters and RIG_CAL_SETs first, then streams its sensor data
    as RIG_INJECT raw counts at the profile's rate, quantised on the host by rig.mpu6050 exactly
    as the emulated chip would (docs/interfaces.md, "Bench inject mode"); `physical` mode
    prompts a person through the fixtures instead (`prompt(step)` for each `Step`, on the
    terminal by default) while the firmware estimates from its own sensor.
    """

    emulated = False

    def __init__(self, port: str, *, baud: int = 1_000_000, firmware=None, mode: str = "inject",
                 handshake_s: float = 5.0, prompt=None):
        self.name = f"serial:{port}"
        self.port, self.mode = port, mode
        self.max_rate_hz = capabilities(self.name, mode)["max_rate_hz"]
        self.prompt = prompt if prompt is not None else terminal_prompt
        self.link = Link(port, baud=baud)
        try:
            self.boot = self._handshake(handshake_s, firmware)
        except BaseException:
            self.link.close()
            raise

    def _handshake(self, timeout: float, firmware):
        """Opening the port resets a Uno (DTR): Optiboot waits 1.4 s for avrdude (docs/uno-boot.md),
        then the firmware boots and announces itself. A port that does not reset the board (a
        board without auto-reset, the harness's plain pty) is asked for the boot info after
        half the timeout, past Optiboot's window: bytes sent into it are STK500 commands to
        the bootloader. The hashes must match."""
        from rig import dialect
        m = dialect.module()
        try:
            boot = self.link.wait_for("RIG_BOOT_INFO", timeout=timeout / 2)
        except RigError:
            self.link.send(_command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_RIG_BOOT_INFO))
            boot = self.link.wait_for("RIG_BOOT_INFO", timeout=timeout / 2)
        if boot.dialect_hash != dialect.dialect_hash():
            raise RigError(f"the Uno on {self.port} speaks another MAVLink dialect "
                           f"({boot.dialect_hash:#010x}, host {dialect.dialect_hash():#010x}); "
                           "flash this build with --rig-flash or `rig flash`")
        expected = _build_hash(firmware)
        if expected is not None and boot.fw_hash != expected:
            raise RigError(f"the Uno on {self.port} runs firmware {boot.fw_hash:#010x}, this "
                           f"build is {expected:#010x}; flash it with --rig-flash or `rig flash`")
        return boot

    def _set_params(self, plan) -> list:
        """PARAM_SETs go first, each waiting for its reply: the chip's configuration must be
        known before the counts are quantised for it. Returns the replies."""
        replies = []
        for _, msg in sorted(plan.messages, key=lambda x: x[0]):
            if msg.get_type() == "PARAM_SET":
                self.link.send(msg)
                name = _param_name(msg)
                replies.append(self.link.wait_for("PARAM_VALUE", timeout=2.0,
                                                  condition=lambda v, n=name: v.param_id == n))
        return replies

    def _chip_settings(self, factory_offsets) -> tuple[mpu6050.ChipSettings, list]:
        """The chip's register settings as the firmware configured them (its parameters), and
        the parameter list it sent."""
        from rig import dialect
        m = dialect.module()
        self.link.send(m.MAVLink_param_request_list_message(1, 1))
        values, count, listed = {}, None, []
        while count is None or len(values) < count:
            v = self.link.wait_for("PARAM_VALUE", timeout=2.0)
            values[v.param_id] = v.param_value
            count = v.param_count
            listed.append(v)
        rate = int(values.get("RATE_HZ", 1000))
        return mpu6050.ChipSettings(
            afs_sel=mpu6050.ACCEL_RANGE_G.index(int(values.get("ACC_FS", 2))),
            fs_sel=mpu6050.GYRO_RANGE_DPS.index(int(values.get("GYR_FS", 250))),
            dlpf_cfg=int(values.get("DLPF_CFG", 0)), smplrt_div=1000 // rate - 1,
            accel_offsets=factory_offsets), listed

    def close(self) -> None:
        self.link.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def execute(self, plan, unit, *, rate_hz: int | None = None, tlog=None, progress=None):
        """Run the plan: stream it as injected raw counts (`inject`), or have a person perform
        it on the fixtures (`physical`); either way collect what comes back as a Capture.
        rate_hz: the firmware's sample rate during a physical run, by default the RATE_HZ the
        plan sets or else the rate the board booted with (its EEPROM may hold another)."""
        self.link.new_session()
        if self.mode == "physical":
            planned = [msg.param_value for _, msg in plan.messages
                       if msg.get_type() == "PARAM_SET" and _param_name(msg) == "RATE_HZ"]
            rate = rate_hz or int(planned[-1] if planned else self.boot.rate_hz)
            return self._perform(plan, rate, tlog, progress)
        return self._inject(plan, unit, tlog, progress)

    def _switch_source(self, source: int):
        """Select the firmware's sample source and wait for its acknowledgement; the switch
        restarts the estimation core, and the firmware is back SOURCE_SWITCH_S later."""
        from rig import dialect
        m = dialect.module()
        self.link.send(_command(m.MAV_CMD_RIG_SET_SOURCE, source))
        ack = self.link.wait_for("COMMAND_ACK", timeout=2.0,
                                 condition=lambda a: a.command == m.MAV_CMD_RIG_SET_SOURCE)
        time.sleep(SOURCE_SWITCH_S)
        return ack

    def reboot(self) -> None:
        """Restart the firmware (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: a watchdog reset, which
        Optiboot passes straight to it) and wait until it announces itself again: the next
        session starts from what its EEPROM holds, as after a power cycle."""
        from rig import dialect
        m = dialect.module()
        before = self.boot.boot_count
        self.link.send(_command(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1))
        try:
            # its acknowledgement may be lost in a full transmit ring; the new boot is not
            answer = self.link.wait_for(
                ("RIG_BOOT_INFO", "COMMAND_ACK"), timeout=REBOOT_TIMEOUT_S,
                condition=lambda x: x.boot_count != before if x.get_type() == "RIG_BOOT_INFO"
                else (x.command == m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN
                      and x.result != m.MAV_RESULT_ACCEPTED))
        except RigError:
            raise RigError(f"the Uno on {self.port} did not boot again within "
                           f"{REBOOT_TIMEOUT_S:g} s of MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN") from None
        if answer.get_type() == "COMMAND_ACK":
            raise RigError(f"the Uno on {self.port} refused MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN "
                           f"(MAV_RESULT {answer.result}); flash this build with `rig flash`")
        self.boot = answer

    @contextmanager
    def _receiving(self, messages: list, tlog, due: "_Due | None" = None,
                   stamps: list | None = None, answered: "_Answered | None" = None):
        """Append everything the board sends to `messages` (and the .tlog, which holds the
        whole session, the messages so far included) from a thread while the block runs, and
        send each of `due`'s messages once the records reach its sample count; `stamps` gets
        the host's monotonic time each message was read at; `answered` follows the injected
        samples' records. Yields a list that receives the error if the port goes away
        (unplugged)."""
        log = TlogWriter(tlog) if tlog else None
        if log is not None:
            log.write(messages)
        stop, closed = threading.Event(), []

        def reader():
            try:
                while not stop.is_set():
                    got = self.link.recv(0.05)
                    if stamps is not None and got:
                        stamps.extend([time.monotonic()] * len(got))
                    messages.extend(got)
                    if log is not None and got:
                        log.write(got)
                    if due is not None:
                        due.send_through(got)
                    if answered is not None:
                        answered.note(got)
            except LinkClosed as e:
                closed.append(str(e))

        thread = threading.Thread(target=reader, name="rig-bench-reader", daemon=True)
        thread.start()
        try:
            yield closed
        finally:
            stop.set()
            thread.join(timeout=2)
            if log is not None:
                log.close()

    def _inject(self, plan, unit, tlog, progress):
        """Stream the plan as injected raw counts, paced to real time, and collect what comes
        back."""
        from rig import dialect, imu

        m = dialect.module()
        sensor = imu.Sensor(unit.preset, unit.seed)
        setup = self._set_params(plan)
        for _, msg in plan.messages:  # in place before the first sample, each with its echo
            if msg.get_type() == "RIG_CAL_SET":
                self.link.send(msg)
                setup.append(self.link.wait_for("RIG_CAL_SET", timeout=ECHO_TIMEOUT_S,
                                                condition=lambda e, s=msg.sensor: e.sensor == s))
        setup.append(self._switch_source(m.RIG_SOURCE_INJECTION))
        settings, listed = self._chip_settings(sensor.chip.accel_factory_offsets)
        quantiser = mpu6050.Quantiser(settings)
        # the chip latches every step-th internal sample; RIG_INJECT counts the latched ones
        # one by one (the firmware takes a gap for samples lost on the way)
        step = 1 + settings.smplrt_div
        tlm_div = int(next((v.param_value for v in listed if v.param_id == "TLM_DIV"), 1))
        answered = _Answered(m.RIG_SAMPLE_INJECTED)
        # the boot info came with the handshake: the session starts from it
        messages, truth_parts = [self.boot, *setup, *listed], []
        started = time.monotonic()
        period = step / INTERNAL_RATE_HZ
        send_at = started
        error = None
        with self._receiving(messages, tlog, answered=answered) as closed:
            try:
                pending = sorted((x for x in plan.messages
                                  if x[1].get_type() not in ("PARAM_SET", "RIG_CAL_SET")),
                                 key=lambda x: x[0])
                for truth, inputs in sensor.stream(plan.profile, chunk=50):
                    counts = quantiser.push(inputs.accel, inputs.gyro, inputs.temperature)
                    for i, k in enumerate(counts.index):
                        while pending and pending[0][0] <= k:
                            self.link.send(pending.pop(0)[1])
                        # One sample a period, never a burst to catch up, and never more
                        # than the firmware's receive ring holds unanswered: a host or a link
                        # late by a few periods that delivered them back to back would lose
                        # samples. The sample index is the firmware's clock here, so a late
                        # one is only late.
                        j = int(k) // step
                        answered.wait(j - INJECT_WINDOW * tlm_div, INJECT_WAIT_S)
                        delay = send_at - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                        send_at = max(send_at, time.monotonic()) + period
                        self.link.send(m.MAVLink_rig_inject_message(
                            j, counts.accel[i].tolist(), counts.gyro[i].tolist(),
                            int(counts.temp[i])))
                    truth_parts.append(truth)
                    if progress is not None:
                        progress(float(truth.t[-1]))
                time.sleep(0.2)  # the last records on their way
            except RigError as e:
                error = str(e)
            finally:
                try:
                    self.link.send(_command(m.MAV_CMD_RIG_SET_SOURCE, m.RIG_SOURCE_SENSOR))
                except RigError:
                    pass
        if closed:
            error = closed[0]
        truth = concat_truth(truth_parts)
        # An injected sample's record carries the host's index; the sensor's, sent before the
        # switch took, stand for no stimulus (-1)
        stim = np.array([step * r.sample if r.flags & m.RIG_SAMPLE_INJECTED else -1
                         for r in messages if r.get_type() == "RIG_SAMPLE"], dtype=np.int64)
        return Capture(messages=messages, truth=truth, sample_stim=stim,
                       link=self.link.stats.as_dict(), events=None, sim_s=len(truth) / 1000,
                       wall_s=time.monotonic() - started, error=error)

    def _perform(self, plan, rate_hz: int, tlog, progress):
        """Physical mode: prompt the person through the plan's steps while the firmware
        estimates from its own sensor, then place its records on the profile as performed.

        Each rest is timed by the firmware's sample count; a move lasts from the first record
        the firmware's stillness detector clears to the first it sets again once the operator
        has answered. The performed profile is the plan's with those durations, so its truth
        is exact at rest (the start pose, the fixtures' stops) and only a model in between:
        the Capture says so (truth_at_rest_only), and the motion's own metrics are null."""
        steps = fixture_steps(plan.profile)  # a profile the fixtures cannot perform fails here
        commands = _step_commands(plan, steps, rate_hz)
        from rig import dialect
        m = dialect.module()
        self.prompt(steps[0])  # the unit at its start pose before the core restarts there
        setup = self._set_params(plan)
        setup.append(self._switch_source(m.RIG_SOURCE_SENSOR))
        while got := self.link.recv(0):  # records from before the restart: not the run's
            setup.extend(got)
        messages = [self.boot, *setup]
        stamps = [float("nan")] * len(messages)  # read before the session: not timed
        started = time.monotonic()
        records = _Records(messages, len(messages), rate_hz)
        due = _Due(self.link)
        starts, error, not_performed = None, None, False
        with self._receiving(messages, tlog, due, stamps) as closed:
            try:
                starts = self._prompt_through(steps[1:], records, progress, due, commands[1:])
                due.wait_for_echoes()
                time.sleep(0.2)  # the last records on their way
            except RigError as e:
                error, not_performed = str(e), isinstance(e, FixtureNotPerformed)
        if closed:
            error, not_performed = closed[0], False
        is_record = [r.get_type() == "RIG_SAMPLE" for r in messages]
        counts = np.array([r.sample for r, y in zip(messages, is_record, strict=True) if y],
                          dtype=np.int64)
        received = np.array([t for t, y in zip(stamps, is_record, strict=True) if y])
        # the records read before the switch (setup) are not the run's: they may even come
        # from before a reboot, whose sample count was higher
        in_session = np.array([i >= records.skip for i, y in enumerate(is_record) if y],
                              dtype=bool)
        if error is None:
            truth = performed(plan.profile, np.diff(starts) / rate_hz).truth(INTERNAL_RATE_HZ)
            # the firmware counts its samples since boot: the run starts at the first step
            stim = np.where(in_session & (counts >= starts[0]), np.round(
                (counts - starts[0]) * INTERNAL_RATE_HZ / rate_hz), -1).astype(np.int64)
            stim[stim >= len(truth)] = -1  # the records that came after the plan's end
        else:  # nothing is aligned: the run's error is what it reports
            truth, stim = plan.profile.truth(INTERNAL_RATE_HZ), np.full(counts.shape, -1)
        return Capture(messages=messages, truth=truth, sample_stim=stim,
                       link=self.link.stats.as_dict(), events=None, sim_s=len(truth) / 1000,
                       wall_s=time.monotonic() - started, error=error, truth_at_rest_only=True,
                       not_performed=not_performed, received_s=received)

    def _prompt_through(self, steps: list, records: "_Records", progress, due: "_Due",
                        commands: list) -> np.ndarray:
        """Prompt each step and follow it in the record stream; a rest's commands (commands[i]
        for steps[i]: sample offsets from its start, messages) go out as its records reach
        them. Returns the firmware's sample count at the start of every plan segment, and at
        the end of the last."""
        first = records.first(0, None, RECORD_TIMEOUT_S,
                              "the Uno sent no RIG_SAMPLE after the switch to its sensor")
        starts, move_from = [first], first
        for step, step_commands in zip(steps, commands, strict=True):
            begin = starts[-1]
            for offset, msg in step_commands:
                due.add(begin + offset, msg)
            self.prompt(step)
            if step.kind == "still":
                nominal = begin + np.cumsum([round(d * records.rate_hz) for d in step.durations])
                end = int(nominal[-1])
                took = step.seconds * 1.5 + 5.0
                records.first(end, None, took, f"{step.seconds:g} s of samples took the Uno "
                              f"more than {took:g} s during '{step.text}'", progress)
                if records.calibration_failed_since(begin):
                    # the firmware's calibration judged this rest and failed (it moved, or
                    # never converged): its verdict is the run's, and the stillness detector
                    # of an uncalibrated sensor has nothing to add
                    starts += nominal.tolist()
                    move_from = end
                    continue
                settled = records.first(
                    begin, True, STILL_TIMEOUT_S,
                    f"the firmware never saw the unit still during '{step.text}' (its "
                    "stillness detector: ZUPT_ACC_MG, ZUPT_GYR_DPS, ZUPT_MS); is it resting, "
                    "and its sensor calibrated at rest and stored (MAV_CMD_PREFLIGHT_CALIBRATION, "
                    "MAV_CMD_PREFLIGHT_STORAGE)?")
                moved = records.moved_after_still(begin, end)
                if moved is not None:
                    raise RigError(f"the unit moved during '{step.text}', "
                                   f"{(moved - begin) / records.rate_hz:.1f} s into it; run "
                                   "it again with hands off the fixture")
                starts += nominal.tolist()
                move_from = max(end, settled)
            else:
                answered = records.newest()
                moving = records.first(
                    move_from, False, MOVE_TIMEOUT_S,
                    f"the firmware saw no move within {MOVE_TIMEOUT_S:g} s of '{step.text}'",
                    error=FixtureNotPerformed)
                # the rest before it lasted until the move began, which the detector noticed
                # up to STILL_LAG samples late
                starts[-1] = max(moving - STILL_LAG, starts[-2] + 1)
                stopped = records.first(
                    max(moving, answered), True, MOVE_TIMEOUT_S + step.seconds,
                    f"the firmware saw no stop within {MOVE_TIMEOUT_S + step.seconds:g} s of "
                    f"'{step.text}'; let the fixture rest at its stop", progress,
                    error=FixtureNotPerformed)
                starts.append(stopped)
        return np.array(starts, dtype=np.int64)


# A RIG_INJECT (30 bytes, ~90 cycles a byte to take in) and a record each sample are more than
# the loop has in real time at 1 kHz: held to INJECT_WINDOW, the stream slows to ~430 samples a
# second (against the emulator; unpaced, the receive ring overflowed and 7-10 % were lost), and
# the duty is then not the rate's. At 500 Hz (rig.target.INJECT_MAX_HZ) the loop keeps up (~72 %
# busy at the full rate), and the window (two samples over a ~4.5 ms round trip) holds the
# stream to ~440 a second.
# Injected samples unanswered at most: the firmware's 64-byte receive ring holds two frames.
# (Two frames back to back never lost one in 4,000 against the emulator; three lost 7, four
# one in four.)
INJECT_WINDOW = 2
INJECT_WAIT_S = 0.1  # for an answer, past which the sample goes anyway (a record dropped)
SOURCE_SWITCH_S = 0.3  # the firmware restarts its core on a source switch (~0.2 s today)
REBOOT_TIMEOUT_S = 5.0  # from MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN to the new RIG_BOOT_INFO


def _command(cmd: int, p1: float = 0.0):
    from rig import dialect
    m = dialect.module()
    return m.MAVLink_command_long_message(1, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0)


def _param_name(msg) -> str:
    """A PARAM_SET's parameter name (the generated code gives bytes or str)."""
    return msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()


def _build_hash(firmware) -> int | None:
    """The build hash of the image the host expects on the board, if it was built here."""
    if firmware is not None:
        hash_file = Path(firmware).with_suffix(".hash")
    else:
        hash_file = paths.FIRMWARE_HASH
    return int(hash_file.read_text().strip(), 16) if hash_file.exists() else None


# ---- physical mode: a person moves the unit on the fixtures ---------------------------------

IN_REST_MESSAGES = ("COMMAND_LONG", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "RIG_CAL_SET")
"""What physical mode sends during a rest. A RIG_CAL_SET restarts the core, its stillness
detector with it: the rest check starts over at its echo (as after a calibration), and nothing
more is sent until the echo came (the firmware's receive ring holds one frame meanwhile)."""
ECHOED = ("RIG_CAL_SET",)  # answered by their echo, each awaited before the next message
ECHO_TIMEOUT_S = 1.0  # for an echo; without one the session's judge finds it missing


def _step_commands(plan, steps: list, rate_hz: int) -> list[list]:
    """The plan's messages other than PARAM_SET (those go first) by the step they fall in:
    for each step, (firmware samples from the step's start, message), the plan's 1 kHz sample
    indices taken on the nominal step durations. A person's move has no sample clock, so a
    message in one, or after the profile's end, is refused in one sentence."""
    ends = np.cumsum([s.seconds for s in steps])
    commands = [[] for _ in steps]
    for index, msg in sorted(plan.messages, key=lambda x: x[0]):
        if msg.get_type() == "PARAM_SET":
            continue
        t = index / INTERNAL_RATE_HZ
        if msg.get_type() not in IN_REST_MESSAGES:
            raise RigError(f"physical mode sends PARAM_SET first and {', '.join(IN_REST_MESSAGES)} "
                           f"during rests, and the plan's {msg.get_type()} at {t:g} s is none of "
                           "them")
        i = int(np.searchsorted(ends, t, side="right"))
        if i == len(steps):
            raise RigError(f"the plan's {msg.get_type()} at {t:g} s comes at or after the end of "
                           f"profile '{plan.profile.name}' ({ends[-1]:g} s)")
        if steps[i].kind != "still":
            raise RigError(f"physical mode sends commands while the unit rests, and the plan's "
                           f"{msg.get_type()} at {t:g} s falls in the move '{steps[i].text}'")
        offset = t - (ends[i] - steps[i].seconds)
        commands[i].append((int(round(offset * rate_hz)), msg))
    return commands


class _Answered:
    """The newest injected sample the board has sent its record of (a record every TLM_DIV
    samples), for the host to wait on."""

    def __init__(self, injected_flag: int):
        self._flag = injected_flag
        self._newest = -1
        self._changed = threading.Condition()

    def note(self, got: list) -> None:
        newest = max((r.sample for r in got if r.get_type() == "RIG_SAMPLE"
                      and r.flags & self._flag), default=None)
        if newest is not None:
            with self._changed:
                self._newest = max(self._newest, newest)
                self._changed.notify_all()

    def wait(self, sample: int, timeout: float) -> None:
        """Until the record of `sample` or a later one came, or timeout seconds passed."""
        with self._changed:
            self._changed.wait_for(lambda: self._newest >= sample, timeout)


class _Due:
    """Messages for the board at firmware sample counts: the reader thread sends each once a
    record of that count or later has come (within one read of the port). After a message the
    firmware answers with its echo (ECHOED: it restarts the core meanwhile), the next waits for
    that echo, or ECHO_TIMEOUT_S."""

    def __init__(self, link: Link):
        self.link = link
        self._lock = threading.Lock()
        self._items: list = []  # (sample count, order added, message), sorted
        self._order = itertools.count()
        self._awaiting = None  # (message type, sensor, host deadline) of an echo due
        self._echoed = threading.Event()
        self._echoed.set()

    def add(self, count: int, msg) -> None:
        with self._lock:
            bisect.insort(self._items, (count, next(self._order), msg))

    def send_through(self, got: list) -> None:
        """Send what the newest record among `got` makes due."""
        if self._awaiting is not None:
            kind, sensor, deadline = self._awaiting
            if any(m.get_type() == kind and m.sensor == sensor for m in got) \
                    or time.monotonic() > deadline:
                self._awaiting = None
                self._echoed.set()
            else:
                return
        newest = max((m.sample for m in got if m.get_type() == "RIG_SAMPLE"), default=None)
        if newest is None:
            return
        with self._lock:
            k = bisect.bisect_right(self._items, (newest, float("inf")))
            ready, self._items = self._items[:k], self._items[k:]
        for i, (_, _, msg) in enumerate(ready):
            self.link.send(msg)
            if msg.get_type() in ECHOED:
                self._echoed.clear()
                self._awaiting = (msg.get_type(), msg.sensor, time.monotonic() + ECHO_TIMEOUT_S)
                with self._lock:  # the rest go out after the echo
                    for item in ready[i + 1:]:
                        bisect.insort(self._items, item)
                return

    def wait_for_echoes(self) -> None:
        """Until the echo of the last echoed message came (or ECHO_TIMEOUT_S passed)."""
        self._echoed.wait(ECHO_TIMEOUT_S + 0.5)


RAIL_END_STOP_M = 1.2
"""The rail's end stop, from its start stop along +x (the push of fixtures/profiles/rail.toml)."""
TABLE_STOP_DEG = 90.0
"""The tilt table's stop, from flat, about either hinge (x or y)."""
STOP_REST_S = 1.5
"""The rest a move must end in: the estimate is read 0.5 s after the stop, the steady tilt from
1 s on (rig.analysis)."""
STOP_TOLERANCE_M, STOP_TOLERANCE_DEG = 1e-3, 0.5  # a pose within these is that stop
MOVE_TIMEOUT_S = 15.0  # from the operator's answer until the firmware sees the move begin
STILL_TIMEOUT_S = 5.0  # beyond a rest for the firmware's stillness detector to agree
STILL_LAG = 64  # samples the firmware's stillness detector may take to notice a move (ins.c)
RECORD_TIMEOUT_S = 2.0  # the firmware streams a record per sample: silence this long is a fault
OPERATOR_TIMEOUT_S = 600.0  # for the person at the fixture to press Enter
_AXIS_NAMES = {(1, 0, 0): "x", (0, 1, 0): "y", (0, 0, 1): "z"}


@dataclass(frozen=True)
class Step:
    """One instruction to the person at the fixture.

    kind: "ready" (bring the unit to its start pose; the run begins when they answer),
    "still" (keep it still: the target times it) or "move" (push the carriage or tilt the table
    to a stop; they answer once it rests there). durations: the nominal seconds of each plan
    segment the step performs (a rest may span several)."""

    kind: str
    text: str
    durations: tuple = ()

    @property
    def seconds(self) -> float:
        return float(sum(self.durations))


def _ordinal(n: int) -> str:
    return f"{n}{'th' if 10 <= n % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(n % 10, 'th')}"


def _axis_name(axis) -> str | None:
    """x, -y, ... for a unit vector along a coordinate axis, else None."""
    rounded = tuple(int(round(v)) for v in axis)
    if not np.allclose(axis, rounded, atol=1e-9):
        return None
    name = _AXIS_NAMES.get(tuple(abs(v) for v in rounded))
    return None if name is None else ("-" if sum(rounded) < 0 else "") + name


def _face(up) -> str | None:
    """The board's axis that points up (+x, -z, ...) when one does, within STOP_TOLERANCE_DEG:
    the unit rests on one of the tilt table's faces."""
    i = int(np.argmax(np.abs(up)))
    if abs(up[i]) < np.cos(np.radians(STOP_TOLERANCE_DEG)):
        return None
    return ("+" if up[i] > 0 else "-") + "xyz"[i]


def _move_text(seg, pos_end, up_end, tilt_deg: float, faces: bool, up_mid) -> str:
    """What the person does for one move, from where it ends: the position, the up direction
    (sensor axes) and the tilt from the start pose at its end. faces: the profile turns the
    table through its faces (the six-position calibration), and every turn is told by the
    board axis it ends with up; up_mid: the up direction halfway through the move."""
    if seg.kind == "translate":
        if pos_end[0] > RAIL_END_STOP_M / 2:
            return (f"push the carriage along the rail to its end stop ({RAIL_END_STOP_M:g} m "
                    f"along +x) in about {seg.duration:g} s")
        return f"push the carriage back to the rail's start stop in about {seg.duration:g} s"
    hinge = _axis_name(seg.axis).lstrip("-")
    degrees = abs(np.degrees(seg.amount))
    if hinge == "z":  # the base turned on the bench, about the vertical
        sense = "counterclockwise" if np.sign(seg.amount) * np.sum(seg.axis) > 0 \
            else "clockwise"
        return (f"turn the table's base on the bench {degrees:g}° {sense} (seen from above) to "
                f"its square stop in about {seg.duration:g} s, the board's {_face(up_end)} axis "
                "still up")
    if faces:
        halfway = f" (the board's {_face(up_mid)} axis up halfway)" \
            if degrees > 90 + STOP_TOLERANCE_DEG and _face(up_mid) else ""
        return (f"turn the table about its {hinge} hinge by {degrees:g}° in about "
                f"{seg.duration:g} s{halfway}, until the board's {_face(up_end)} axis points up")
    if tilt_deg < STOP_TOLERANCE_DEG:
        return f"tilt the table about its {hinge} hinge back flat in about {seg.duration:g} s"
    down = int(np.argmax(np.abs(up_end)))
    side = "up" if up_end[down] > 0 else "down"
    return (f"tilt the table about its {hinge} hinge to its {TABLE_STOP_DEG:g}° stop in about "
            f"{seg.duration:g} s, until the board's {'xyz'[down]} axis points {side}")


def fixture_steps(profile: motion.Profile) -> list[Step]:
    """The instructions that perform `profile` on the bench's fixtures, ready first; RigError
    in one sentence if a move does not end at rest at a fixture stop (the rail's start or end
    stop; the tilt table flat, at its stop, or on any face, turned about a hinge in steps of
    90°; its base turned on the bench about the vertical against its square stop in steps of
    90°): only there is the truth known."""
    segments = profile.segments
    ends = np.cumsum([s.duration for s in segments])
    at_ends = profile.evaluate(ends)
    ups, up_start = at_ends.up(), profile.evaluate([0.0]).up()[0]
    ups_mid = profile.evaluate(ends - np.array([s.duration for s in segments]) / 2).up()
    flat = motion.quat_rotate(profile.attitude, np.array([0.0, 0.0, 1.0]))[2]
    stops = (f"the rail stops at 0 and {RAIL_END_STOP_M:g} m along x; the tilt table turns "
             f"about its x and y hinges in steps of {TABLE_STOP_DEG:g}° (flat, at its stops, "
             f"or on any face) and its base about the vertical in steps of {TABLE_STOP_DEG:g}°; "
             "physical mode compares the estimate only there")
    if np.degrees(np.arccos(np.clip(flat, -1, 1))) > STOP_TOLERANCE_DEG:
        raise RigError(f"profile '{profile.name}' starts tilted, not at a fixture stop: {stops}")
    tilts = np.degrees(np.arccos(np.clip(ups @ up_start, -1, 1)))
    before = np.concatenate([[0.0], tilts[:-1]])
    # the six-position calibration: beyond flat and the 90° stops (over, or from stop to stop)
    faces = any(seg.kind == "rotate" and ((_axis_name(seg.axis) or "").lstrip("-") == "z"
                                          or tilts[i] > TABLE_STOP_DEG + STOP_TOLERANCE_DEG
                                          or min(tilts[i], before[i]) > STOP_TOLERANCE_DEG)
                for i, seg in enumerate(segments))
    still_only = all(seg.kind == "still" for seg in segments)
    steps = [Step("ready", "put the unit on the still fixture and let go" if still_only else
                  "put the unit on the tilt table flat, the board's +z axis up, and let go"
                  if faces else
                  "put the unit on the fixture at its start pose (the carriage at the rail's "
                  "start stop, the table flat) and let go")]
    moves = 0
    for i, seg in enumerate(segments):
        if seg.kind == "still":
            if steps[-1].kind == "still":
                steps[-1] = Step("still", steps[-1].text, steps[-1].durations + (seg.duration,))
            else:
                steps.append(Step("still", "keep the unit still", (seg.duration,)))
            continue
        moves += 1
        amount = f"{seg.amount:g} m" if seg.kind == "translate" \
            else f"{np.degrees(seg.amount):g}°"
        what = (f"the {_ordinal(moves)} move of profile '{profile.name}' ({seg.kind} {amount} "
                f"{'along' if seg.kind == 'translate' else 'about'} "
                f"{_axis_name(seg.axis) or list(seg.axis)})")
        pos = at_ends.pos[i]
        tilt = float(tilts[i])
        at_rail_stop = (np.all(np.abs(pos[1:]) < STOP_TOLERANCE_M)
                        and min(abs(pos[0]), abs(pos[0] - RAIL_END_STOP_M)) < STOP_TOLERANCE_M)
        # the rail runs along x, the table's hinges along x and y; its base turns about z
        hinge = (_axis_name(seg.axis) or "?").lstrip("-")
        if seg.kind == "translate":
            at_stop = at_rail_stop and min(tilt, abs(tilt - TABLE_STOP_DEG)) < STOP_TOLERANCE_DEG
            along_fixture = hinge == "x"
        else:
            steps_of_90 = np.degrees(abs(seg.amount)) / TABLE_STOP_DEG
            at_stop = (at_rail_stop and _face(ups[i]) is not None
                       and abs(steps_of_90 - round(steps_of_90)) * TABLE_STOP_DEG
                       < STOP_TOLERANCE_DEG and round(steps_of_90) >= 1)
            # about the vertical only while a board axis points up (the base on the bench)
            along_fixture = hinge in ("x", "y") or (hinge == "z" and _face(ups_mid[i]) is not None)
        if not (at_stop and along_fixture):
            raise RigError(f"{what} does not end at a fixture stop: {stops}")
        rest = 0.0
        for later in segments[i + 1:]:
            if later.kind != "still":
                break
            rest += later.duration
        if rest < STOP_REST_S:
            raise RigError(f"{what} is not followed by a rest of at least {STOP_REST_S:g} s at "
                           "its stop (a still or hold segment), where physical mode reads the "
                           "estimate")
        steps.append(Step("move", _move_text(seg, pos, ups[i], tilt, faces, ups_mid[i]),
                          (seg.duration,)))
        steps.append(Step("still", "keep the unit still at the stop"))  # its rest fills it
    return steps


def performed(profile: motion.Profile, durations) -> motion.Profile:
    """The profile as the person performed it: the same segments, each lasting as long as it
    took (seconds of the firmware's sample count)."""
    # a rest of less than a sample (rounded away) still needs a duration to be evaluated
    segments = [replace(seg, duration=max(float(d), 1e-3))
                for seg, d in zip(profile.segments, durations, strict=True)]
    return motion.Profile(profile.name, segments, description=profile.description,
                          gravity=profile.gravity,
                          temperature=float(profile.evaluate([0.0]).temperature[0]),
                          attitude=profile.attitude, mount=profile.mount)


def terminal_prompt(step: Step) -> None:
    """The person at the fixture, on the terminal (/dev/tty: pytest does not capture it). A
    rest is counted down; the start and a move wait for Enter."""
    try:
        tty = os.open("/dev/tty", os.O_RDWR | os.O_NOCTTY)
    except OSError:
        raise RigError("physical mode prompts the person at the fixture on a terminal and this "
                       "process has none (/dev/tty); run it at the bench from a terminal, "
                       "without pytest-xdist") from None
    try:
        if step.kind == "still":
            deadline = time.monotonic() + step.seconds
            while (left := deadline - time.monotonic()) > 0:
                os.write(tty, f"\rrig: {step.text}: {left:4.1f} s ".encode())
                time.sleep(min(left, 0.1))
            os.write(tty, f"\rrig: {step.text}: done  \n".encode())
            return
        termios.tcflush(tty, termios.TCIFLUSH)  # an Enter typed ahead answers nothing
        os.write(tty, f"\nrig: {step.text}; then press Enter ".encode())
        ready, _, _ = select.select([tty], [], [], OPERATOR_TIMEOUT_S)
        if not ready:
            raise RigError(f"nobody answered '{step.text}' within {OPERATOR_TIMEOUT_S:g} s")
        os.read(tty, 1024)  # the line typed: a terminal in canonical mode gives it whole
    finally:
        os.close(tty)


class _Records:
    """The RIG_SAMPLE records of a physical run as the reader thread appends them to
    `messages` (from index `skip` on): the firmware's sample count and STILL and CALIBRATING
    flags of each, where calibrations failed, and where the core restarted (a RIG_CAL_SET's
    echo)."""

    def __init__(self, messages: list, skip: int, rate_hz: int):
        from rig import dialect
        m = dialect.module()
        self.messages, self.seen, self.rate_hz = messages, skip, rate_hz
        self.skip = skip
        self.samples: list[int] = []
        self.still: list[bool] = []
        self.calibrating: list[bool] = []
        self.calibration_failures: list[int] = []
        """The sample count of the newest record when each failed RIG_CAL_STATUS came."""
        self.restarts: set[int] = set()
        """Indices into samples of the first record after each RIG_CAL_SET echo."""
        self._still_flag, self._calibrating_flag = m.RIG_SAMPLE_STILL, m.RIG_SAMPLE_CALIBRATING
        self._failed = (m.RIG_CAL_FAILED_MOVED, m.RIG_CAL_FAILED_NO_CONVERGENCE)

    def _update(self) -> None:
        n = len(self.messages)
        for msg in self.messages[self.seen:n]:
            if msg.get_type() == "RIG_SAMPLE":
                self.samples.append(msg.sample)
                self.still.append(bool(msg.flags & self._still_flag))
                self.calibrating.append(bool(msg.flags & self._calibrating_flag))
            elif msg.get_type() == "RIG_CAL_STATUS" and msg.state in self._failed:
                self.calibration_failures.append(self.samples[-1] if self.samples else -1)
            elif msg.get_type() == "RIG_CAL_SET":  # the echo: sent once the core restarted
                self.restarts.add(len(self.samples))
        self.seen = n

    def calibration_failed_since(self, begin: int) -> bool:
        self._update()
        return any(at >= begin for at in self.calibration_failures)

    def newest(self) -> int:
        self._update()
        return self.samples[-1] if self.samples else -1

    def first(self, since: int, still: bool | None, timeout: float, what: str,
              progress=None, error: type = RigError) -> int:
        """The sample count of the first record at or after `since` whose STILL flag is
        `still` (any record: None), waiting for it up to `timeout` s; error(what) then, or
        RigError if the records stop coming."""
        deadline = time.monotonic() + timeout
        i = bisect.bisect_left(self.samples, since)
        heard = time.monotonic()
        while True:
            before = len(self.samples)
            self._update()
            if len(self.samples) > before:
                heard = time.monotonic()
            for j in range(i, len(self.samples)):
                if self.samples[j] >= since and (still is None or self.still[j] == still):
                    return self.samples[j]
            i = max(i, len(self.samples))
            now = time.monotonic()
            if now > deadline:
                raise error(what)
            if now - heard > RECORD_TIMEOUT_S:
                raise RigError(f"the Uno sent no RIG_SAMPLE for {RECORD_TIMEOUT_S:g} s while "
                               f"waiting: {what}")
            if progress is not None and self.samples:
                progress((self.samples[-1] - self.samples[0]) / self.rate_hz)
            time.sleep(0.02)

    def moved_after_still(self, begin: int, end: int) -> int | None:
        """The sample count of the first record in [begin, end) that is not still although an
        earlier one in that span was (the unit moved during a rest), or None. A calibration
        judges the stillness of its own records, and restarts the core when it ends (the
        detector starts over): the span is judged again from its last calibrating record, and
        from a RIG_CAL_SET's echo (another restart)."""
        self._update()
        settled = False
        i = bisect.bisect_left(self.samples, begin)
        for j, (sample, still, calibrating) in enumerate(
                zip(self.samples[i:], self.still[i:], self.calibrating[i:], strict=True), i):
            if sample >= end:
                break
            if calibrating or j in self.restarts:
                settled = False
                if calibrating:
                    continue
            if settled and not still:
                return sample
            settled = settled or still
        return None
