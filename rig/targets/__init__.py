"""Targets: an emulated or a real Uno behind one interface (rig.targets.base.Target), opened by
the name a `--rig` value gives."""

from pathlib import Path

from rig import RigError
from rig.targets.board import INJECT_MAX_HZ, SerialTarget
from rig.targets.labgrid import LabgridTarget
from rig.targets.sim import SimTarget


def capabilities(spec: str, mode: str = "inject") -> dict:
    """What the target a `--rig` value names can do, known before it is opened: its name,
    whether it is emulated, the fastest sample rate it runs."""
    emulated = spec == "sim"
    return {"name": spec, "emulated": emulated,
            "max_rate_hz": INJECT_MAX_HZ if not emulated and mode == "inject" else 1000}


def open_target(spec: str, *, baud: int = 1_000_000, firmware: Path | None = None,
                mode: str = "inject", **labgrid):
    """The target a `--rig` value names: `sim`, `serial:PORT` or `labgrid:PLACE` (labgrid:
    LabgridTarget's flash, wait_s and progress)."""
    if spec == "sim":
        return SimTarget(firmware)
    if spec.startswith("serial:"):
        return SerialTarget(spec.split(":", 1)[1], baud=baud, firmware=firmware, mode=mode)
    if spec.startswith("labgrid:"):
        return LabgridTarget(spec, baud=baud, firmware=firmware, mode=mode, **labgrid)
    raise RigError(f"--rig {spec!r}: use `sim`, `serial:PORT` or `labgrid:PLACE`")
