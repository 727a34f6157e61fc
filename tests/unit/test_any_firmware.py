"""Bad input for a firmware under test and its description: one sentence each, no emulator
needed. The HIL side (examples run, columns that never match) is tests/hil/test_examples.py."""

import subprocess

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig import RigError, arduino, paths
from rig.analysis import chip
from rig.model import description as describe
from rig.procedures import foreign


def _load(tmp_path, text):
    p = tmp_path / "fw.toml"
    p.write_text(text)
    return describe.load(p)


def _one_sentence(err) -> str:
    msg = str(err.value)
    assert "\n" not in msg and msg.count(". ") == 0, msg
    return msg


TEXT = '[output]\nprotocol = "text"\ncolumns = ["r", "p"]\nroll = "r"\npitch = "-p"\n'


def test_text_description(tmp_path):
    d = _load(tmp_path, TEXT + '[[send]]\nat_s = 2.0\ntext = "x"\n[[send]]\nat_s = 0.5\n'
              'text = "go\\n"\n')
    assert d.columns == ["r", "p"] and d.separator is None
    assert d.pitch == describe.Field("p", negate=True)
    assert [(s.at_s, s.data) for s in d.send] == [(0.5, b"go\n"), (2.0, b"x")]


@pytest.mark.parametrize("text, names", [
    ('[output]\nprotocol = "csv"\n', "protocol"),
    (TEXT + 'bogus = 1\n', "bogus"),
    ('[output]\nprotocol = "text"\ncolumns = ["r"]\nroll = "x"\npitch = "r"\n', "no column 'x'"),
    ('[output]\nprotocol = "text"\ncolumns = ["r", "r"]\nroll = "r"\npitch = "r"\n',
     "each name once"),
    ('[output]\nprotocol = "text"\nseparator = "|"\ncolumns = ["r"]\n', "separator"),
    ('[output]\nprotocol = "mavlink"\ncolumns = ["r"]\n', "columns"),
    ('[output]\nprotocol = "text"\ncolumns = ["r"]\nroll = "r"\n', "both roll and pitch"),
    ('[output]\nprotocol = "text"\ncolumns = ["r", "p"]\n', "nothing to judge"),
    (TEXT + '[[send]]\nat_s = -1\ntext = "x"\n', "at_s"),
    (TEXT + '[probes]\nroll = "a b"\npitch = "c"\n', "float variable"),
    ('[output]\nprotocol = "text"\nunits = "grad"\ncolumns = ["r"]\n', "units"),
    ('protocol = "text"\n', "unknown key 'protocol'"),
    ('[output\n', "not valid TOML"),
])
def test_bad_description(tmp_path, text, names):
    with pytest.raises(RigError) as err:
        _load(tmp_path, text)
    msg = _one_sentence(err)
    assert names in msg and "fw.toml" in msg


def test_ours_is_the_default_for_our_elf():
    assert foreign.default_description(None).protocol == "rig"
    assert foreign.default_description(paths.FIRMWARE_ELF).protocol == "rig"
    assert foreign.default_description(paths.TESTFW / "idle.elf") is None


def test_elf_for_another_machine(tmp_path):
    with pytest.raises(RigError) as err:
        foreign.firmware_elf(paths.CORE_LIB, tmp_path)  # the host build: x86-64
    assert "ELF for another machine" in _one_sentence(err)


def test_elf_for_another_avr(tmp_path):
    src = tmp_path / "m.c"
    src.write_text("int main(void) { for (;;) {} }\n")
    elf = tmp_path / "mega.elf"
    subprocess.run(["avr-gcc", "-mmcu=atmega2560", "-Os", str(src), "-o", str(elf)], check=True)
    with pytest.raises(RigError) as err:
        foreign.firmware_elf(elf, tmp_path)
    assert "another AVR (architecture avr6)" in _one_sentence(err)


def _hex_line(addr: int, data: bytes, kind: int = 0) -> str:
    raw = bytes([len(data), addr >> 8, addr & 0xFF, kind]) + data
    return ":" + (raw + bytes([-sum(raw) & 0xFF])).hex().upper()


def test_hex_that_does_not_fit(tmp_path):
    hexfile = tmp_path / "big.hex"
    hexfile.write_text("\n".join([_hex_line(0, b"\x0c\x94\x34\x00"),
                                  _hex_line(0x7E00, b"\xff" * 16), ":00000001FF"]) + "\n")
    with pytest.raises(RigError) as err:
        foreign.firmware_elf(hexfile, tmp_path)
    assert "does not fit" in _one_sentence(err) and "0x7e10" in str(err.value)


def test_hex_with_a_bad_checksum(tmp_path):
    hexfile = tmp_path / "bad.hex"
    hexfile.write_text(_hex_line(0, b"\x0c\x94")[:-2] + "00\n:00000001FF\n")
    with pytest.raises(RigError) as err:
        foreign.firmware_elf(hexfile, tmp_path)
    assert "line 1" in _one_sentence(err)


def test_missing_probe_symbol(tmp_path):
    d = _load(tmp_path, TEXT + '[probes]\nroll = "no_such_angle"\npitch = "no_such_pitch"\n')
    with pytest.raises(RigError) as err:
        foreign._probes(paths.FIRMWARE_ELF, True, d)
    assert "no_such_angle" in _one_sentence(err)


def test_probes_of_a_hex(tmp_path):
    d = _load(tmp_path, TEXT + '[probes]\nroll = "a"\npitch = "b"\n')
    with pytest.raises(RigError) as err:
        foreign._probes(tmp_path / "x.hex.elf", False, d)
    assert "Intel HEX, which has no symbols" in _one_sentence(err)


@given(st.lists(st.tuples(st.floats(-180, 180), st.floats(-90, 90)), max_size=20),
       st.lists(st.text(alphabet="abc# \t", max_size=10), max_size=5))
def test_text_lines_parse_or_count(values, junk):
    """Every well-formed line is read with its values, every other non-empty one counted."""
    desc = describe.from_dict({"output": {"protocol": "text", "columns": ["r", "p"],
                                          "roll": "r", "pitch": "p"}})
    lines = [f"{r:.3f}\t {p:.3f}" for r, p in values] + junk
    data = "".join(f"{ln}\r\n" for ln in lines).encode()
    tx = [(i, i + 10) for i in range(len(data))]
    import numpy as np
    outputs, bad = foreign.text_outputs(data, np.array(tx).reshape(-1, 2), desc)
    assert [(o.values["r"], o.values["p"]) for o in outputs] == \
        [(float(f"{r:.3f}"), float(f"{p:.3f}")) for r, p in values]
    assert bad == sum(bool(j.strip()) for j in junk)


def test_offsets_replayed_from_register_writes():
    import numpy as np
    factory = (-2408, 1046, 1241)
    writes = np.array([[100, 0x6B, 0x01], [200, 0x06, 0xF6], [210, 0x07, 0x01],
                       [300, 0x13, 0xFF], [310, 0x14, 0xFE], [400, 0x1A, 3], [410, 0x19, 9]])
    reg, changes = chip.replay(writes, factory)
    assert [(c["register"], c["value"]) for c in changes] == [("XA_OFFS", -2559),
                                                              ("XG_OFFS_USR", -2)]
    cfg = chip.configuration(reg, writes, changes)
    assert cfg["sample_rate_hz"] == 100 and cfg["clock_source"] == "gyro X PLL"
    cal = chip.calibration(reg, changes, np.zeros(3), np.zeros(3), 2.0, 0.1)
    # an ideal unit: the residual is what the registers add (YA/ZA left at the factory trim)
    assert cal["residual_accel_mg"][1] == pytest.approx(1000 * 1046 / 2048)
    assert cal["residual_gyro_dps"][0] == pytest.approx(-2 / 32.8)
    assert cal["converged"] is False


def test_sketch_prototypes():
    src = ("#include <Wire.h>\nstruct P { int a; };\nstatic float f(int a, P *p) {\n"
           "  if (a) { return 1; }\n  return 0;\n}\nvoid setup() {}\n"
           "// void commented() {}\nvoid loop()\n{\n  f(1, 0);\n}\n")
    assert arduino.prototypes(src) == ["static float f(int a, P *p);", "void setup();",
                                       "void loop();"]


def test_displacement_of_a_described_firmware():
    """Positions judged as the rail's: exact positions give no error, a 2 % scale 2 %."""
    import numpy as np

    from rig.model import motion
    truth = motion.load("rail").truth(1000)
    k = np.arange(0, len(truth), 10)
    exact = foreign.judge_position(truth, k, truth.pos[k] - truth.pos[0])
    assert exact["error_m"] == pytest.approx(0, abs=1e-12)
    assert exact["truth_m"] == pytest.approx(1.2, rel=1e-3)
    scaled = foreign.judge_position(truth, k, 1.02 * (truth.pos[k] - truth.pos[0]))
    assert scaled["error_pct"] == pytest.approx(2.0, rel=1e-6)
    still = motion.load("still").truth(1000)
    ks = np.arange(0, len(still), 10)
    assert foreign.judge_position(still, ks, still.pos[ks])["error_m"] is None


def test_local_position_ned_is_turned_into_the_rail_frame():
    d = describe.from_dict({"output": {"protocol": "mavlink"}})
    assert foreign.position({"x": 1.0, "y": 2.0, "z": -3.0}, "LOCAL_POSITION_NED", d) == \
        (1.0, -2.0, 3.0)
    assert foreign.position({"roll": 0.1}, "ATTITUDE", d) is None


def test_yaw_is_read_only_where_declared(tmp_path):
    # without a magnetometer many MAVLink firmwares send a yaw of 0: not judged unless named
    plain = describe.from_dict({"output": {"protocol": "mavlink"}})
    named = describe.from_dict({"output": {"protocol": "mavlink", "yaw": "-yaw"}})
    attitude = {"roll": 0.1, "pitch": 0.2, "yaw": 0.5}
    assert plain.yaw is None and foreign.yaw_of(attitude, "ATTITUDE", plain) is None
    assert foreign.yaw_of(attitude, "ATTITUDE", named) == -0.5
    text = _load(tmp_path, TEXT.replace('columns = ["r", "p"]', 'columns = ["r", "p", "y"]')
                 + 'yaw = "y"\n')
    assert foreign.yaw_of({"r": 0.0, "p": 0.0, "y": 90.0}, "line", text) == \
        pytest.approx(1.5707963)


BASE_TURN = {"segments": [{"type": "still", "duration": 2.0},
                          {"type": "rotate", "axis": "z", "angle": 90.0, "duration": 1.0},
                          {"type": "hold", "duration": 3.0}]}


def test_yaw_is_judged_relative_to_its_start_where_the_profile_turns_about_z():
    import numpy as np

    from rig.model import motion
    truth = motion.from_dict(BASE_TURN, name="base-turn").truth(1000)
    k = np.arange(0, len(truth), 10)
    rp = np.zeros((len(k), 2))
    heading = truth.rpy[k, 2]
    exact, _ = foreign.judge_attitude(truth, k, np.column_stack([rp, heading + 1.0]))
    assert exact["yaw_err_steady_deg"] == pytest.approx(0, abs=1e-9)  # an offset: relative
    assert exact["yaw_err_peak_deg"] == pytest.approx(0, abs=1e-9)
    scaled, _ = foreign.judge_attitude(truth, k, np.column_stack([rp, 1.02 * heading]))
    assert scaled["yaw_err_steady_deg"] == pytest.approx(1.8, rel=1e-6)  # 2 % of 90°
    wrong_way, _ = foreign.judge_attitude(truth, k, np.column_stack([rp, -heading]))
    assert wrong_way["yaw_err_steady_deg"] == pytest.approx(180, abs=1e-6)
    at_rest, lag = foreign.judge_attitude(truth, k, np.column_stack([rp, 1.02 * heading]),
                                          at_rest_only=True)
    assert at_rest["yaw_err_peak_deg"] is None and lag is None
    assert at_rest["yaw_err_steady_deg"] == scaled["yaw_err_steady_deg"]
    undeclared, _ = foreign.judge_attitude(truth, k, np.column_stack([rp, np.full(len(k),
                                                                                 np.nan)]))
    assert undeclared["yaw_err_steady_deg"] is None
    tilt = motion.load("tilt").truth(1000)  # turns about y only: yaw is not judged
    kt = np.arange(0, len(tilt), 10)
    no_turn, _ = foreign.judge_attitude(tilt, kt, np.column_stack([tilt.rpy[kt, :2],
                                                                   np.zeros(len(kt))]))
    assert no_turn["yaw_err_steady_deg"] is None and no_turn["yaw_err_peak_deg"] is None


@given(st.lists(st.integers(1, 15_999), min_size=1, max_size=50), st.integers(0, 3))
def test_compute_latency_from_sample_pin_edges(delays, early):
    """Each edge against the newest sample latched before it; edges before the first sample
    (the firmware's setup) are not counted."""
    import numpy as np
    latched = 1_000_000 + 16_000 * np.arange(len(delays), dtype=np.int64)
    edges = np.concatenate([np.arange(early, dtype=np.int64) * 1000,
                            latched + np.array(delays, dtype=np.int64)])
    lat = foreign.compute_latency(edges, latched)
    assert lat["compute_cycles_max"] == max(delays)
    assert lat["compute_cycles_p50"] in delays
    assert lat["p99_us"] == lat["compute_cycles_p99"] / 16
    assert foreign.compute_latency(np.zeros(0, np.int64), latched)["compute_cycles_p99"] is None
