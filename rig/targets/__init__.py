"""Targets: an emulated or a real Uno behind one interface (rig.targets.base.Target), opened by
the name a `--rig` value gives."""

from pathlib import Path

from rig import RigError
from rig.targets.board import INJECT_MAX_HZ, SerialTarget
from rig.targets.sim import SimTarget


def capabilities(spec: str, mode: str = "inject") -> dict:
    """What the target a `--rig` value names can do, known before it is opened: its name,
    whether it is emulated, the fastest sample rate it runs."""
    emulated = spec == "sim"
    return {"name": spec, "emulated": emulated,
            "max_rate_hz": INJECT_MAX_HZ if not emulated and mode == "inject" else 1000}


def open_target(spec: str, *, baud: int = 1_000_000, firmware: Path | None = None,
                mode: str = "inject"):
    """The target a `--rig` value names: `sim` or `serial:PORT`."""
    if spec == "sim":
        return SimTarget(firmware)
    if spec.startswith("serial:"):
        return SerialTarget(spec.split(":", 1)[1], baud=baud, firmware=firmware, mode=mode)
    raise RigError(f"--rig {spec!r}: use `sim` or `serial:PORT`")
