"""The rig MAVLink dialect, generated from firmware/rig.xml by mavgen at build time."""

import importlib.util
import shutil
import zlib
from functools import cache
from pathlib import Path

from rig import RigError, paths


@cache
def module():
    """The generated pymavlink dialect module (build/mavlink/python/rig_dialect.py)."""
    spec = importlib.util.spec_from_file_location("rig_dialect", paths.built(paths.DIALECT_PY))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@cache
def dialect_hash() -> int:
    """CRC-32 of the dialect XML, as the firmware reports it in RIG_BOOT_INFO."""
    return zlib.crc32(paths.DIALECT_XML.read_bytes())


def install() -> Path:
    """The generated module into the environment's pymavlink as its dialect `rig`: mavutil
    and the tools on it (mavlogdump.py, MAVExplorer, MAVProxy) load a dialect only by importing
    pymavlink.dialects.v20.NAME. Returns the file written (rerun after the XML changes)."""
    import pymavlink
    src = paths.built(paths.DIALECT_PY)
    dest = Path(pymavlink.__file__).parent / "dialects" / "v20" / "rig.py"
    try:
        shutil.copyfile(src, dest)
    except OSError as e:
        raise RigError(f"cannot write {dest} ({e.strerror}): install the dialect into an "
                       "environment of your own (a venv)") from None
    return dest


RECIPE = "MAVLINK20=1 mavlogdump.py --dialect rig FILE.tlog"


def command(args) -> int:
    """`rig dialect [--install]`: where the generated module is, or install it for stock tools."""
    if args.install:
        print(f"rig: installed the rig dialect (CRC-32 {dialect_hash():#010x}) as "
              f"{install()}; stock tools read rig's messages with: {RECIPE}")
    else:
        print(f"rig: the rig dialect is {paths.built(paths.DIALECT_PY)}; `rig dialect "
              f"--install` puts it where stock tools find it, then: {RECIPE}")
    return 0
