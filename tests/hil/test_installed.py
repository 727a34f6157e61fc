"""rig as a user has it: its wheel installed into a fresh virtual environment outside this
repository, a HIL test of their own firmware in their own folder run through the
firmware_under_test fixture. What rig builds (the emulator harness) goes to the per-user cache,
not into site-packages or the user's folder."""

import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

from rig import paths

USER_TEST = '''\
import pytest


@pytest.mark.hil
def test_tilt(firmware_under_test):
    m = firmware_under_test.run("tilt")
    assert m["angle"]["tilt_err_steady_deg"] < 0.5
    assert m["latency"]["output_p99_us"] < 10_000
'''


def test_a_wheel_in_a_fresh_venv_runs_a_users_hil_test(tmp_path, examples_built):
    dist, venv, user, cache = (tmp_path / d for d in ("dist", "venv", "user", "cache"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist),
                        str(paths.ROOT)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    wheel = next(dist.glob("rig-*.whl"))
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    where = "import site; print(site.getsitepackages()[0])"
    target = Path(subprocess.run([str(python), "-c", where], capture_output=True, text=True,
                                 check=True).stdout.strip())
    # rig's dependencies from this environment: a plain path entry, so that the editable rig
    # installed there (a .pth of its own, which a path entry does not run) stays out
    (target / "deps.pth").write_text(site.getsitepackages()[0] + "\n")
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                        "--no-deps", "--no-index", str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    before = sorted(p.relative_to(target) for p in target.rglob("*"))

    user.mkdir()
    (user / "test_app.py").write_text(USER_TEST)
    shutil.copy(examples_built / "mpu_angles.elf", user / "app.elf")
    shutil.copy(paths.ROOT / "examples" / "mpu_angles.toml", user / "app.toml")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "PYTEST"))}
    env["XDG_CACHE_HOME"] = str(cache)
    r = subprocess.run([str(python), "-m", "pytest", "-q", "-m", "hil", "-p", "no:cacheprovider",
                        "--rig-firmware", "app.elf", "--rig-describe", "app.toml"],
                       cwd=user, env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 passed" in r.stdout
    # the installed package ran, not this checkout, and built into the per-user cache only
    probe = subprocess.run([str(python), "-c", "import rig.paths as p; print(p.CHECKOUT, p.BUILD)"],
                           cwd=user, env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.split() == ["False", str(cache / "rig" / "0.1.0")]
    assert (cache / "rig" / "0.1.0" / "sim" / "rig-harness").is_file()
    after = sorted(p.relative_to(target) for p in target.rglob("*")
                   if "__pycache__" not in p.parts)
    assert after == [p for p in before if "__pycache__" not in p.parts]
    assert sorted(p.name for p in user.iterdir() if p.name != "__pycache__") == \
        ["app.elf", "app.toml", "test_app.py"]
