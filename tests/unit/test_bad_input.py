"""Bad input gets one clear sentence naming it (issue 10): every command-line option, profile
file, sensor preset, limits file and parameter value; the profile and preset loaders and the
host link parser are fuzzed with hypothesis. CLI cases run `python -m rig` as a subprocess.

Options that are validated before any session runs use a test firmware (build/testfw/idle.elf)
so that no emulation is needed; parameter values need the real firmware's verdict (sim_only)."""

import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig import RigError, paths
from rig.limits import load_limits
from rig.mavlink import dialect
from rig.mavlink.link import Parser
from rig.model import imu, motion

fuzz = settings(derandomize=True, database=None, deadline=None, max_examples=300,
                suppress_health_check=[HealthCheck.too_slow])
IDLE = paths.TESTFW / "idle.elf"
FIRMWARE = Path(os.environ.get("RIG_FIRMWARE_ELF", paths.FIRMWARE_ELF))


def rig(*args, timeout=120, cwd=None):
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(paths.ROOT)})


def one_sentence(stderr: str) -> str:
    """The error line: exactly one, from rig (or argparse), no traceback."""
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.strip().splitlines() if ln.startswith(("rig:", "rig run:",
                                                                         "rig accept:"))]
    assert len(lines) == 1, stderr
    return lines[0]


@pytest.fixture(scope="module")
def short_profile(tmp_path_factory):
    path = tmp_path_factory.mktemp("profiles") / "short.toml"
    path.write_text('name = "short"\n[[segments]]\ntype = "still"\nduration = 0.2\n')
    return path


# --- command-line options ------------------------------------------------------------------


@pytest.mark.parametrize("args, named", [
    (["--seed", "x"], "--seed x: give an integer from 0 to 4294967295"),
    (["--seed", "-1"], "--seed -1: give an integer from 0 to 4294967295"),
    (["--seed", "99999999999999999999"], "give an integer from 0 to 4294967295"),
    (["--param", "TLM_DIV=1e99"], "--param TLM_DIV=1e99: give a finite number (a parameter "
     "is a float32"),
    (["--param", "RATE_HZ=nan"], "--param RATE_HZ=nan: give a finite number"),
    (["--param", "RATE_HZ=inf"], "--param RATE_HZ=inf: give a finite number"),
    (["--param", "RATE_HZ=333"], "--param RATE_HZ=333: the firmware samples at 100, 200"),
    (["--fault", "nack@-1"], "start '-1' must be a finite time of 0 s or more"),
    (["--fault", "i2c-bogus@0.1"], "unknown fault 'i2c-bogus'; known: nack,"),
    (["--rate", "7"], "--rate 7: the firmware samples at 100, 200, 250, 500, 1000 Hz"),
    (["--rate", "fast"], "argument --rate: invalid int value: 'fast'"),
    (["--filter", "median"], "--filter 'median': choose one of none, kalman, noise, sma"),
    (["--imu", "cheap"], "no IMU preset named 'cheap'"),
    (["--param", "ACC_FS"], "--param 'ACC_FS' is not NAME=VALUE"),
    (["--param", "ACC_FS=eight"], "--param ACC_FS: 'eight' is not a number"),
    (["--fault", "nack@soon"], "--fault 'nack@soon': start 'soon' is not a number of seconds"),
    (["--fault", "meteor@1"], "--fault 'meteor@1': unknown fault 'meteor'"),
    (["--fault", "nack@5"], "--fault 'nack@5': starts at 5 s, after the profile's end (0.2 s)"),
    (["--rig", "usb"], "--rig 'usb': use `sim`"),
    (["--json", "/nonexistent/m.json"], "--json /nonexistent/m.json: /nonexistent is not a "
     "writable directory"),
    (["--tlog", "/nonexistent/r.tlog"], "--tlog /nonexistent/r.tlog: /nonexistent is not a "
     "writable directory"),
    (["--report", "/nonexistent/deeper/dir"], "--report /nonexistent/deeper/dir: "
     "/nonexistent/deeper is not a writable directory"),
    (["--firmware", "/nonexistent/ins.elf"], "firmware /nonexistent/ins.elf does not exist"),
])
def test_bad_run_option_is_one_sentence_naming_it(short_profile, args, named):
    base = ["run", str(short_profile), "--no-calibrate"]
    if "--firmware" not in args:
        base += ["--firmware", str(IDLE)]
    proc = rig(*base, *args)
    assert proc.returncode == 2, proc.stderr
    assert named in one_sentence(proc.stderr)


@pytest.mark.parametrize("args, named", [
    (["--tcp", "5760"], "--tcp '5760': give HOST:PORT"),
    (["--out", "tcp:127.0.0.1:14550"], "--out 'tcp:127.0.0.1:14550': give udp:HOST:PORT"),
    (["--out", "udp:127.0.0.1"], "--out 'udp:127.0.0.1': give udp:HOST:PORT"),
    (["--out", "udp:127.0.0.1:0"], "--out 'udp:127.0.0.1:0': give udp:HOST:PORT"),
    (["--speed", "0"], "--speed 0: give a factor of real time above 0"),
    (["--speed", "nan"], "--speed nan: give a factor of real time above 0"),
    (["--tcp", "0.0.0.0:5760"], "--tcp 0.0.0.0:5760 listens beyond this machine, with no "
     "authentication"),
    (["--tcp", "nosuchhost.invalid:5760"], "'nosuchhost.invalid' is not an address this "
     "machine can resolve"),
])
def test_bad_serve_option_is_one_sentence_naming_it(args, named):
    proc = rig("sim", "serve", "--tcp", "127.0.0.1:0", *args)
    assert proc.returncode == 2, proc.stderr
    assert named in one_sentence(proc.stderr)


def test_a_firmware_that_is_no_image_is_named(tmp_path, short_profile):
    hexfile = tmp_path / "ins.hex"
    hexfile.write_text(":00000001FF\n")  # an Intel HEX with no data
    proc = rig("run", str(short_profile), "--no-calibrate", "--firmware", str(hexfile))
    assert proc.returncode == 2
    assert f"{hexfile} holds no data" in one_sentence(proc.stderr)
    text = tmp_path / "notes.txt"
    text.write_text("not firmware\n")
    proc = rig("run", str(short_profile), "--no-calibrate", "--firmware", str(text))
    assert proc.returncode == 2
    assert f"{text} is neither an ELF nor an Intel HEX" in one_sentence(proc.stderr)


@pytest.mark.parametrize("args, named", [
    (["--seed", "many"], "--seed many: give an integer from 0 to 4294967295"),
    (["--imu", "cheap"], "no IMU preset named 'cheap'"),
    (["--json", "/nonexistent/a.json"], "--json /nonexistent/a.json: /nonexistent is not a "
     "writable directory"),
])
def test_bad_accept_option_is_one_sentence_naming_it(args, named):
    proc = rig("accept", "--firmware", str(IDLE), *args)
    assert proc.returncode == 2, proc.stderr
    assert named in one_sentence(proc.stderr)


@pytest.mark.parametrize("args, named", [
    (["--fault", "nack@1"], "--fault nack@1: faults are injected by the emulator"),
    (["--rate", "1000"], "--rate 1000: serial:/dev/rig-no-such-port takes injected samples "
     "at up to 500 Hz"),
])
def test_what_a_board_cannot_do_is_refused_before_its_port_is_opened(short_profile, args,
                                                                     named):
    proc = rig("run", str(short_profile), "--rig", "serial:/dev/rig-no-such-port", *args,
               timeout=10)
    assert proc.returncode == 2 and named in one_sentence(proc.stderr)


def _hex_at(tmp_path, address: int) -> Path:
    from intelhex import IntelHex
    image = IntelHex()
    image.puts(address, b"\x0c\x94\x34\x00")
    path = tmp_path / f"at{address:x}.hex"
    image.write_hex_file(str(path))
    return path


@pytest.mark.parametrize("make, named", [
    (lambda tmp: tmp, "is a directory; give the .hex file"),
    (lambda tmp: Path("/etc/hostname"), "not a valid Intel HEX file"),
    (lambda tmp: tmp / "none.hex", "no such file"),
    (lambda tmp: _hex_at(tmp, 0x7E00), "reaches address 0x7e03, past the 32256 B below the "
     "Uno's bootloader"),
])
def test_an_image_avrdude_cannot_write_is_refused_before_avrdude(tmp_path, make, named):
    proc = rig("flash", "--port", "/dev/rig-no-such-port", "--hex", str(make(tmp_path)),
               timeout=10)
    assert proc.returncode == 2 and named in one_sentence(proc.stderr)


def test_a_hex_that_fits_goes_on_to_the_port(tmp_path):
    proc = rig("flash", "--port", "/dev/rig-no-such-port", "--hex", str(_hex_at(tmp_path, 0)),
               timeout=10)
    assert proc.returncode == 2 and "--port /dev/rig-no-such-port: no such port" in \
        one_sentence(proc.stderr)


# --- profile files -------------------------------------------------------------------------


@pytest.mark.parametrize("text, named", [
    ("segments = [", "not valid TOML"),
    ('name = "x"\n', "needs a non-empty list of [[segments]]"),
    ('[[segments]]\ntype = "hover"\nduration = 1\n', "unknown segment type 'hover'"),
    ('[[segments]]\ntype = "still"\nduration = -1\n', "`duration` = -1.0 must be positive"),
    ('[[segments]]\ntype = "still"\nduration = "long"\n',
     "`duration` must be a number, got 'long'"),
    ('[[segments]]\ntype = "still"\nduration = 1\nspeed = 3\n', "unknown key 'speed'"),
    ('[[segments]]\ntype = "still"\nduration = inf\n', "`duration` = inf must be a finite "
     "number"),
    ('[[segments]]\ntype = "translate"\naxis = "w"\ndistance = 1\nduration = 2\n',
     "`axis` = 'w'"),
])
def test_bad_profile_file_is_one_sentence_naming_the_file(tmp_path, text, named):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = rig("run", str(path), "--no-calibrate", "--firmware", str(IDLE))
    assert proc.returncode == 2
    line = one_sentence(proc.stderr)
    assert str(path) in line and named in line


def test_a_missing_profile_is_named():
    proc = rig("run", "/nonexistent/p.toml", "--no-calibrate", "--firmware", str(IDLE))
    assert proc.returncode == 2
    assert "/nonexistent/p.toml" in one_sentence(proc.stderr)


# Any TOML-shaped data: the loader gives a Profile or one RigError sentence, nothing else.
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
segment = st.fixed_dictionaries(
    {"type": st.sampled_from(["still", "translate", "rotate", "hold", "bogus"])},
    optional={"duration": scalars | st.floats(0.01, 5), "axis": scalars | st.sampled_from(
        ["x", "-y", "z"]) | st.lists(st.floats(-2, 2), max_size=4),
        "distance": scalars, "angle": scalars, "temperature": scalars, "frame": scalars,
        "extra": scalars})
profiles = st.fixed_dictionaries({}, optional={
    "segments": st.lists(segment, max_size=4) | scalars, "name": scalars,
    "description": scalars, "gravity": scalars,
    "attitude": st.dictionaries(st.sampled_from(["roll", "pitch", "yaw", "tilt"]), scalars),
    "mount": st.dictionaries(st.sampled_from(["roll", "pitch", "yaw"]), scalars)}) | scalars


@fuzz
@given(profiles)
def test_fuzzed_profiles_load_or_fail_with_one_sentence(data):
    try:
        p = motion.from_dict(data, source="<fuzz>")
    except RigError as e:
        assert str(e).startswith("<fuzz>") and "\n" not in str(e)
    else:
        assert p.duration > 0 and math.isfinite(p.duration)


# --- sensor presets ----------------------------------------------------------------------------


def _typical() -> dict:
    with open(paths.IMU_PRESETS / "typical.toml", "rb") as f:
        return tomllib.load(f)


@pytest.mark.parametrize("change, named", [
    (lambda d: d.pop("accel"), "missing table [accel]"),
    (lambda d: d.update(draw="gaussian"), "`draw` = 'gaussian'"),
    (lambda d: d["accel"].update(noise_ug_rthz=-4), "`noise_ug_rthz` must be a number"),
    (lambda d: d["gyro"].update(bias_dps=[1, 2]), "`bias_dps` must be a list of three numbers"),
    (lambda d: d["gyro"].update(wobble=1), "unknown key 'wobble'"),
])
def test_bad_preset_file_is_one_sentence_naming_the_file(tmp_path, change, named):
    data = _typical()
    change(data)
    path = tmp_path / "chip.toml"
    path.write_text(_toml(data))
    proc = rig("run", "still", "--imu", str(path), "--no-calibrate", "--firmware", str(IDLE))
    assert proc.returncode == 2
    line = one_sentence(proc.stderr)
    assert str(path) in line and named in line


def _toml(data: dict) -> str:
    """Enough of a TOML writer for presets: top-level scalars, then one table per dict."""
    def value(v):
        return repr(v).replace("'", '"') if not isinstance(v, bool) else str(v).lower()
    out = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            out += [f"[{k}]"] + [f"{kk} = {value(vv)}" for kk, vv in v.items()]
    return "\n".join(out) + "\n"


preset_values = st.one_of(scalars, st.lists(st.floats(-100, 100), max_size=4),
                          st.floats(0, 10), st.floats(-1e3, 1e3))


@fuzz
@given(st.data())
def test_fuzzed_presets_load_or_fail_with_one_sentence(data):
    base = _typical()
    for _ in range(data.draw(st.integers(1, 4))):
        table = data.draw(st.sampled_from([None, "accel", "gyro", "clock"]))
        target = base[table] if isinstance(base.get(table), dict) else base
        key = data.draw(st.sampled_from(sorted(target) + ["bogus"]))
        if data.draw(st.booleans()):
            target.pop(key, None)
        else:
            target[key] = data.draw(preset_values)
    try:
        preset = imu.preset_from_dict(base, source="<fuzz>")
    except RigError as e:
        assert str(e).startswith("<fuzz>") and "\n" not in str(e)
    else:
        imu.Sensor(preset, seed=1)  # a preset that loads also draws a chip


# --- limits files -----------------------------------------------------------------------------


@pytest.mark.parametrize("text, named", [
    ("[noise\n", "is not valid TOML"),
    ("noise = 3\n", "section `noise` must be a table"),
    ('[noise]\naccel_density_ug_rthz_max = "low"\n', "`noise.accel_density_ug_rthz_max` must "
     "be a number"),
    ("[noise]\naccel_density_ug_rthz = 600\n", "`noise.accel_density_ug_rthz` must end in "
     "_min or _max"),
    ("[noise]\naccel_density_ug_rthz_max = nan\n", "`noise.accel_density_ug_rthz_max` must be "
     "a number"),
    ("[real_fixtures]\npause = 1.5\n", "`real_fixtures.pause` must be a table of sections"),
    ("[real_fixtures.pause.displacement]\nmove_error_pct = 1.5\n",
     "`real_fixtures.pause.displacement.move_error_pct` must end in _min or _max"),
])
def test_bad_limits_file_is_one_sentence_naming_it(tmp_path, text, named):
    path = tmp_path / "limits.toml"
    path.write_text(text)
    with pytest.raises(RigError) as err:
        load_limits(path)
    assert str(path) in str(err.value) and named in str(err.value)
    assert "\n" not in str(err.value)


def test_the_shipped_limits_load():
    assert load_limits()["samples"]["lost_max"] == 0


def test_a_missing_limits_file_is_named(tmp_path):
    with pytest.raises(RigError, match="limits file .*nope.toml does not exist"):
        load_limits(tmp_path / "nope.toml")


# --- parameter values: the firmware's verdict -------------------------------------------------


@pytest.mark.sim_only
@pytest.mark.parametrize("param, named", [
    ("ACC_FS=3", "--param ACC_FS=3: "),
    ("NOPE=1", "--param NOPE"),
    ("SMA_N=1e9", "--param SMA_N=1e+09: "),
])
def test_a_parameter_the_firmware_refuses_is_named(short_profile, param, named):
    if not FIRMWARE.is_file():
        pytest.skip("the firmware is not built")
    proc = rig("run", str(short_profile), "--no-calibrate", "--firmware", str(FIRMWARE),
               "--param", param)
    assert proc.returncode == 2, proc.stderr
    assert named in one_sentence(proc.stderr)


# --- the host link parser ----------------------------------------------------------------------


def _frames():
    """Real frames of the dialect, as the firmware would send them."""
    mod = dialect.module()
    mav = mod.MAVLink(None, 1, 1)
    msgs = [mod.MAVLink_heartbeat_message(18, 0, 0, 0, 4, 3),
            mod.MAVLink_statustext_message(2, b"MPU6050 fault: I2C NACK"),
            mod.MAVLink_rig_sample_message(7, [1, -2, 16384], [3, 4, 5], [0, 0, 16000],
                                           [0, 0, 0], [0, 0, 0], [1638, -3277, 15955], 900, 1200,
                                           16)]
    out = []
    for i in range(9):
        out.append(msgs[i % 3].pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
    return out


FRAMES = _frames()


@fuzz
@given(st.lists(st.one_of(st.sampled_from(FRAMES), st.binary(max_size=40),
                          st.tuples(st.sampled_from(FRAMES), st.integers(0, 300),
                                    st.integers(1, 255))), max_size=12),
       st.lists(st.integers(1, 64), min_size=1, max_size=8))
def test_fuzzed_link_bytes_never_raise_and_every_byte_is_accounted(parts, cuts):
    stream = bytearray()
    for p in parts:
        if isinstance(p, tuple):  # a frame with one byte damaged
            frame, at, xor = bytearray(p[0]), p[1] % len(p[0]), p[2]
            frame[at] ^= xor
            stream += frame
        else:
            stream += p
    whole = Parser()
    want = [m.get_msgbuf() for m in whole.feed(bytes(stream))]
    chunked, got, i, k = Parser(), [], 0, 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        got += [m.get_msgbuf() for m in chunked.feed(bytes(stream[i:i + n]))]
        i, k = i + n, k + 1
    assert got == want  # the result does not depend on how the bytes arrive
    stats = whole.stats
    assert stats.bytes_received == len(stream)
    assert stats.bytes_received == stats.bytes_discarded + sum(map(len, want)) + whole.pending
    assert all(bytes(m) in FRAMES for m in want)  # damaged frames are never accepted


# Any command line: an exit of 0, 1 or 2 with at most one sentence, never a traceback or a hang.
_values = st.one_of(
    st.sampled_from(["0", "-1", "1e99", "-1e99", "nan", "inf", "-inf", "1e-3", "0x10", "",
                     "500", "1000", "255", "2", "ACC_FS=8", "TLM_DIV=1e30", "RATE_HZ=250",
                     "nack@0.1", "NACK@1e-3-0.1", "drop-bytes@0:1", "still", "/dev/null",
                     "/nonexistent", "99999999999999999999"]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs", "Cc"]),
            max_size=12))
_options = st.lists(st.tuples(st.sampled_from(
    ["--seed", "--rate", "--filter", "--imu", "--param", "--fault", "--baud", "--rig",
     "--json", "--tlog"]), _values), max_size=3)


@settings(derandomize=True, database=None, deadline=None, max_examples=40,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(options=_options)
def test_any_run_command_line_ends_in_a_bounded_time_with_a_sentence(short_profile, options,
                                                                     tmp_path_factory):
    args = [a for pair in options for a in pair]
    proc = rig("run", str(short_profile), "--no-calibrate", "--firmware", str(IDLE), *args,
               timeout=60, cwd=tmp_path_factory.mktemp("cwd"))  # what it writes, it writes there
    assert proc.returncode in (0, 1, 2), proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    if proc.returncode == 2:
        one_sentence(proc.stderr)
