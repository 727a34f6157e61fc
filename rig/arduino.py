"""Build an Arduino sketch for the Uno offline, as the Arduino builder does, with Debian's
arduino-core-avr and avr-gcc: the sketch's .ino files concatenated (the one named after the
folder first, the others in name order), `#include <Arduino.h>` on top, a prototype for each
function defined in them, then the core and the libraries it includes compiled and linked.

    python -m rig.arduino examples/mpu_angles build/examples

gives build/examples/mpu_angles.elf and .hex. Libraries are those of arduino-core-avr (Wire,
SPI, EEPROM, SoftwareSerial) that a sketch's `#include` names; extra include folders with -I.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path

from rig import RigError

ARDUINO_AVR = Path("/usr/share/arduino/hardware/arduino/avr")
CORE = ARDUINO_AVR / "cores" / "arduino"
VARIANT = ARDUINO_AVR / "variants" / "standard"
LIBRARIES = ARDUINO_AVR / "libraries"

# The Uno's entries of arduino-core-avr 1.8's boards.txt and platform.txt (without -flto:
# Debian's avr-gcc 5.4 and the core's objects link the same without it).
DEFINES = ["-mmcu=atmega328p", "-DF_CPU=16000000L", "-DARDUINO=10807", "-DARDUINO_AVR_UNO",
           "-DARDUINO_ARCH_AVR"]
C_FLAGS = ["-c", "-Os", "-gdwarf-4", "-std=gnu11", "-ffunction-sections", "-fdata-sections"]
CPP_FLAGS = ["-c", "-Os", "-gdwarf-4", "-std=gnu++11", "-fpermissive", "-fno-exceptions",
             "-ffunction-sections", "-fdata-sections", "-fno-threadsafe-statics",
             "-Wno-error=narrowing",
             # avr-gcc 5.4's <float.h> defines DECIMAL_DIG for C only; the core's WString.cpp
             # (written against gcc 7) needs it in C++ too
             "-DDECIMAL_DIG=__DECIMAL_DIG__"]
S_FLAGS = ["-c", "-x", "assembler-with-cpp"]
# The flash below Optiboot's 512 B and the Uno's 2 KB of SRAM: an image past either is a link
# error, not a board that crashes.
LD_FLAGS = ["-Os", "-Wl,--gc-sections", "-Wl,--defsym=__TEXT_REGION_LENGTH__=32256",
            "-Wl,--defsym=__DATA_REGION_LENGTH__=2048"]

# A function definition at the start of a line, outside any brace: its return type and name,
# its parameters, then `{`. What the Arduino builder's ctags pass finds for plain sketches.
_DEFINITION = re.compile(
    r"^(?P<head>[A-Za-z_][\w\s\*&:<>,]*?[\s\*&]+(?P<name>[A-Za-z_]\w*))\s*"
    r"\((?P<params>[^;{}()]*)\)\s*(?:const\s*)?\{", re.M)
_KEYWORDS = {"if", "else", "for", "while", "switch", "return", "do", "sizeof"}


def _strip_comments(text: str) -> str:
    """Comments and string contents blanked (lengths kept), so braces in them do not count."""
    pattern = re.compile(r"//[^\n]*|/\*.*?\*/|\"(?:\\.|[^\"\\])*\"|'(?:\\.|[^'\\])*'", re.S)
    return pattern.sub(lambda m: re.sub(r"[^\n]", " ", m.group()), text)


def prototypes(source: str) -> list[str]:
    """Prototypes of the functions a sketch defines at file scope, in order of definition."""
    clean = _strip_comments(source)
    depth, top = 0, []
    for ch in clean:  # file-scope character positions
        if ch == "{":
            depth += 1
        elif ch == "}":
            depth -= 1
        top.append(depth == 0)
    out = []
    for m in _DEFINITION.finditer(clean):
        head = " ".join(m.group("head").split())
        if m.group("name") in _KEYWORDS or head.split()[0] in _KEYWORDS or not top[m.start()]:
            continue
        if head.startswith(("struct ", "class ", "enum ", "union ", "namespace ")):
            continue
        out.append(f"{head}({' '.join(m.group('params').split())});")
    return out


def sketch_source(sketch_dir: Path) -> str:
    """The .cpp the Arduino builder makes of a sketch folder."""
    main = sketch_dir / f"{sketch_dir.name}.ino"
    if not main.is_file():
        raise RigError(f"{sketch_dir} has no {main.name}; an Arduino sketch's folder holds a "
                       f".ino named after the folder")
    inos = [main] + sorted(p for p in sketch_dir.glob("*.ino") if p != main)
    body = ""
    for p in inos:
        body += f'#line 1 "{p.resolve()}"\n{p.read_text()}\n'
    # the prototypes go after the sketch's own #includes (types they name come from there)
    first_code = 0
    for m in re.finditer(r"^[^\n]*\n?", body, re.M):
        line = m.group().strip()
        if line and not line.startswith(("#", "//")):
            break
        first_code = m.end()
    protos = "\n".join(prototypes(body))
    resume = body[:first_code].count("\n")  # the first code line's number in the main .ino
    return (f"#include <Arduino.h>\n{body[:first_code]}{protos}\n"
            f'#line {resume} "{main.resolve()}"\n{body[first_code:]}')


_INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([\w./]+)[>"]', re.M)


def _libraries(source: str, folders: list[Path]) -> list[Path]:
    """arduino-core-avr libraries whose header the sketch includes, itself or through the
    headers it includes from its own folders."""
    seen, found, todo = set(), set(), [source]
    while todo:
        for header in _INCLUDE.findall(todo.pop()):
            if header in seen:
                continue
            seen.add(header)
            lib = LIBRARIES / Path(header).stem / "src"
            if lib.is_dir() and (lib / header).is_file():
                found.add(lib)
            local = next((d / header for d in folders if (d / header).is_file()), None)
            if local is not None:
                todo.append(local.read_text(errors="replace"))
    return sorted(found)


def _compile(src: Path, obj: Path, includes: list[str]) -> None:
    if src.suffix == ".c":
        cmd = ["avr-gcc", *C_FLAGS]
    elif src.suffix == ".S":
        cmd = ["avr-gcc", *S_FLAGS]
    else:
        cmd = ["avr-g++", *CPP_FLAGS]
    _call([*cmd, *DEFINES, *includes, str(src), "-o", str(obj)], src)


def _call(cmd: list[str], what) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RigError(f"building {what} failed; fix the errors avr-gcc gives:\n"
                       f"{r.stderr.strip()}")


def build(sketch_dir: Path, out_dir: Path, include_dirs=()) -> Path:
    """Build the sketch into out_dir/NAME.elf and NAME.hex; returns the ELF."""
    if not CORE.is_dir():
        raise RigError(f"{CORE} is missing; install Debian's arduino-core-avr "
                       "(`make system-deps`)")
    if shutil.which("avr-g++") is None:
        raise RigError("avr-g++ is missing; install Debian's gcc-avr (`make system-deps`)")
    sketch_dir = Path(sketch_dir).resolve()
    name = sketch_dir.name
    work = Path(out_dir) / f"{name}.build"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    source = sketch_source(sketch_dir)
    (work / f"{name}.ino.cpp").write_text(source)
    extra = [Path(i).resolve() for i in include_dirs]
    libs = _libraries(source, [sketch_dir, *extra])
    includes = [f"-I{d}" for d in (CORE, VARIANT, sketch_dir, *libs, *extra)]
    objects = []
    _compile(work / f"{name}.ino.cpp", work / f"{name}.ino.o", includes)
    objects.append(work / f"{name}.ino.o")
    for lib in libs:
        sources = sorted(p for p in lib.rglob("*") if p.suffix in (".c", ".cpp", ".S"))
        for i, src in enumerate(sources):
            obj = work / f"lib.{lib.parent.name}.{i}.{src.name}.o"
            _compile(src, obj, includes)
            objects.append(obj)
    core_objects = []
    for src in sorted(p for p in CORE.iterdir() if p.suffix in (".c", ".cpp", ".S")):
        obj = work / f"core.{src.name}.o"
        _compile(src, obj, includes)
        core_objects.append(obj)
    archive = work / "core.a"
    _call(["avr-gcc-ar", "rcs", str(archive), *map(str, core_objects)], "the Arduino core")
    elf = Path(out_dir) / f"{name}.elf"
    _call(["avr-gcc", "-mmcu=atmega328p", *LD_FLAGS, "-o", str(elf), *map(str, objects),
           str(archive), f"-L{work}", "-lm"], f"{name}.elf")
    _call(["avr-objcopy", "-O", "ihex", "-R", ".eeprom", str(elf), str(elf.with_suffix(".hex"))],
          f"{name}.hex")
    return elf


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m rig.arduino", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sketch", type=Path, help="the sketch's folder (holds FOLDER.ino)")
    p.add_argument("out", type=Path, help="folder for NAME.elf and NAME.hex")
    p.add_argument("-I", dest="include", action="append", default=[],
                   help="another include folder (repeatable)")
    args = p.parse_args(argv)
    try:
        elf = build(args.sketch, args.out, args.include)
    except RigError as err:
        print(f"rig.arduino: {err}", file=sys.stderr)
        return 2
    print(elf)
    return 0


if __name__ == "__main__":
    sys.exit(main())
