"""What every target shares: a `Plan` goes in (motion, and host-to-firmware messages at given
sample indices), a `Capture` comes out, for a `Unit` (a sensor preset and seed, and its EEPROM);
`Target` is the interface the emulator and a board both meet.

As in labgrid, three things are kept apart: the resource (where the board is: the emulator, or
a serial port), the driver (how to talk to it: rig.sim.Harness + rig.mavlink.link.Link, or Link
alone) and the strategy (how to bring it to a state: rig.procedures builds the plans)."""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from rig.model import motion

CYCLES_PER_SAMPLE = 16_000  # at 16 MHz
CYCLES_PER_US = 16
CHUNK = 50  # stimulus samples per stream write: the granularity of message placement


@dataclass(frozen=True)
class Unit:
    """One unit under test: the emulated chip is drawn from preset and seed; eeprom is the
    file its EEPROM lives in (None: erased)."""

    preset: str = "typical"
    seed: int = 1
    eeprom: Path | None = None
    who_am_i: int = 0x68


@dataclass
class Plan:
    """What a session does. Indices count the chip's internal 1 kHz samples from the start."""

    profile: motion.Profile
    messages: list = field(default_factory=list)
    """(sample index, MAVLink message) sent to the firmware at that sample."""
    faults: list = field(default_factory=list)
    """(sample index, fault id, value), emulator only."""


@dataclass
class Capture:
    """What came back from one session."""

    messages: list
    """Every message received, in order."""
    truth: motion.Truth
    """Truth of the session at the chip's sample indices."""
    sample_stim: np.ndarray
    """For each RIG_SAMPLE in messages order: the stimulus sample index it was computed from."""
    link: dict
    events: object | None
    sim_s: float
    wall_s: float
    error: str | None = None
    """Why the session ended early, or None."""
    truth_at_rest_only: bool = False
    """The truth is known only where the fixture rests (a person moved it, physical mode:
    rig.targets.physical) and merely modelled in motion: metrics of the motion itself are null."""
    not_performed: bool = False
    """The error is that the fixture was not performed as prompted (rig.FixtureNotPerformed)."""
    samples: dict | None = None
    """The emulator's probes: every sample's RIG_SAMPLE fields read from the firmware's memory
    (rig.sim.probes.RigSamples), one row per sample processed; sample_stim is then in its order.
    None: the samples are the RIG_SAMPLE messages."""
    received_s: np.ndarray | None = None
    """A board's: the host's monotonic clock (s) when each RIG_SAMPLE arrived, in messages
    order (the firmware's sample clock is measured against it:
    rig.procedures.scale.host_clock_ppm)."""

    def of_type(self, name: str) -> list:
        return [m for m in self.messages if m.get_type() == name]


@runtime_checkable
class Target(Protocol):
    """What the procedures need of a target, emulated or a board (rig.targets.sim.SimTarget,
    rig.targets.board.SerialTarget)."""

    name: str
    """The `--rig` value that opened it: `sim`, `serial:PORT`."""
    emulated: bool
    """The emulator: its sessions are power cycles, its memory can be read (probes)."""
    mode: str
    """Where the firmware's samples come from: "emulated" (the emulated chip, fed the plan's
    motion), "inject" (counts the host sends a board) or "physical" (a board's own sensor)."""
    max_rate_hz: int
    """The fastest sample rate a session runs at on it."""

    def execute(self, plan: Plan, unit: Unit, *, rate_hz: int = 1000, tlog: Path | None = None,
                progress=None, **observe) -> Capture:
        """Run one session of the plan on the unit and return what came back."""

    def reboot(self) -> None:
        """Bring the firmware back to its power-on state, so that nothing an earlier session
        set (parameters, a calibration not stored) stays into the next one."""

    def close(self) -> None:
        """Release the target (its port); a closed target runs no more sessions."""


def concat_truth(parts: list) -> motion.Truth:
    """One Truth from consecutive chunks."""
    fields = motion.Truth.__dataclass_fields__
    return motion.Truth(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in fields})



def samples_of(capture: Capture) -> dict:
    """RIG_SAMPLE fields as arrays, one row per record (or per sample the probes read)."""
    if capture.samples is not None:
        return capture.samples
    recs = capture.of_type("RIG_SAMPLE")
    names = ("sample", "acc", "gyro", "acc_f", "vel", "pos", "up",
             "compute_cycles", "latency_cycles", "flags")
    return {n: np.array([getattr(r, n) for r in recs]) for n in names}


def params_of(capture: Capture) -> dict:
    """The firmware's parameters as it reported them (PARAM_VALUE), by name."""
    return {m.param_id: m.param_value for m in capture.of_type("PARAM_VALUE")}
