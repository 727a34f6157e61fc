"""Where the repository keeps things: build products, fixtures."""

from pathlib import Path

from rig import RigError

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build"
FIXTURES = ROOT / "fixtures"
PROFILES = FIXTURES / "profiles"
IMU_PRESETS = FIXTURES / "imu"
LIMITS = FIXTURES / "limits.toml"
DIALECT_XML = ROOT / "firmware" / "rig.xml"

DIALECT_PY = BUILD / "mavlink" / "python" / "rig_dialect.py"
FIRMWARE_ELF = BUILD / "firmware" / "ins.elf"
FIRMWARE_HEX = BUILD / "firmware" / "ins.hex"
FIRMWARE_HASH = BUILD / "firmware" / "ins.hash"
HARNESS = BUILD / "sim" / "rig-harness"
TESTFW = BUILD / "testfw"
CORE_LIB = BUILD / "host" / "libinscore.so"


def built(path: Path) -> Path:
    """Return a build product, or explain how to make it."""
    if not path.exists():
        raise RigError(f"{path.relative_to(ROOT)} is not built; run `make build` in {ROOT}")
    return path
