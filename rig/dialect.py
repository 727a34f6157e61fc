"""The rig MAVLink dialect, generated from firmware/rig.xml by mavgen at build time."""

import importlib.util
import zlib
from functools import cache

from rig import paths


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
