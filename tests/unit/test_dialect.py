"""The rig dialect: every message survives a trip through rig.mavlink.link, the standard messages
are true copies of common.xml, the custom ids are free, and the generated module matches the XML."""

import re
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import pymavlink
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import paths
from rig.mavlink import dialect
from rig.mavlink.link import HOST_COMPONENT, HOST_SYSTEM, Link

MOD = dialect.module()
MESSAGES = sorted(MOD.mavlink_map.values(), key=lambda cls: cls.id)
BUNDLED_XML = Path(pymavlink.__file__).parent / "dialects" / "v20"
CUSTOM_FIRST = 48000

INT_RANGES = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}


def fields(cls):
    """(name, C type, array length or 0) of every field, extensions included."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return [(n, t, lengths[n]) for n, t in zip(cls.fieldnames, cls.fieldtypes, strict=True)]


def scalar(ctype):
    if ctype in INT_RANGES:
        return st.integers(*INT_RANGES[ctype])
    if ctype == "float":
        return st.floats(width=32)  # NaN and infinities included: MAVLink carries the bits
    if ctype == "double":
        return st.floats()
    raise AssertionError(f"no strategy for {ctype}: extend the test for the new field type")


def field_value(ctype, length):
    if ctype == "char":
        return st.binary(max_size=length or 1)
    if length:
        return st.lists(scalar(ctype), min_size=length, max_size=length)
    return scalar(ctype)


def message_of(cls):
    return st.fixed_dictionaries({n: field_value(t, k) for n, t, k in fields(cls)}).map(
        lambda kw: (cls(**kw), kw)
    )


def f32_bits(x):
    return struct.pack("<f", x)


def assert_same(ctype, sent, got, name):
    """Compare a received field with what was sent, as the wire defines it."""
    if ctype == "char":
        # pymavlink's reading of char[N]: the text is what precedes the first NUL, as ASCII
        # with replacement characters (the raw bytes are checked by the caller).
        assert got == sent.split(b"\0", 1)[0].decode("ascii", errors="replace"), name
    elif isinstance(sent, list):
        assert len(got) == len(sent), name
        for s, g in zip(sent, got, strict=True):
            assert_same(ctype, s, g, name)
    elif ctype == "float":
        # Bitwise: NaN (with its payload), infinities and -0.0 cross the link unchanged.
        assert f32_bits(got) == f32_bits(sent), (name, sent, got)
    elif ctype == "double":
        assert struct.pack("<d", got) == struct.pack("<d", sent), (name, sent, got)
    else:
        assert got == sent, name


@pytest.fixture(scope="module")
def loop():
    with Link("loop://") as link:
        yield link


@pytest.mark.parametrize("cls", MESSAGES, ids=lambda cls: cls.msgname)
def test_round_trip_every_message(loop, cls):
    @given(message_of(cls))
    def check(case):
        msg, sent = case
        frame = loop.pack(msg)
        loop.port.write(frame)
        got = loop.recv(1.0)
        assert len(got) == 1
        (m,) = got
        assert m.get_type() == cls.msgname
        assert (m.get_srcSystem(), m.get_srcComponent()) == (HOST_SYSTEM, HOST_COMPONENT)
        assert bytes(m.get_msgbuf()) == frame
        for name, ctype, _ in fields(cls):
            assert_same(ctype, sent[name], getattr(m, name), name)
            if ctype == "char":
                # NUL-padded on the wire; the decoder strips the trailing NULs only.
                assert getattr(m, f"_{name}_raw") == sent[name].rstrip(b"\0"), name

    check()
    assert loop.stats.crc_errors == 0 and loop.stats.lost == 0 and loop.stats.bytes_discarded == 0


def test_all_zero_payload_round_trips(loop):
    # MAVLink v2 strips trailing zero bytes down to one; the decoder must pad them back.
    msg = MOD.MAVLink_rig_sample_message(0, [0] * 3, [0] * 3, [0] * 3, [0] * 3, [0] * 3,
                                         [0] * 3, 0, 0, 0)
    frame = loop.pack(msg)
    assert frame[1] == 1  # payload length on the wire
    loop.port.write(frame)
    (m,) = loop.recv(1.0)
    assert m.acc == [0, 0, 0] and m.pos == [0, 0, 0] and m.flags == 0


def test_standard_messages_are_copies_of_common():
    # Same name, fields and CRC extra as common.xml: stock tools decode them from our frames.
    from pymavlink.dialects.v20 import common

    standard = [cls for cls in MESSAGES if cls.id < CUSTOM_FIRST]
    assert {c.msgname for c in standard} >= {
        "HEARTBEAT", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_VALUE", "PARAM_SET",
        "COMMAND_LONG", "COMMAND_ACK", "STATUSTEXT", "ATTITUDE", "LOCAL_POSITION_NED",
        "RAW_IMU", "SCALED_IMU", "HIL_SENSOR",
    }
    for cls in standard:
        ref = common.mavlink_map[cls.id]
        assert cls.msgname == ref.msgname
        assert cls.crc_extra == ref.crc_extra, cls.msgname
        assert fields(cls) == fields(ref), cls.msgname


def bundled_ids(pattern):
    ids = set()
    for xml in BUNDLED_XML.glob("*.xml"):
        ids |= {int(v) for v in re.findall(pattern, xml.read_text(errors="replace"))}
    return ids


def test_custom_ids_are_unused_by_bundled_dialects():
    custom = {cls.id for cls in MESSAGES if cls.id >= CUSTOM_FIRST}
    assert custom, "the dialect has custom RIG_* messages"
    assert all(cls.msgname.startswith("RIG_") for cls in MESSAGES if cls.id in custom)
    assert not custom & bundled_ids(r'<message id="(\d+)"')
    commands = {v for k, v in vars(MOD).items() if k.startswith("MAV_CMD_RIG_")}
    assert commands and not commands & bundled_ids(r'<entry value="(\d+)" name="MAV_CMD_')


def test_generated_module_matches_the_xml():
    # A stale build/ (XML edited, `make build` not rerun) would decode with old CRC extras.
    declared = {}
    for xml in (paths.DIALECT_XML, BUNDLED_XML / "minimal.xml"):
        for m in ET.parse(xml).getroot().iter("message"):
            declared[int(m.get("id"))] = m.get("name")
    assert {cls.id: cls.msgname for cls in MESSAGES} == declared


def test_sample_record_fits_1khz_at_1mbaud():
    # Worst case: no trailing zeros to strip. 8N1 is 10 bits a byte; keep 20 % of the line
    # for everything else the firmware sends.
    ones = {n: ([1] * k if k else 1) if t != "float" else ([1.0] * k if k else 1.0)
            for n, t, k in fields(MOD.MAVLink_rig_sample_message)}
    frame = MOD.MAVLink_rig_sample_message(**ones).pack(MOD.MAVLink(None))
    assert len(frame) * 10 * 1000 <= 0.8 * 1_000_000, len(frame)

