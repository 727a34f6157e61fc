"""The --fault SPEC grammar (rig.sim.faults, docs/faults.md): records and one-sentence errors."""

import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig import RigError
from rig.mavlink import dialect
from rig.mavlink.link import Parser
from rig.sim import faults

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("spec, records", [
    ("nack@2.0", [(2000, 1, 1.0)]),
    ("nack@2.0-2.5", [(2000, 1, 1.0), (2500, 1, 0.0)]),
    ("stuck@1.5", [(1500, 2, 1.0)]),
    ("bus-low@3", [(3000, 3, 1.0)]),
    ("int-stop@2", [(2000, 4, 1.0)]),
    ("clone-whoami:0x98", [(0, 5, 152.0)]),
    ("saturate@2.2", [(2200, 6, 32.0)]),
    ("saturate@2.2:40", [(2200, 6, 40.0)]),
    ("temp-step@1:+15", [(1000, 7, 15.0)]),
    ("temp-step@1-1.5:-10", [(1000, 7, -10.0), (1500, 7, 0.0)]),
    ("bit-errors@0:1e-4", [(0, 8, 1e-4)]),
    ("drop-bytes@1:0.01", [(1000, 9, 0.01)]),
    ("garbage@2:200", [(2000, 10, 200.0)]),
    ("flood@1:2000", [(1000, 11, 2000.0)]),
    ("wdt-reset@4", [(4000, 12, 1.0)]),
    ("ext-reset@4", [(4000, 13, 1.0)]),
    ("brownout@4", [(4000, 14, 1.0)]),
    ("eeprom-corrupt", [(0, 15, 4.0)]),
    ("eeprom-corrupt:16", [(0, 15, 16.0)]),
])
def test_every_fault_of_the_issue_parses_to_its_records(spec, records):
    assert faults.parse(spec).records() == records


def test_offset_moves_timed_faults_but_not_those_before_boot():
    got = faults.parse_all(["nack@1-1.2", "eeprom-corrupt", "clone-whoami:0x70"], offset_s=0.3)
    assert got == [(0, 5, 112.0), (0, 15, 4.0), (1300, 1, 1.0), (1500, 1, 0.0)]


def test_a_clear_and_a_new_start_at_one_sample_leave_the_fault_on():
    got = faults.parse_all(["nack@1-2", "nack@2-3"])
    assert got[1:3] == [(2000, 1, 0.0), (2000, 1, 1.0)]


def test_ids_are_unique_and_the_docs_list_every_name():
    assert len(faults.BY_ID) == len(faults.KINDS)
    doc = (ROOT / "docs" / "faults.md").read_text()
    for name in faults.KINDS:
        assert f"| `{name}` |" in doc


def test_harness_ids_match():
    """faults.c switches on the enum in harness.h: same names, same order, from 1."""
    header = (ROOT / "rig" / "sim" / "harness" / "harness.h").read_text()
    enum = re.search(r"FAULT_NACK = 1,(.*?)\};", header, re.S).group(0)
    names = re.findall(r"FAULT_(\w+)", enum)
    c_names = [n.lower().replace("_", "-") for n in names]
    py = [faults.BY_ID[i].name for i in range(1, len(faults.BY_ID) + 1)]
    aliases = {"who-am-i": "clone-whoami"}
    assert [aliases.get(n, n) for n in c_names] == py


@pytest.mark.parametrize("spec, named", [
    ("", "is not NAME[@START[-END]][:VALUE]"),
    ("nack@", "is not NAME[@START[-END]][:VALUE]"),
    ("gone@2", "unknown fault 'gone'"),
    ("nack", "nack needs a start time"),
    ("nack@x", "start 'x' is not a number of seconds"),
    ("nack@inf", "must be a finite time"),
    ("nack@2-1", "end 1 s is not after start 2 s"),
    ("nack@2-zz", "end 'zz' is not a number of seconds"),
    ("nack@2:5", "nack takes no value"),
    ("wdt-reset@4-5", "wdt-reset is a one-shot fault and takes no end time"),
    ("eeprom-corrupt@1", "eeprom-corrupt happens before boot and takes no @time"),
    ("clone-whoami", "clone-whoami needs a value: WHO_AM_I byte"),
    ("clone-whoami:0x1FF", "value 0x1FF is outside 0..255"),
    ("clone-whoami:banana", "value 'banana' is not an integer"),
    ("temp-step@1", "temp-step needs a value"),
    ("temp-step@1:hot", "value 'hot' is not a number"),
    ("bit-errors@0:2", "value 2 is outside 1e-09..1"),
    ("bit-errors@0:0", "value 0 is outside"),
    ("garbage@1:1.5", "value '1.5' is not an integer"),
    ("drop-bytes@1:nan", "value nan is outside"),
    ("i2c-bogus@1.0", "unknown fault 'i2c-bogus'; known: nack, stuck,"),
    ("nack@-1", "start '-1' must be a finite time of 0 s or more"),
    ("nack@1e-3-x", "end 'x' is not a number of seconds"),
])
def test_malformed_specs_are_one_sentence_naming_the_spec(spec, named):
    with pytest.raises(RigError) as err:
        faults.parse(spec)
    msg = str(err.value)
    assert msg.startswith(f"--fault {spec!r}: ") and named in msg
    assert msg.count(". ") == 0 and "\n" not in msg


def test_a_fault_after_the_profile_is_named():
    with pytest.raises(RigError, match=r"--fault 'nack@9': starts at 9 s, after the profile's "
                                       r"end \(2 s\)"):
        faults.parse_all(["nack@9"], duration_s=2.0)


@settings(derandomize=True, database=None, max_examples=300, deadline=None)
@given(st.text(alphabet="abcdefghiklmnorstuvw-@:.0123456789+ex", max_size=24))
def test_any_text_parses_or_is_a_rig_error(text):
    try:
        f = faults.parse(text)
    except RigError as e:
        assert str(e).startswith("--fault ")
    else:
        for index, fid, value in f.records():
            assert index >= 0 and fid in faults.BY_ID
            kind = faults.BY_ID[fid]
            assert value == 0 or kind.low <= value <= kind.high


def test_message_cycles_place_each_frame_at_the_tick_its_last_byte_went_out():
    mod = dialect.module()
    mav = mod.MAVLink(None, 1, 1)
    frames = []
    for _ in range(3):
        frames.append(bytearray(mod.MAVLink_heartbeat_message(18, 0, 0, 0, 4, 3).pack(mav)))
        mav.seq += 1
    assert [len(f) for f in frames] == [21, 21, 21]
    frames[1][-1] ^= 0xFF  # a bit error: the middle frame is rejected, the others stay placed
    msgs = Parser().feed(b"".join(frames))
    assert len(msgs) == 2
    tx = np.array([[16000, 10], [32000, 42], [48000, 63]])  # bytes out by each tick
    assert faults.message_cycles(msgs, tx) == [32000, 48000]
    assert faults.message_cycles(msgs, np.zeros((0, 2), int)) == [0, 0]


@pytest.mark.parametrize("mcusr, cause", [(0x01, "power-on"), (0x02, "external"),
                                          (0x04, "brown-out"), (0x08, "watchdog"),
                                          (0x0A, "watchdog"), (0, "unknown")])
def test_reset_cause_names_the_mcusr_bit(mcusr, cause):
    assert faults.reset_cause(mcusr) == cause


@pytest.mark.parametrize("spec, name, start, end", [
    ("NACK@1", "nack", 1.0, None),
    ("i2c-nack@1.0", "nack", 1.0, None),
    ("I2C-NACK@1.0-2", "nack", 1.0, 2.0),
    ("nack@1e-3", "nack", 1e-3, None),
    ("nack@1e-3-2.5e0", "nack", 1e-3, 2.5),
    (" Stuck@0.5 ", "stuck", 0.5, None),
])
def test_the_spellings_users_type_name_the_fault_they_mean(spec, name, start, end):
    fault = faults.parse(spec)
    assert (fault.name, fault.start_s, fault.end_s) == (name, start, end)
