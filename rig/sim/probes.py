"""Probes: the firmware's variables read from the emulated AVR's memory at chosen moments.

A debugger does not ask the program to print its variables: the harness copies them out of
the AVR's data memory (rig-harness `--probe`, docs/interfaces.md "Probes") at a pin's edge, at
each data-ready, every N cycles, when a watched byte changes or at the end of the run, and the
firmware spends no cycle on it. Names, addresses and types come from the ELF: the symbol table
for where a variable is and how big, DWARF (avr-gcc -gdwarf-4) for its type and the members of
structs, read with pyelftools. A name is a symbol, optionally followed by members and indices:
`sample_ins.u.fx.ax[2].psum`. A static that LTO renamed (`sample_n.lto_priv.66`) is found by
its source name.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig import RigError

DATA_OFFSET = 0x800000  # avr-gcc links the data space at this virtual address
DATA_END = 0x900  # the ATmega328P's data space: registers, I/O, 2 KB of SRAM
MOMENT = re.compile(r"(rise|fall|edge):[B-D][0-7]|int|exit|every:[1-9][0-9]*"
                    r"|change:(0x[0-9a-fA-F]{1,3}|[0-9]{1,4})")
HEADER = b"RIGP"
RECORD_HEAD = 9  # uint8 probe id, uint64 cycle

# DWARF base type encodings (DW_ATE_*) -> numpy kind
_ENCODING = {2: "u", 4: "f", 5: "i", 6: "i", 7: "u", 8: "u"}
_TYPE_NAMES = {"int8": "i1", "uint8": "u1", "int16": "<i2", "uint16": "<u2", "int32": "<i4",
               "uint32": "<u4", "int64": "<i8", "uint64": "<u8", "float": "<f4", "bool": "u1"}
_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*|\[[0-9]+\])*")
_STEP = re.compile(r"\.([A-Za-z_]\w*)|\[([0-9]+)\]")


@dataclass(frozen=True)
class Variable:
    """One variable (or member) of the firmware's memory: where, and how to read it."""

    name: str
    addr: int
    """Data-space address (0x100 is the first byte of SRAM)."""
    dtype: np.dtype
    """Little-endian and packed, as avr-gcc lays it out."""


@dataclass
class Probe:
    """Variables copied at a moment: `rise:B0`, `fall:B0`, `edge:B0` (an edge of a pin), `int`
    (the emulated MPU6050 asserts INT), `every:CYCLES`, `change:ADDR` (after the instruction
    that changed that byte: a watch), `exit` (once, at a clean end)."""

    moment: str
    variables: list[Variable] = field(default_factory=list)

    def __post_init__(self):
        if not MOMENT.fullmatch(self.moment):
            raise RigError(f"probe moment {self.moment!r}: give rise:PN, fall:PN or edge:PN (a "
                           "pin, e.g. rise:B0), int, every:CYCLES, change:ADDR or exit")

    @property
    def dtype(self) -> np.dtype:
        """One record: the cycle, then each variable by name."""
        return np.dtype({"names": ["cycle", *(v.name for v in self.variables)],
                         "formats": ["<u8", *(v.dtype for v in self.variables)]})

    @property
    def size(self) -> int:
        return sum(v.dtype.itemsize for v in self.variables)

    def argument(self) -> str:
        """The harness's `--probe` value."""
        return self.moment + "@" + ",".join(f"{v.addr:#x}+{v.dtype.itemsize}"
                                            for v in self.variables)


def harness_args(probes: list[Probe], path) -> list[str]:
    """rig-harness options that take these probes into the file `path`."""
    args = []
    for p in probes:
        args += ["--probe", p.argument()]
    return args + ["--probe-out", str(path)]


def read(path, probes: list[Probe]) -> list[np.ndarray]:
    """The records of a probe file, one structured array per probe (fields: cycle, then the
    variables by name), in the order they were taken. A cut last record (a killed harness)
    is left out."""
    data = Path(path).read_bytes()
    sizes = [p.size for p in probes]
    head = 8 + 2 * len(probes)
    if data[:4] != HEADER or len(data) < head:
        raise RigError(f"{path} is not a probe file of rig-harness (no RIGP header)")
    version, count = struct.unpack_from("<HH", data, 4)
    if version != 1 or list(struct.unpack_from(f"<{count}H", data, 8)) != sizes:
        raise RigError(f"{path}: its probes are not the ones asked for (version {version}, "
                       f"{count} probes)")
    if len(set(sizes)) == 1:   # records of one size (our firmware's one probe): no walk
        return _read_fixed(data, head, probes)
    starts: list[list[int]] = [[] for _ in probes]
    pos, end = head, len(data)
    while pos + RECORD_HEAD <= end:
        pid = data[pos]
        nxt = pos + RECORD_HEAD + sizes[pid]
        if nxt > end:
            break
        starts[pid].append(pos + 1)
        pos = nxt
    out = []
    for p, s in zip(probes, starts, strict=True):
        n = 8 + p.size
        buf = b"".join(data[i:i + n] for i in s)
        out.append(np.frombuffer(buf, dtype=p.dtype))
    return out


def _read_fixed(data: bytes, head: int, probes: list[Probe]) -> list[np.ndarray]:
    """read() where every record has the same size: the file as one array of records."""
    size = RECORD_HEAD + probes[0].size
    n = (len(data) - head) // size
    rows = np.frombuffer(data, np.uint8, n * size, head).reshape(n, size)
    ids = rows[:, 0]
    return [np.ascontiguousarray(rows[ids == i, 1:]).view(p.dtype).reshape(-1)
            for i, p in enumerate(probes)]


class Elf:
    """Variables of a firmware ELF by name. `types`: another build of the same sources whose
    DWARF gives the types (build/firmware/ins.debug.elf for ours); by default the ELF's own."""

    def __init__(self, path, types=None):
        from elftools.common.exceptions import ELFError
        from elftools.elf.elffile import ELFFile

        self.path = Path(path)
        self.types_path = Path(types) if types else self.path
        try:
            with open(self.path, "rb") as f:
                elf = ELFFile(f)
                table = elf.get_section_by_name(".symtab")
                self._symbols = {} if table is None else {
                    s.name: (s["st_value"], s["st_size"]) for s in table.iter_symbols()
                    if s["st_info"]["type"] == "STT_OBJECT"}
        except (OSError, ELFError) as e:
            raise RigError(f"cannot read the firmware {self.path} as an ELF ({e})") from None
        if not self._symbols:
            raise RigError(f"{self.path} has no symbol table (stripped?): probes name "
                           "variables by symbol; give the ELF as linked")
        self._dies = None

    # --- the symbol table -------------------------------------------------------------------
    def _symbol(self, name: str) -> tuple[str, int, int]:
        if name in self._symbols:
            addr, size = self._symbols[name]
            return name, addr, size
        # a static LTO or GCC renamed: NAME.lto_priv.N, NAME.N
        found = [k for k in self._symbols if re.fullmatch(re.escape(name) + r"(\.\w+)*\.\d+", k)]
        if len(found) > 1:
            raise RigError(f"symbol {name!r} is ambiguous in {self.path} ({', '.join(found)}): "
                           "name one of them")
        if not found:
            raise RigError(f"symbol {name!r} is not in {self.path}: probes read the firmware's "
                           "global and static variables (check the spelling)")
        addr, size = self._symbols[found[0]]
        return found[0], addr, size

    # --- DWARF --------------------------------------------------------------------------------
    def _variable_dies(self) -> dict:
        """Variables with a static address in the DWARF, by source and linkage name:
        (their DIE, their address). The file is read into memory: DIEs parse lazily."""
        if self._dies is None:
            import io

            from elftools.elf.elffile import ELFFile
            self._dies = {}
            try:
                elf = ELFFile(io.BytesIO(self.types_path.read_bytes()))
            except OSError as e:
                raise RigError(f"cannot read the types' ELF {self.types_path} "
                               f"({e.strerror})") from None
            if not elf.has_dwarf_info():
                return self._dies
            for cu in elf.get_dwarf_info().iter_CUs():
                for die in cu.iter_DIEs():
                    loc = die.attributes.get("DW_AT_location")
                    if die.tag != "DW_TAG_variable" or loc is None:
                        continue
                    if not (isinstance(loc.value, list) and loc.value[:1] == [3]):  # DW_OP_addr
                        continue
                    addr = int.from_bytes(bytes(loc.value[1:5]), "little")
                    for key in ("DW_AT_name", "DW_AT_linkage_name"):
                        if key in die.attributes:
                            self._dies[die.attributes[key].value.decode()] = (die, addr)
        return self._dies

    def variable(self, name: str, type: str | None = None) -> Variable:
        """The variable or member `name`, typed from DWARF or by `type` (int8 ... uint64,
        float, bool, or a numpy dtype string; over a larger variable it is an array)."""
        if not _PATH.fullmatch(name):
            raise RigError(f"probe variable {name!r}: give a symbol, then .member or [index] "
                           "(e.g. sample_ins.u.fx.ax[2].psum)")
        base = re.match(r"\w+", name)[0]
        symbol, vaddr, size = self._symbol(base)
        if not DATA_OFFSET <= vaddr < DATA_OFFSET + DATA_END:
            raise RigError(f"symbol {base!r} in {self.path} is not in the data memory "
                           f"({vaddr:#x}): probes read SRAM variables, not flash")
        addr = vaddr - DATA_OFFSET
        steps = [(a or None, int(i) if i else None)
                 for a, i in _STEP.findall(name[len(base):])]
        dies = self._variable_dies()
        entry = dies.get(base) or dies.get(symbol)
        if entry is None:
            if steps:
                raise RigError(f"{self.types_path} has no DWARF type for {base!r}, so its "
                               f"members cannot be named; build with -gdwarf-4 or probe {base!r}"
                               " with a type")
            if type is None:
                raise RigError(f"{self.types_path} has no DWARF type for {base!r}: build with "
                               f"-gdwarf-4, or give its type (e.g. {base} = \"uint32\")")
            return Variable(name, addr, _fit(_dtype_named(type, name), size, name, self.path))
        die, daddr = entry
        t = _Type.of(die.get_DIE_from_attribute("DW_AT_type"))
        if daddr != vaddr:
            raise RigError(f"{self.types_path} places {base!r} at {daddr:#x}, {self.path} at "
                           f"{vaddr:#x}: the types come from another build; rebuild both")
        offset = 0
        for member, index in steps:
            t, off = t.step(member, index, name, self.types_path)
            offset += off
        dtype = t.dtype(name, self.types_path)
        if type is not None:
            dtype = _fit(_dtype_named(type, name), dtype.itemsize, name, self.path)
        return Variable(name, addr + offset, dtype)


def _dtype_named(type: str, name: str) -> np.dtype:
    try:
        dt = np.dtype(_TYPE_NAMES.get(type, type))
    except TypeError:
        raise RigError(f"probe variable {name!r}: type {type!r} is not one of "
                       f"{', '.join(_TYPE_NAMES)} (or a numpy dtype)") from None
    return dt.newbyteorder("<") if dt.byteorder == ">" else dt


def _fit(dtype: np.dtype, size: int, name: str, path) -> np.dtype:
    """A type over `size` bytes: itself, or an array of it that fills them exactly."""
    if dtype.itemsize > size or size % dtype.itemsize:
        raise RigError(f"type {dtype.name} ({dtype.itemsize} bytes) does not fit {name!r}, "
                       f"{size} bytes in {path}")
    return dtype if dtype.itemsize == size else np.dtype((dtype, (size // dtype.itemsize,)))


@dataclass
class _Type:
    """A DWARF type, flattened: kind base/struct/union/array/pointer; what each kind needs."""

    kind: str
    size: int
    name: str = ""
    base: str = ""  # numpy kind of a base type
    members: list = field(default_factory=list)  # (name, offset, _Type) of a struct or union
    element: _Type | None = None  # of an array
    shape: tuple = ()

    @classmethod
    def of(cls, die) -> _Type:
        while die.tag in ("DW_TAG_typedef", "DW_TAG_const_type", "DW_TAG_volatile_type",
                          "DW_TAG_restrict_type"):
            die = die.get_DIE_from_attribute("DW_AT_type")
        a = die.attributes
        size = a["DW_AT_byte_size"].value if "DW_AT_byte_size" in a else 0
        name = a["DW_AT_name"].value.decode() if "DW_AT_name" in a else ""
        if die.tag == "DW_TAG_base_type":
            return cls("base", size, name, base=_ENCODING.get(a["DW_AT_encoding"].value, "u"))
        if die.tag == "DW_TAG_enumeration_type":
            return cls("base", size, name, base="u")
        if die.tag == "DW_TAG_pointer_type":
            return cls("base", size or 2, "pointer", base="u")
        if die.tag == "DW_TAG_array_type":
            shape = []
            for sub in die.iter_children():
                if "DW_AT_count" in sub.attributes:
                    shape.append(sub.attributes["DW_AT_count"].value)
                elif "DW_AT_upper_bound" in sub.attributes:
                    shape.append(sub.attributes["DW_AT_upper_bound"].value + 1)
            element = cls.of(die.get_DIE_from_attribute("DW_AT_type"))
            return cls("array", element.size * int(np.prod(shape)), name, element=element,
                       shape=tuple(shape))
        if die.tag in ("DW_TAG_structure_type", "DW_TAG_union_type"):
            members = []
            for m in die.iter_children():
                if m.tag != "DW_TAG_member" or "DW_AT_bit_size" in m.attributes:
                    continue  # bit fields are not addressable bytes
                loc = m.attributes.get("DW_AT_data_member_location")
                off = 0 if loc is None else loc.value if isinstance(loc.value, int) \
                    else _uconst(loc.value)
                mname = m.attributes["DW_AT_name"].value.decode() \
                    if "DW_AT_name" in m.attributes else f"_{len(members)}"
                members.append((mname, off, cls.of(m.get_DIE_from_attribute("DW_AT_type"))))
            return cls("struct" if die.tag == "DW_TAG_structure_type" else "union", size, name,
                       members=members)
        return cls("opaque", size, name or die.tag)

    def step(self, member, index, path, elf) -> tuple[_Type, int]:
        if index is not None:
            if self.kind != "array":
                raise RigError(f"probe variable {path!r}: [{index}] indexes a {self.describe()}"
                               f", not an array ({elf})")
            if index >= self.shape[0]:
                raise RigError(f"probe variable {path!r}: index {index} is beyond its "
                               f"{self.shape[0]} elements ({elf})")
            inner = self.element if len(self.shape) == 1 else \
                _Type("array", self.size // self.shape[0], element=self.element,
                      shape=self.shape[1:])
            return inner, index * inner.size
        if self.kind not in ("struct", "union"):
            raise RigError(f"probe variable {path!r}: .{member} names a member of a "
                           f"{self.describe()}, which has none ({elf})")
        for mname, off, t in self.members:
            if mname == member:
                return t, off
        raise RigError(f"probe variable {path!r}: {self.describe()} has no member {member!r} "
                       f"(it has {', '.join(m for m, _, _ in self.members)}; {elf})")

    def describe(self) -> str:
        return f"{self.kind} {self.name}".strip() if self.name else self.kind

    def dtype(self, path, elf) -> np.dtype:
        if self.kind == "base":
            if self.base == "f" and self.size != 4:
                raise RigError(f"probe variable {path!r}: a {self.size}-byte float ({elf})")
            return np.dtype(f"<{self.base}{self.size}")
        if self.kind == "array":
            return np.dtype((self.element.dtype(path, elf), self.shape))
        if self.kind in ("struct", "union"):
            return np.dtype({"names": [m for m, _, _ in self.members],
                             "formats": [t.dtype(path, elf) for _, _, t in self.members],
                             "offsets": [o for _, o, _ in self.members],
                             "itemsize": self.size})
        raise RigError(f"probe variable {path!r}: its type {self.name} has no layout to read "
                       f"({elf})")


def _uconst(expr: list) -> int:
    """DW_AT_data_member_location as an expression: DW_OP_plus_uconst ULEB128."""
    if not expr or expr[0] != 0x23:
        raise RigError(f"a DWARF member location {expr} that is not DW_OP_plus_uconst")
    value, shift = 0, 0
    for b in expr[1:]:
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            break
    return value


# --- our firmware's RIG_SAMPLE, from its memory -------------------------------------------------

_FX = "sample_ins.u.fx."
RIG_SAMPLE_VARIABLES = (
    "sample_rec", "sample_prev",
    *(_FX + m for m in ("ax", "acc", "att.g", "att.turn", "vel_mul", "pos_mul", "vel_shift",
                        "pos_shift", "acc_f_shift", "lead_q8")))
"""What a RIG_SAMPLE is made of (firmware/sample.c sample_send_record, firmware/core/ins.c
ins_output): the sample's record fields and counts, and the state the estimate's outputs are
converted from."""


class RigSamples:
    """Every sample's RIG_SAMPLE fields read from our firmware's memory instead of its link.

    Read when sample_process() counts the sample (the low byte of `sample_n` changes): by then
    the sample is done to the end of its block's work (ins_update), which its record sees too,
    and its record fields are written. (The debug pin's edges are no such moment: with a
    data-ready pending, the next sample's pulse starts before this one's block work.) The
    outputs are converted on the host exactly as ins_output() does on the AVR (integer
    arithmetic), so the two instruments give the same values bit for bit
    (tests/hil/test_instruments.py)."""

    def __init__(self, elf, types=None):
        try:
            e = Elf(elf, types)
            counter = e.variable("sample_n")
            variables = [e.variable(name) for name in RIG_SAMPLE_VARIABLES]
        except RigError as err:
            raise RigError(f"{err}; a firmware that is not ours (or without its types) is read "
                           "through its records: --instrument uart") from None
        self.probes = [Probe(f"change:{counter.addr:#x}", variables)]

    def samples(self, records: list[np.ndarray]) -> dict:
        """The fields of runner.samples_of, one row per sample processed, and `cycle`: when it
        was read."""
        r = records[0]
        # a reset's start-up code clearing .bss changes the watched byte too: that read
        # repeats the last sample's fields, and is no sample
        index = r["sample_rec"]["index"]
        keep = np.ones(len(index), bool)
        keep[1:] = index[1:] != index[:-1]
        r = r[keep]
        rec, prev = r["sample_rec"], r["sample_prev"]
        ax = r[_FX + "ax"]
        vsum, psum = ax["vsum"].astype(np.int64), ax["psum"].astype(np.int64)

        def col(k):   # a per-sample scalar of the state, as a column against the axes
            return r[_FX + k].astype(np.int64)[:, None]

        vel = np.clip((vsum * col("vel_mul")) >> 16 >> col("vel_shift"), -32768, 32767)
        pos = ((psum * col("pos_mul")) >> 16) >> col("pos_shift")
        turn = r[_FX + "att.turn"].astype(np.int64) >> 8
        lead = _wrap32(col("lead_q8") * turn)
        grav = _wrap32(r[_FX + "att.g"].astype(np.int64) + lead)
        acc_f = np.clip(r[_FX + "acc"].astype(np.int64) >> col("acc_f_shift"), -32768, 32767)
        return {"sample": rec["index"].astype(np.int64), "acc": prev["acc"].astype(np.int64),
                "gyro": prev["gyro"].astype(np.int64), "acc_f": acc_f, "vel": vel,
                "pos": _wrap32(pos), "up": (grav + 32768) >> 16,
                "compute_cycles": rec["compute"].astype(np.int64),
                "latency_cycles": rec["latency"].astype(np.int64),
                "flags": rec["flags"].astype(np.int64), "cycle": r["cycle"].astype(np.int64)}


def _wrap32(v: np.ndarray) -> np.ndarray:
    """int32 arithmetic's wrap-around, as the AVR computes."""
    return (v + 2**31) % 2**32 - 2**31
