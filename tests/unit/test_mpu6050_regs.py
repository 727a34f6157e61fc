"""rig.model.mpu6050's register map against firmware/mpu6050_regs.h, the one description of the
chip's registers that the firmware's driver and the emulated chip both compile.

The Python module writes its register addresses and register values in hex (`WHO_AM_I = 0x75`);
each such constant must be the header's MPU6050_REG_<NAME> or, for a value, MPU6050_<NAME>."""

import ast
import inspect
import re

import pytest

from rig.model import mpu6050
from rig.paths import ROOT

HEADER = ROOT / "firmware" / "mpu6050_regs.h"
DEFINE = re.compile(r"^#define\s+(\w+)(\(?)\s*(.*?)\s*(?:/\*.*)?$")


def header_defines() -> dict[str, int]:
    """The header's object-like #defines, each an integer literal."""
    defines = {}
    for line in HEADER.read_text().splitlines():
        m = DEFINE.match(line)
        if not m or m[1] == "MPU6050_REGS_H":
            continue
        name, function_like, value = m[1], m[2], m[3]
        assert not function_like, f"{name}: the header holds values, not macros"
        assert re.fullmatch(r"0x[0-9A-Fa-f]+|[0-9]+", value), (
            f"{name} = {value!r}: write an integer literal, so that this test can read it")
        defines[name] = int(value, 0)
    return defines


def python_hex_constants() -> dict[str, int]:
    """rig.model.mpu6050's module-level constants written as hex literals, by name."""
    source = inspect.getsource(mpu6050)
    found = {}
    for node in ast.parse(source).body:
        if not isinstance(node, ast.Assign) or len(node.targets) != 1:
            continue
        target, value = node.targets[0], node.value
        if isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple):
            pairs = zip(target.elts, value.elts, strict=True)  # XA_OFFS_H, XA_OFFS_L = 0x06, 0x07
        else:
            pairs = [(target, value)]
        for n, v in pairs:
            if (isinstance(n, ast.Name) and isinstance(v, ast.Constant) and type(v.value) is int
                    and ast.get_source_segment(source, v).lower().startswith("0x")):
                found[n.id] = v.value
    return found


def test_the_header_reads_as_a_register_map():
    defines = header_defines()
    registers = {k: v for k, v in defines.items() if k.startswith("MPU6050_REG_")}
    assert len(registers) >= 30
    assert all(0 <= v < defines["MPU6050_N_REGS"] for v in registers.values())
    assert len(set(registers.values())) == len(registers), "two names for one register"


def test_python_finds_its_registers_in_the_module():
    # the walk must see the map itself, or the comparison below compares nothing
    found = python_hex_constants()
    assert {"WHO_AM_I", "ACCEL_XOUT_H", "XG_OFFS_USRH", "FIFO_COUNTL", "I2C_ADDRESS"} <= set(found)
    assert found["WHO_AM_I"] == mpu6050.WHO_AM_I


@pytest.mark.parametrize("name", sorted(python_hex_constants()))
def test_python_register_constant_is_the_headers(name):
    defines = header_defines()
    c_name = next((c for c in (f"MPU6050_REG_{name}", f"MPU6050_{name}") if c in defines), None)
    assert c_name, (f"rig.model.mpu6050.{name} is not in {HEADER.name}: add it there as "
                    f"MPU6050_REG_{name} (a register) or MPU6050_{name} (a value)")
    value = getattr(mpu6050, name)
    assert value == defines[c_name], (
        f"rig.model.mpu6050.{name} = {value:#04x}, {c_name} = {defines[c_name]:#04x}")
