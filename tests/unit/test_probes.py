"""Probes (rig.sim.probes + rig-harness --probe): variables named from real ELFs, read from the
emulated AVR's memory at each moment, against what the firmware does at those moments."""

import shutil
import subprocess

import numpy as np
import pytest

from rig import RigError, paths
from rig.sim import Harness, fw_elf
from rig.sim.probes import Elf, Probe

# mpu_raw's config command (tests/unit/test_sim_harness.py config_cmd): 1 kHz, DLPF 1, +-2 g,
# 250 dps, INT active high, no offsets
CONFIG = b"C" + bytes([0, 1, 0, 0, 0]) + bytes(12)
STILL = np.tile([0, 0, 9.80665, 0, 0, 0, 25.0], (60, 1))


def test_each_moment_reads_the_variable_as_the_firmware_has_it_then():
    """mpu_raw counts data-ready interrupts in `ints` (its INT0 ISR) and raises PB0 for each
    sample it then reads. At the INT edge the ISR has not run yet; a change: probe fires right
    after its increment; every:N on the multiples of N; exit once, with the final count."""
    elf = Elf(fw_elf("mpu_raw"))
    ints = elf.variable("ints", "uint8")   # a test firmware without DWARF: typed by hand
    assert ints.dtype == np.uint8
    probes = [Probe("int", [ints]), Probe(f"change:{ints.addr:#x}", [ints]),
              Probe("rise:B0", [ints]), Probe("every:16000", [ints]), Probe("exit", [ints])]
    with Harness(fw_elf("mpu_raw"), probes=probes) as h:
        h.capture_uart()
        h.send_samples(STILL[:1])
        h.send_uart(CONFIG)
        h.send_samples(STILL[1:])
        h.end()
        h.wait()
    at_int, changed, rises, every, end = h.probe_records
    n = len(h.events.int_cycles)
    assert n > 30
    assert (at_int["cycle"] == h.events.int_cycles).all()
    assert (at_int["ints"] == np.arange(n) % 256).all()
    assert (changed["ints"] == np.arange(1, n + 1) % 256).all()
    assert (changed["cycle"] > at_int["cycle"]).all() and (changed["cycle"] - at_int["cycle"]
                                                           < 200).all()   # the ISR's entry
    rise_cycles = h.events.pin_cycles[h.events.pin_levels == 1]
    assert (rises["cycle"] == rise_cycles).all() and (rises["ints"] >= 1).all()
    assert (every["cycle"] % 16000 == 0).all() and len(every) >= 60
    assert len(end) == 1 and end["ints"][0] == n % 256 and end["cycle"][0] >= every["cycle"][-1]


def test_types_and_members_come_from_dwarf():
    elf = Elf(paths.built(paths.FIRMWARE_ELF), paths.built(paths.FIRMWARE_DEBUG_ELF))
    rec = elf.variable("sample_rec")   # a static LTO renamed sample_rec.lto_priv.N
    assert rec.dtype.names == ("index", "compute", "latency", "flags", "due")
    assert rec.dtype.itemsize == 10   # packed, as avr-gcc lays it out
    ax = elf.variable("sample_ins.u.fx.ax")
    psum = elf.variable("sample_ins.u.fx.ax[2].psum")
    assert psum.dtype == np.int32
    assert psum.addr == ax.addr + 2 * ax.dtype.base.itemsize + ax.dtype.base.fields["psum"][1]


@pytest.mark.parametrize("name, type, says", [
    ("no_such_thing", None, "symbol 'no_such_thing' is not in .*ins.elf"),
    ("sample_n", "int64", r"type int64 \(8 bytes\) does not fit 'sample_n', 4 bytes in .*ins.elf"),
    ("sample_n", "int24", "type 'int24' is not one of"),
    ("sample_ins.u.fx.nothing", None, "has no member 'nothing'"),
    ("sample_ins.u.fx.ax[3]", None, "index 3 is beyond its 3 elements"),
    ("sample_n.x", None, r"\.x names a member of a base .*, which has none"),
    ("sample_ins..u", None, "give a symbol, then .member or"),
])
def test_bad_names_and_types_are_one_sentence_naming_symbol_and_file(name, type, says):
    elf = Elf(paths.built(paths.FIRMWARE_ELF), paths.built(paths.FIRMWARE_DEBUG_ELF))
    with pytest.raises(RigError, match=says):
        elf.variable(name, type)


def test_an_elf_without_dwarf_or_without_symbols_is_named(tmp_path):
    plain = Elf(paths.built(paths.FIRMWARE_ELF))   # the image: symbols, no DWARF
    with pytest.raises(RigError, match=r"ins.elf has no DWARF type for 'sample_rec'.*-gdwarf-4"):
        plain.variable("sample_rec")
    with pytest.raises(RigError, match="no DWARF type for 'sample_ins', so its members"):
        plain.variable("sample_ins.u.fx.acc")
    assert plain.variable("sample_n", "uint32").dtype == np.uint32
    stripped = tmp_path / "stripped.elf"
    shutil.copy(paths.FIRMWARE_ELF, stripped)
    subprocess.run(["avr-strip", str(stripped)], check=True)
    with pytest.raises(RigError, match=f"{stripped} has no symbol table"):
        Elf(stripped)
    other = Elf(paths.FIRMWARE_ELF, fw_elf("mpu_raw"))   # types from another build
    with pytest.raises(RigError, match="no DWARF type for 'sample_rec'"):
        other.variable("sample_rec")


def test_bad_moments_are_refused_on_both_sides(tmp_path):
    with pytest.raises(RigError, match="probe moment 'rise:A9'"):
        Probe("rise:A9")
    for spec, says in [("rise:B0", "give MOMENT@ADDR"), ("soon@0x100+2", "the moment is"),
                       ("int@0x8ff+2", "outside the data space"), ("every:0@0x100+1", "positive")]:
        proc = subprocess.run([str(paths.HARNESS), "--elf", str(fw_elf("idle")), "--probe", spec,
                               "--probe-out", str(tmp_path / "p.bin")],
                              capture_output=True, text=True, timeout=10)
        assert proc.returncode == 2 and says in proc.stderr, proc.stderr
        assert proc.stderr.count("\n") == 1
