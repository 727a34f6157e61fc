"""The example sketches (examples/), unmodified Arduino firmware, through the command a user
runs: `rig run tilt --firmware build/examples/NAME.elf --describe examples/NAME.toml --json F`,
judged against examples/limits.toml."""

import json
import subprocess
import sys

import pytest
from metrics_contract import METRIC_KEYS

from rig import paths
from rig.limits import judge, load_limits
from rig.model import description as describe
from rig.procedures import foreign

EXAMPLES = ("mpu_angles", "mpu_mavlink")


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_tilt(name, examples_built, tmp_path):
    out = tmp_path / "metrics.json"
    r = subprocess.run([sys.executable, "-m", "rig", "run", "tilt", "--firmware",
                        str(examples_built / f"{name}.elf"), "--describe",
                        str(paths.ROOT / "examples" / f"{name}.toml"), "--json", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())
    for section, keys in METRIC_KEYS.items():  # all of them, null where they do not apply
        assert keys <= set(m[section]), section
    limits = load_limits(paths.ROOT / "examples" / "limits.toml")
    items = judge(m, limits)
    failed = [i for i in items if not i["passed"]]
    assert not failed, failed
    # every limit applied: a metric that came out null would pass unjudged
    assert len(items) == sum(len(t) for t in limits.values())
    assert m["calibration"]["converged"] is True
    assert m["chip"]["sample_rate_hz"] == 100 and m["chip"]["dlpf_hz"] == 44
    assert {c["register"] for c in m["chip"]["offsets_written"]} == {
        "XA_OFFS", "YA_OFFS", "ZA_OFFS", "XG_OFFS_USR", "YG_OFFS_USR", "ZG_OFFS_USR"}
    # the output is read whole: 100 Hz from the end of calibration to the end of the profile
    assert m["output"]["attitudes"] >= 0.95 * 100 * (m["sim"]["sim_s"] - 1.1)
    assert m["output"]["unparsed"] == (2 if name == "mpu_angles" else 0)  # its two # lines
    # the byte time bounds the latency from below: the last byte's 10 bits at 115200 baud
    assert m["latency"]["output_p50_us"] > 1e6 * 10 / 115200
    assert m["angle"]["yaw_err_steady_deg"] is None  # the tilt turns about y only
    # the MAVLink example toggles its sample_pin: from data-ready past the 14-byte bus read
    # (400 kHz: over 0.4 ms, 6,400 cycles) and its filter, within the 10 ms sample period
    p99 = m["latency"]["compute_cycles_p99"]
    assert (p99 is None) if name == "mpu_angles" else 6_400 < p99 < 160_000, m["latency"]


def test_example_yaw_is_judged_where_the_profile_turns_about_z(examples_built, tmp_path):
    """The MAVLink example declares its yaw (the gyro's alone): judged relative to its start
    through the tilt table's base turned 90° about the vertical."""
    turn = tmp_path / "base-turn.toml"
    turn.write_text('[[segments]]\ntype = "still"\nduration = 2.5\n'
                    '[[segments]]\ntype = "rotate"\naxis = "z"\nangle = 90.0\nduration = 1.0\n'
                    '[[segments]]\ntype = "hold"\nduration = 3.0\n')
    desc = describe.load(paths.ROOT / "examples" / "mpu_mavlink.toml")
    m, error = foreign.run(examples_built / "mpu_mavlink.elf", desc, str(turn))
    assert error is None, error
    # the gyro's scale error (typical: up to 3 %) on 90°, once calibrated
    assert m["angle"]["yaw_err_steady_deg"] < 3.0, m["angle"]
    assert m["angle"]["yaw_err_peak_deg"] < 5.0, m["angle"]
    negated = describe.from_dict({"output": {"protocol": "mavlink", "yaw": "-yaw"}})
    wrong, _ = foreign.run(examples_built / "mpu_mavlink.elf", negated, str(turn))
    assert wrong["angle"]["yaw_err_steady_deg"] > 170  # turned the other way: it is compared


def test_example_hex_reads_as_its_elf(examples_built, tmp_path):
    """The Intel HEX of a sketch (what the Arduino IDE exports) runs as its ELF does: the same
    image, so the same bytes out, and no probes (a HEX has no symbols)."""
    desc = describe.load(paths.ROOT / "examples" / "mpu_mavlink.toml")
    short = tmp_path / "short.toml"
    short.write_text('[[segments]]\ntype = "still"\nduration = 1.5\n')
    m_elf, err_elf = foreign.run(examples_built / "mpu_mavlink.elf", desc, str(short))
    m_hex, err_hex = foreign.run(examples_built / "mpu_mavlink.hex", desc, str(short))
    assert err_elf is None and err_hex is None
    assert m_hex["output"] == m_elf["output"]
    assert m_hex["latency"] == m_elf["latency"]
    assert m_hex["output"]["kinds"]["ATTITUDE"] > 0


def test_columns_that_never_match(examples_built, tmp_path):
    desc_path = tmp_path / "wrong.toml"
    desc_path.write_text('[output]\nprotocol = "text"\nseparator = ","\n'
                         'columns = ["roll", "pitch"]\nroll = "roll"\npitch = "pitch"\n')
    short = tmp_path / "short.toml"
    short.write_text('[[segments]]\ntype = "still"\nduration = 1.5\n')
    r = subprocess.run([sys.executable, "-m", "rig", "run", str(short), "--firmware",
                        str(examples_built / "mpu_angles.elf"), "--describe", str(desc_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 1
    message = r.stderr.strip().splitlines()[-1]
    assert message.startswith("rig: none of the ") and "fix separator or columns" in message
    assert "Traceback" not in r.stderr


def test_no_description_says_what_it_saw(examples_built):
    r = subprocess.run([sys.executable, "-m", "rig", "run", "tilt", "--firmware",
                        str(examples_built / "mpu_mavlink.elf")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "has no description: in 5 s it sent MAVLink (ATTITUDE x" in line
    assert "--describe FILE.toml" in line
