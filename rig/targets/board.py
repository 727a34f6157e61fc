"""A real Uno on a serial port as a target: injected counts (inject mode), or the firmware
reading its own sensor while a person moves the unit (physical mode, rig.targets.physical)."""

import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rig import RigError, paths
from rig.mavlink import dialect
from rig.mavlink.link import Link, LinkClosed
from rig.mavlink.messages import command
from rig.mavlink.tlog import TlogWriter
from rig.model import imu, mpu6050
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.targets.base import Capture, concat_truth
from rig.targets.physical import ECHO_TIMEOUT_S, MessageSchedule, perform, terminal_prompt

# From opening the port to RIG_BOOT_INFO: a Uno takes ~1.6 s (Optiboot's wait, then the boot);
# an emulated one on a busy host several times that, and only a board that does not answer
# waits it all.
HANDSHAKE_S = 10.0


class SerialTarget:
    """A real Uno on a serial port (or anything that speaks like one: the emulator on a pty).

    `inject` mode sets the plan's parameters and RIG_CAL_SETs first, then streams its sensor data
    as RIG_INJECT raw counts at the profile's rate, quantised on the host by rig.model.mpu6050
    exactly as the emulated chip would (docs/interfaces.md, "Bench inject mode"); `physical` mode
    prompts a person through the fixtures instead (`prompt(step)` for each `Step`, on the
    terminal by default) while the firmware estimates from its own sensor.
    """

    emulated = False

    def __init__(self, port: str, *, baud: int = 1_000_000, firmware=None, mode: str = "inject",
                 handshake_s: float = HANDSHAKE_S, prompt=None):
        self.name = f"serial:{port}"
        self.port, self.mode = port, mode
        self.max_rate_hz = INJECT_MAX_HZ if mode == "inject" else 1000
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
        board without auto-reset, the harness's plain pty) is asked for the boot info once the
        firmware's HEARTBEAT shows it runs: bytes sent before that may reach Optiboot, as
        STK500 commands, for as long as the board takes to get past it (an emulated one on a
        loaded host, wall-clock seconds). The hashes must match."""
        m = dialect.module()
        boot = self.link.wait_for(("RIG_BOOT_INFO", "HEARTBEAT"), timeout=timeout)
        if boot.get_type() == "HEARTBEAT":
            self.link.send(command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_RIG_BOOT_INFO))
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
            return perform(self, plan, rate, tlog, progress)
        return self._inject(plan, unit, tlog, progress)

    def _switch_source(self, source: int):
        """Select the firmware's sample source and wait for its acknowledgement; the switch
        restarts the estimation core, and the firmware is back SOURCE_SWITCH_S later."""
        m = dialect.module()
        self.link.send(command(m.MAV_CMD_RIG_SET_SOURCE, source))
        ack = self.link.wait_for("COMMAND_ACK", timeout=2.0,
                                 condition=lambda a: a.command == m.MAV_CMD_RIG_SET_SOURCE)
        time.sleep(SOURCE_SWITCH_S)
        return ack

    def reboot(self) -> None:
        """Restart the firmware (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: a watchdog reset, which
        Optiboot passes straight to it) and wait until it announces itself again: the next
        session starts from what its EEPROM holds, as after a power cycle."""
        m = dialect.module()
        before = self.boot.boot_count
        self.link.send(command(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1))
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
    def _receiving(self, messages: list, tlog, due: "MessageSchedule | None" = None,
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
                    self.link.send(command(m.MAV_CMD_RIG_SET_SOURCE, m.RIG_SOURCE_SENSOR))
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



# Injected samples unanswered at most: the firmware's 64-byte receive ring holds two RIG_INJECT
# frames, and a third in flight overflows it.
INJECT_WINDOW = 2
# A RIG_INJECT (30 bytes, ~90 cycles a byte to take in) and a record each sample are more than
# the loop has at 1 kHz; at 500 Hz it keeps up (~72 % busy), and the window (two samples over a
# ~4.5 ms round trip) paces the stream to ~440 a second, so the duty is the rate's.
INJECT_MAX_HZ = 500
"""Samples a second a board takes injected."""
INJECT_WAIT_S = 0.1  # for an answer, past which the sample goes anyway (a record dropped)
SOURCE_SWITCH_S = 0.3  # the firmware restarts its core on a source switch (~0.2 s)
REBOOT_TIMEOUT_S = 5.0  # from MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN to the new RIG_BOOT_INFO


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


