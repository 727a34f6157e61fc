"""A real Uno on the bench: finding it and flashing it."""

import shutil
import subprocess
from pathlib import Path

from serial.tools import list_ports

from rig import RigError, mpu6050, paths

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


class SerialTarget:
    """A real Uno on a serial port (or anything that speaks like one: the emulator on a pty).

    `inject` mode streams the plan's sensor data as RIG_INJECT raw counts at the profile's rate,
    quantised on the host by rig.mpu6050 exactly as the emulated chip would; `physical` mode
    prompts a person through the fixture instead.
    """

    emulated = False

    def __init__(self, port: str, *, baud: int = 1_000_000, firmware=None, mode: str = "inject",
                 handshake_s: float = 5.0, prompt=input):
        from rig.link import Link
        self.name = f"serial:{port}"
        self.port, self.mode, self.prompt = port, mode, prompt
        self.link = Link(port, baud=baud)
        try:
            self.boot = self._handshake(handshake_s, firmware)
        except BaseException:
            self.link.close()
            raise

    def _handshake(self, timeout: float, firmware):
        """Opening the port resets a Uno (DTR): Optiboot runs about a second, then the firmware
        boots and announces itself. A port that does not reset the board (a pty, a board
        without auto-reset) is asked for the boot info instead. The hashes must match."""
        from rig import dialect
        m = dialect.module()
        try:
            boot = self.link.wait_for("RIG_BOOT_INFO", timeout=timeout / 2)
        except RigError:
            self.link.send(_command(REQUEST_MESSAGE, m.MAVLINK_MSG_ID_RIG_BOOT_INFO))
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
                name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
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

    def execute(self, plan, unit, *, rate_hz: int = 1000, tlog=None, progress=None):
        """Stream the plan as injected raw counts in real time and collect what comes back."""
        import threading
        import time

        import numpy as np

        from rig import dialect, imu
        from rig.link import LinkClosed
        from rig.target import Capture, concat_truth
        from rig.tlog import TlogWriter

        if self.mode == "physical":
            raise RigError("physical mode needs a person at the fixture; run the suite with "
                           "--rig-mode physical at the bench")
        m = dialect.module()
        sensor = imu.Sensor(unit.preset, unit.seed)
        setup = self._set_params(plan)
        # The switch restarts the estimation core; the link waits until the firmware is back.
        self.link.send(_command(m.MAV_CMD_RIG_SET_SOURCE, m.RIG_SOURCE_INJECTION))
        setup.append(self.link.wait_for(
            "COMMAND_ACK", timeout=2.0, condition=lambda a: a.command == m.MAV_CMD_RIG_SET_SOURCE))
        time.sleep(SOURCE_SWITCH_S)
        settings, listed = self._chip_settings(sensor.chip.accel_factory_offsets)
        quantiser = mpu6050.Quantiser(settings)
        # the boot info came with the handshake: the session starts from it
        messages, truth_parts, stop = [self.boot, *setup, *listed], [], threading.Event()
        log = TlogWriter(tlog) if tlog else None
        if log is not None:
            log.write(messages)  # the .tlog holds the whole session, the handshake too

        closed = []  # the port went away (unplugged): the run's error, after all it received

        def reader():
            try:
                while not stop.is_set():
                    got = self.link.recv(0.05)
                    messages.extend(got)
                    if log is not None and got:
                        log.write(got)
            except LinkClosed as e:
                closed.append(str(e))

        thread = threading.Thread(target=reader, name="rig-bench-reader", daemon=True)
        thread.start()
        started = time.monotonic()
        error = None
        try:
            pending = sorted((x for x in plan.messages if x[1].get_type() != "PARAM_SET"),
                             key=lambda x: x[0])
            for truth, inputs in sensor.stream(plan.profile, chunk=50):
                counts = quantiser.push(inputs.accel, inputs.gyro, inputs.temperature)
                for i, k in enumerate(counts.index):
                    while pending and pending[0][0] <= k:
                        self.link.send(pending.pop(0)[1])
                    self.link.send(m.MAVLink_rig_inject_message(
                        int(k), counts.accel[i].tolist(), counts.gyro[i].tolist(),
                        int(counts.temp[i])))
                    delay = started + (k + 1) / 1000 - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                truth_parts.append(truth)
                if progress is not None:
                    progress(float(truth.t[-1]))
            time.sleep(0.2)  # the last records on their way
        except RigError as e:
            error = str(e)
        finally:
            stop.set()
            thread.join(timeout=2)
            try:
                self.link.send(_command(m.MAV_CMD_RIG_SET_SOURCE, m.RIG_SOURCE_SENSOR))
            except RigError:
                pass
            if log is not None:
                log.close()
        if closed:
            error = closed[0]
        truth = concat_truth(truth_parts)
        # injected samples carry the host's index, and the firmware echoes it in RIG_SAMPLE
        stim = np.array([r.sample for r in messages if r.get_type() == "RIG_SAMPLE"],
                        dtype=np.int64)
        return Capture(messages=messages, truth=truth, sample_stim=stim,
                       link=self.link.stats.as_dict(), events=None, sim_s=len(truth) / 1000,
                       wall_s=time.monotonic() - started, error=error)


REQUEST_MESSAGE = 512  # MAV_CMD_REQUEST_MESSAGE of common.xml, which the firmware answers
SOURCE_SWITCH_S = 0.3  # the firmware restarts its core on a source switch (~0.2 s today)


def _command(cmd: int, p1: float = 0.0):
    from rig import dialect
    m = dialect.module()
    return m.MAVLink_command_long_message(1, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0)


def _build_hash(firmware) -> int | None:
    """The build hash of the image the host expects on the board, if it was built here."""
    if firmware is not None:
        hash_file = Path(firmware).with_suffix(".hash")
    else:
        hash_file = paths.FIRMWARE_HASH
    return int(hash_file.read_text().strip(), 16) if hash_file.exists() else None
