"""The emulated Uno as a target: simavr's ATmega328P running the firmware, with the emulated
MPU6050 fed the profile's motion.

Emulated sessions are deterministic: every host-to-firmware byte travels in the stimulus
stream at a fixed sample index, so a run is a pure function of firmware, plan, preset and seed."""

import threading
import time
from pathlib import Path

import numpy as np

from rig import RigError, paths
from rig.mavlink.link import Link, LinkClosed
from rig.mavlink.tlog import EMULATED_EPOCH_US, SampleClock, restamp
from rig.model import imu
from rig.model.mpu6050 import INTERNAL_RATE_HZ
from rig.sim import Harness
from rig.sim.faults import message_cycles, reset_cause
from rig.sim.probes import RigSamples
from rig.targets.base import (
    CHUNK,
    CYCLES_PER_SAMPLE,
    CYCLES_PER_US,
    Capture,
    Plan,
    Unit,
    concat_truth,
)


class SimTarget:
    """The emulated Uno: simavr running the firmware, an emulated MPU6050 fed by the plan."""

    name = "sim"
    emulated = True
    mode = "emulated"
    max_rate_hz = 1000  # the sensor's full rate

    INSTRUMENTS = ("probes", "uart")
    """How a session learns each sample's outputs: read from the firmware's memory (probes),
    or from the RIG_SAMPLE records it sends (uart)."""

    def __init__(self, firmware: Path | None = None, uart: str = "tcp", harness_args=()):
        self.elf = Path(firmware) if firmware else paths.built(paths.FIRMWARE_ELF)
        if not self.elf.is_file():
            raise RigError(f"firmware {self.elf} does not exist; build it with `make firmware`")
        self.uart = uart
        self.harness_args = list(harness_args)
        """Extra rig-harness options for every session (benchmarks/profile.py: --profile FILE)."""
        self._rig_samples = None

    def rig_samples(self):
        """The probes of our firmware's RIG_SAMPLE fields (its ELF read once per target); the
        types come from the DWARF build beside our image, else from the ELF itself."""
        if self._rig_samples is None:
            ours = self.elf.resolve() == paths.FIRMWARE_ELF.resolve()
            self._rig_samples = RigSamples(
                self.elf, paths.FIRMWARE_DEBUG_ELF if ours and paths.FIRMWARE_DEBUG_ELF.exists()
                else None)
        return self._rig_samples

    def close(self) -> None:
        """Nothing to release between sessions: each session's harness is reaped at its end."""

    def reboot(self) -> None:
        """Nothing to do: every session starts the emulated Uno from power-on."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def execute(self, plan: Plan, unit: Unit, *, rate_hz: int = 1000, tlog: Path | None = None,
                progress=None, idle_timeout: float = 30.0, instrument: str = "uart") -> Capture:
        """Run one session to its end; the harness process is always reaped. instrument:
        one of INSTRUMENTS."""

        if instrument not in self.INSTRUMENTS:
            raise RigError(f"instrument {instrument!r}: choose {' or '.join(self.INSTRUMENTS)}")
        observer = self.rig_samples() if instrument == "probes" else None

        sensor = imu.Sensor(unit.preset, unit.seed)
        truth_parts: list = []
        messages: list = []
        started = time.monotonic()
        error = None
        with Harness(self.elf, uart=self.uart, eeprom=unit.eeprom, who_am_i=unit.who_am_i,
                     accel_factory=sensor.chip.accel_factory_offsets,
                     extra_args=self.harness_args,
                     probes=observer.probes if observer else ()) as harness:
            clock = SampleClock(rate_hz)
            link = Link(harness.url, tlog=tlog, clock=clock, writer=harness.send_uart)
            producer = threading.Thread(target=self._produce, name="rig-plan", daemon=True,
                                        args=(plan, sensor, harness, link, truth_parts))
            producer.start()
            restart = None  # index in messages of the first frame after a firmware restart
            try:
                for msg in link.messages(timeout=idle_timeout):
                    if restart is None and self._restarted(messages, msg, link.stats):
                        restart = len(messages) - msg.get_seq()
                    messages.append(msg)
                    if progress is not None and msg.get_type() == "RIG_SAMPLE":
                        progress(msg.sample / rate_hz)
                else:
                    error = (f"the emulator sent nothing for {idle_timeout:g} s of wall time "
                             "(firmware hung or harness stalled)")
            except LinkClosed:
                pass  # the harness closes the UART when the plan has ended
            finally:
                link.close()
            producer.join(timeout=10)
            try:
                events = harness.wait(timeout=30)
            except RigError as e:
                events, error = harness.events, str(e)
            records = harness.probe_records
        truth = concat_truth(truth_parts)
        samples = None
        if observer is not None:
            samples = observer.samples(records) if records is not None else \
                observer.samples([np.zeros(0, p.dtype) for p in observer.probes])
        if tlog is not None and events is not None and len(events.tx):
            # simulated time at each frame's last byte: monotonic through resets and faults
            restamp(tlog, [EMULATED_EPOCH_US + c // CYCLES_PER_US
                           for c in message_cycles(messages, events.tx)])
        if samples is None:
            index = np.array([m.sample for m in messages if m.get_type() == "RIG_SAMPLE"],
                             dtype=np.int64)
        else:
            index = samples["sample"]
        sample_stim = self._align(index, events)
        if restart is not None:
            # The sample numbers start again at the restart: the samples after it are no part
            # of this run (their stimulus index is unknown), never merged with those before.
            if samples is None:
                after = sum(m.get_type() == "RIG_SAMPLE" for m in messages[restart:])
            else:  # read after the reset the emulator saw
                at = min((c for c, cause in events.resets if c > 0), default=None) \
                    if events is not None else None
                after = 0 if at is None else int((samples["cycle"] > at).sum())
            if after:
                sample_stim[-after:] = -1
            before = sample_stim[sample_stim >= 0]
            boot = next(m for m in messages[restart:] if m.get_type() == "RIG_BOOT_INFO")
            error = (f"the firmware restarted during the run (reset cause "
                     f"{reset_cause(boot.reset_cause)}, boot {boot.boot_count}, sequence numbers "
                     f"from 0) after stimulus sample {before.max() if before.size else 0}: the "
                     f"{after} samples after it are kept apart from the run"
                     + (f"; {error}" if error else ""))
        return Capture(messages=messages, truth=truth, sample_stim=sample_stim,
                       link=link.stats.as_dict(), events=events,
                       sim_s=len(truth) / INTERNAL_RATE_HZ,
                       wall_s=time.monotonic() - started, error=error, samples=samples)

    @staticmethod
    def _produce(plan: Plan, sensor, harness, link, truth_parts: list) -> None:
        """Stream the plan: samples in chunks, each message and fault just before the chunk
        that holds its sample index."""
        pending = sorted(plan.messages, key=lambda m: m[0])
        faults = sorted(plan.faults)
        for truth, inputs in sensor.stream(plan.profile, chunk=CHUNK):
            last = int(truth.index[-1])
            while pending and pending[0][0] <= last:
                link.send(pending.pop(0)[1])
            while faults and faults[0][0] <= last:
                _, fault, value = faults.pop(0)
                harness.send_fault(fault, value)
            harness.send_samples(inputs.stimulus())
            truth_parts.append(truth)
        harness.end()

    @staticmethod
    def _restarted(messages: list, msg, stats) -> bool:
        """Is msg the boot info of a firmware restart (not a requested repeat: its boot count
        differs)? Then the frames since the restart (sequence 0 up to msg's) follow the last
        frame before it; the parser counted that jump as lost frames, which never existed."""
        if msg.get_type() != "RIG_BOOT_INFO":
            return False
        first = next((m for m in messages if m.get_type() == "RIG_BOOT_INFO"), None)
        if first is None or first.boot_count == msg.boot_count:
            return False
        k = len(messages) - msg.get_seq()  # the restart's first frame, seq 0
        if 0 < k <= len(messages):
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            gap = (0 - messages[k - 1].get_seq() - 1) & 0xFF
            if gap:
                stats.lost -= gap
                stats.gaps -= 1
                stats.lost_by_sender[sender] -= gap
        return True

    @staticmethod
    def _align(index: np.ndarray, events) -> np.ndarray:
        """Stimulus index of each sample (RIG_SAMPLE.sample, or as probes read it), measured
        from outside the firmware.

        RIG_SAMPLE.sample n is the n-th sample processed since boot; the firmware raises the
        debug pin when it starts on one, so the n-th rising edge of PB0 marks it, and the last
        data-ready before that edge says which chip sample it read. Overruns (data-ready while
        busy) raise no edge and so cannot shift the alignment."""
        out = np.full(index.shape, -1)
        if events is None or index.size == 0 or events.int_cycles.size == 0:
            return out
        rises = events.pin_cycles[events.pin_levels == 1]
        ok = index < rises.size
        chip = np.searchsorted(events.int_cycles, rises[index[ok]], side="right") - 1
        out[ok] = np.where(chip >= 0, events.int_cycles[np.maximum(chip, 0)] // CYCLES_PER_SAMPLE,
                           -1)
        return out
