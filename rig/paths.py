"""Where rig keeps things: build products, fixtures.

From the repository (or an editable install of it) both are in the checkout. An installed
wheel carries the fixtures and the firmware's description files in the package (rig/data,
copied there by setup.py) and builds what it needs (the emulator harness) on first use into a
per-user cache, never into site-packages or the user's tree."""

import os
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from rig import RigError

PACKAGE = Path(__file__).resolve().parent
ROOT = PACKAGE.parent
CHECKOUT = (ROOT / "Makefile").is_file() and (ROOT / "fixtures").is_dir()


def _user_cache() -> Path:
    """$XDG_CACHE_HOME/rig/VERSION (~/.cache by default): one per installed version."""
    try:
        release = version("rig")
    except PackageNotFoundError:
        release = "unversioned"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rig" / release


DATA = ROOT if CHECKOUT else PACKAGE / "data"
BUILD = ROOT / "build" if CHECKOUT else _user_cache()
FIXTURES = DATA / "fixtures"
PROFILES = FIXTURES / "profiles"
IMU_PRESETS = FIXTURES / "imu"
LIMITS = FIXTURES / "limits.toml"
DIALECT_XML = DATA / "firmware" / "rig.xml"
FIRMWARE_DESCRIPTION = DATA / "firmware" / "ins.toml"
"""Our firmware's description (rig.model.description): the default for its ELF."""

DIALECT_PY = BUILD / "mavlink" / "python" / "rig_dialect.py"
FIRMWARE_ELF = BUILD / "firmware" / "ins.elf"
FIRMWARE_HEX = BUILD / "firmware" / "ins.hex"
FIRMWARE_HASH = BUILD / "firmware" / "ins.hash"
FIRMWARE_DEBUG_ELF = BUILD / "firmware" / "ins.debug.elf"  # its DWARF types (rig.sim.probes)
HARNESS = BUILD / "sim" / "rig-harness"
TESTFW = BUILD / "testfw"
CORE_LIB = BUILD / "host" / "libinscore.so"
OPTIBOOT_HEX = BUILD / "optiboot" / "optiboot_atmega328.hex"
"""The Uno's bootloader, Optiboot 4.4, built from Debian's arduino-core-avr source (Makefile)."""


def built(path: Path) -> Path:
    """Return a build product, or explain how to make it."""
    if not path.exists():
        if not CHECKOUT:
            raise RigError(f"{path.name} is built from rig's repository (`make build` there); "
                           "an installed rig runs described firmware only")
        raise RigError(f"{path.relative_to(ROOT)} is not built; run `make build` in {ROOT}")
    return path


def load_fixture(name_or_path: str | Path, folder: Path, what: str, hint: str = "") -> tuple:
    """A built-in fixture by name (folder/NAME.toml) or a TOML file by path: (data, path).

    `what` names the kind in errors ("profile", "IMU preset"); `hint` is added to a TOML error.
    """
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        path = folder / f"{name_or_path}.toml"
        if not path.exists():
            known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
            raise RigError(f"no {what} named {str(name_or_path)!r}; built-ins: {known}, "
                           "or give the path of a .toml file")
    try:
        return tomllib.loads(path.read_text()), path
    except OSError as exc:
        raise RigError(f"cannot read {what} {path}: {exc.strerror}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigError(f"{path}: not valid TOML ({exc}){hint}") from exc


def no_unknown_keys(table: dict, allowed: set[str], where: str) -> None:
    """A fixture file's table holds only the keys its kind allows: the first other is named."""
    unknown = sorted(str(k) for k in table if k not in allowed)
    if unknown:
        raise RigError(f"{where}: unknown key {unknown[0]!r}; allowed: "
                       f"{', '.join(sorted(allowed))}")
