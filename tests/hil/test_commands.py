"""The `rig` command end to end on the emulated Uno, its failure paths included."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from metrics_contract import METRIC_KEYS

from rig.limits import judge, load_limits
from rig.model import imu

pytestmark = pytest.mark.sim_only
DATA = Path(__file__).parent / "data"


def rig(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "rig", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_a_result_that_cannot_be_saved_is_shown_and_said():
    # /dev/full: the directory is writable, the write fails once the run is over
    proc = rig("run", "still", "--no-calibrate", "--json", "/dev/full")
    assert proc.returncode == 2
    assert "samples.received" in proc.stdout  # the result on the terminal, not lost
    assert "rig: the result above was not saved: [Errno 28]" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_accept_passes_a_typical_unit_and_writes_its_record(tmp_path):
    proc = rig("accept", "--seed", "4", "--json", str(tmp_path / "a.json"),
               "--report", str(tmp_path / "report"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads((tmp_path / "a.json").read_text())
    assert record["passed"] and all(i["passed"] for i in record["items"])
    names = {i["item"] for i in record["items"]}
    assert {"calibration.converged", "calibration.residual_accel_mg",
            "noise.accel_density_ug_rthz", "temperature.die_c"} <= names
    assert record["fw_hash"].startswith("0x") and len(record["offsets"]["acc_offset"]) == 3
    page = (tmp_path / "report" / "index.html").read_text()
    assert "PASS" in page and "calibration.residual_gyro_dps" in page


def test_accept_fails_a_noisy_unit_naming_the_noise_item():
    proc = rig("accept", "--imu", str(DATA / "noisy.toml"))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "noise.accel_density_ug_rthz" in proc.stdout.split("FAILS acceptance:")[1]


def test_accept_fails_a_unit_moved_during_calibration():
    proc = rig("accept", "--fixture", str(DATA / "bumped.toml"))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "calibration.converged" in proc.stdout.split("FAILS acceptance:")[1]


def test_accept_store_survives_a_power_cycle():
    proc = rig("accept", "--store", "--seed", "5")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "store.loaded" in proc.stdout and "store.residual_accel_mg" in proc.stdout


def test_accept_on_the_tilt_table_adds_the_scale_items(tmp_path):
    proc = rig("accept", "--fixture", "six-position", "--seed", "6", "--json",
               str(tmp_path / "a.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads((tmp_path / "a.json").read_text())
    names = {i["item"] for i in record["items"]}
    assert {"scale.fit_residual_mg", "scale.acc_scale_dev", "scale.gyro_cross",
            "scale.clock_dev_ppm", "scale.verify_accel_mg", "scale.verify_tilt_deg"} <= names
    assert len(record["scale"]["acc_matrix"]) == 9 and record["scale"]["gyro_axes"] == [0, 1, 2]
    # the chip clock seed 6 draws (the slowest of seeds 1-10), measured over the table to one
    # sample (20 ppm)
    drawn = imu.Sensor("typical", 6).chip.clock_ppm
    assert abs(drawn) > 4000 and record["scale"]["clock_ppm"] == pytest.approx(drawn, abs=25)


def test_accept_on_a_tilt_without_six_orientations_cannot_test():
    proc = rig("accept", "--fixture", "tilt")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "do not span 3-D" in proc.stderr


def test_run_writes_every_metric_of_the_contract(tmp_path):
    out = tmp_path / "tilt.json"
    tlog = tmp_path / "tilt.tlog"
    proc = rig("run", "tilt", "--seed", "3", "--json", str(out), "--tlog", str(tlog))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    metrics = json.loads(out.read_text())
    assert {"profile", "seed", "rig", "rate_hz", "filter"} <= set(metrics)
    assert metrics["filter"] == "default"
    for section, keys in METRIC_KEYS.items():
        assert keys <= set(metrics[section]), section
    assert metrics["displacement"]["error_m"] is None  # a tilt has no displacement
    assert metrics["angle"]["tilt_err_steady_deg"] is not None
    assert tlog.stat().st_size > 0
    assert "tilt_err_peak_deg" in proc.stdout  # the printed table


def test_run_still_at_8g_reports_the_thesis_noise():
    # The thesis measured a still raw accel standard deviation of "around 13" LSB at +-8 g.
    proc = rig("run", "still", "--param", "ACC_FS=8", "--param", "DLPF_CFG=3", "--json",
               "/dev/stdout", "--no-calibrate")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout[:proc.stdout.rindex("}") + 1])
    sigma = metrics["noise"]["accel_lsb_sigma"]
    assert all(10 < s < 16 for s in sigma), sigma


@pytest.mark.parametrize("args, named", [
    (["run", "still", "--rig", "serial:/dev/ttyNOPE"], "/dev/ttyNOPE"),
    (["run", str(DATA / "missing.toml")], "missing.toml"),
    (["run", "still", "--param", "NOPE=1"], "--param NOPE"),
    (["run", "still", "--param", "RATE_HZ=333"], "--param RATE_HZ=333: the firmware samples "
     "at 100, 200, 250, 500, 1000 Hz"),
    (["run", "still", "--param", "TLM_DIV=300"], "--param TLM_DIV=300: refused"),
    (["run", "still", "--param", "SMA_N=40"], "--param SMA_N=40: refused"),
    (["run", "still", "--rate", "1000", "--param", "RATE_HZ=500"], "disagree"),
    (["run", "still", "--imu", "nonexistent"], "nonexistent"),
])
def test_run_failure_paths_name_the_culprit(args, named):
    proc = rig(*args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert named in proc.stderr and "Traceback" not in proc.stderr


def test_bad_profile_file_is_named_with_its_segment(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[segments]]\ntype = "wobble"\nduration = 1.0\n')
    proc = rig("run", str(bad))
    assert proc.returncode == 2
    assert "bad.toml" in proc.stderr and "wobble" in proc.stderr


def test_judge_of_the_metrics_matches_the_limits_file():
    # the limits file parses and every section names a metrics block the runner writes, or one
    # only `rig accept` measures (temperature, scale); `real_fixtures` holds variations' own
    # tables of such sections (tests/hil/test_real_fixtures.py puts them in place)
    limits = load_limits()
    for section in limits:
        assert section in METRIC_KEYS or section in ("temperature", "scale", "real_fixtures"), \
            section
    for own in limits.get("real_fixtures", {}).values():
        assert set(own) <= set(METRIC_KEYS), own
    metric_limits = {k: v for k, v in limits.items() if k != "real_fixtures"}
    assert judge({}, metric_limits) == []


def test_live_plots_a_running_emulated_uno(tmp_path):
    png = tmp_path / "live.png"
    proc = rig("live", "--seconds", "2", "--save", str(png))
    assert proc.returncode == 0, proc.stderr
    n = int(proc.stdout.split("rig: ")[1].split()[0])
    assert n > 500 and png.stat().st_size > 10_000  # samples arrived and were drawn
