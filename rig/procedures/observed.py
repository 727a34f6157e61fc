"""Procedure sessions on the emulator observed as runs are: through probes, the firmware in service.

A run (`rig run`) on the emulator reads every sample from our firmware's memory while the
firmware thins its records as in service (rig.procedures.run). The procedures' own sessions —
the unit's calibration, the acceptance check's still window, the tilt table's captures — need
every sample too, and read them the same way when they can: the emulator, our firmware, and no
record stored in the session (the EEPROM record holds every parameter, and a stored TLM_DIV
would thin the records of the unit's later sessions on the link). A board has only its
records, so its sessions are unchanged.
"""

from pathlib import Path

from rig import paths
from rig.procedures.session import SERVICE_TLM_DIV


def probed(target) -> bool:
    """Does this target's session read every sample through probes: the emulator running our
    firmware (another firmware's variables are not ours to name)?"""
    elf = getattr(target, "elf", None)
    return bool(target.emulated) and elf is not None and \
        Path(elf).resolve() == paths.FIRMWARE_ELF.resolve()


def instrument(target) -> dict:
    """The keyword arguments of target.execute for a procedure's session on this target."""
    return {"instrument": "probes"} if probed(target) else {}


def thinned(target, params: dict) -> dict:
    """A session's parameters, with the records thinned as in service where probes read every
    sample (a parameter the session sets itself wins)."""
    return {"TLM_DIV": SERVICE_TLM_DIV, **params} if probed(target) else dict(params)
