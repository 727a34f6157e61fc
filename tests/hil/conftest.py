import fcntl
import subprocess

import pytest

from rig import paths


def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.parent.name == "hil":
            item.add_marker(pytest.mark.hil)


@pytest.fixture(scope="session")
def examples_built():
    """The example sketches built as `make examples` builds them (one make at a time):
    build/examples/NAME.elf and .hex."""
    out = paths.BUILD / "examples"
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = subprocess.run(["make", "-s", "-C", str(paths.ROOT), "examples"],
                           capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return out
