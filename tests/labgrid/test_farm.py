"""A board farm on labgrid, on this host and loopback only: a coordinator, an exporter whose
ser2net serves two emulated Unos (`rig sim serve --pty`) over RFC2217, places tagged with
their units; pytest sessions acquire them with `--rig=labgrid:PLACE` (or by tags), run the
bench suite and release them, however they end."""

import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest
from farm import Uno, farm, sessions

from rig import RigError, paths
from rig.targets.labgrid import Place, _Session

pytestmark = [pytest.mark.labgrid, pytest.mark.xdist_group("labgrid")]

# The bench suite's selection a session runs (tests/hil, as on a board: the plugin skips the
# emulator-only ones): the tilt table at 500 Hz injected, within the angle and sample limits.
# The whole of it (35 tests, ~20 min a board in real time) is beyond two parallel sessions on
# this 2-core machine.
BENCH = ["-m", "hil", "tests/hil/test_tilt.py::test_tilt_error[seed1-tilt]"]
SESSION_S = 900  # bound for a loaded machine, not a rate

UNOS = [Uno("uno-1", {"board": "r3", "whoami": "0x68", "unit": "sim1"}, seed=1),
        Uno("uno-2", {"board": "ch340", "whoami": "0x68", "unit": "sim2"}, seed=2)]
HOST = socket.gethostname()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    with farm(tmp_path_factory.mktemp("farm"), UNOS) as f:
        yield f


def places(lab) -> dict:
    """Each place's holder and reservation, as the coordinator has them now."""
    session = _Session.open(lab.address)
    try:
        session.sync()
        return {name: (p.acquired, p.reservation) for name, p in session.client.places.items()}
    finally:
        session.close()


def times(log: str, place: str) -> tuple[float, float]:
    found = re.search(rf"labgrid place {place} acquired in ([\d.]+) s; its port rfc2217://"
                      r"127\.0\.0\.1:\d+\S* open, the board booted, in ([\d.]+) s", log)
    assert found, log
    return float(found.group(1)), float(found.group(2))


def test_two_sessions_in_parallel_each_acquire_a_place_and_pass_the_bench_suite(lab):
    """alice asks for uno-1 by name, bob asks by tags and gets uno-2, the CH340 clone."""
    with sessions() as run:
        alice = run(lab, "alice", "alice", *BENCH, "--rig=labgrid:uno-1")
        bob = run(lab, "bob", "bob", *BENCH, "--rig=labgrid:board=ch340,whoami=0x68")
        for proc in (alice, bob):
            proc.wait(timeout=SESSION_S)
    for proc, place in ((alice, "uno-1"), (bob, "uno-2")):
        log = lab.log(proc.farm_name)
        assert proc.returncode == 0 and re.search(r"^1 passed", log, re.M), log
        acquire_s, open_s = times(log, place)
        print(f"{proc.farm_name}: {place} acquired in {acquire_s:.2f} s, its port open and the "
              f"board booted in {open_s:.2f} s")
        assert acquire_s < 30 and open_s < 10
    # in parallel: each place was acquired before either was released
    events = re.findall(r"^(uno-\d): place (acquired|released)", lab.log("coordinator"), re.M)
    assert [e for _, e in events[:2]] == ["acquired", "acquired"], events
    assert {p for p, _ in events[:2]} == {"uno-1", "uno-2"}
    assert places(lab) == {"uno-1": (None, None), "uno-2": (None, None)}


def test_rig_flash_flashes_the_place_through_the_exporters_device(lab):
    """avrdude speaks no RFC2217: it writes and verifies through the exporter's device, this
    host's, then the session opens the place's port and runs."""
    with sessions() as run:
        hana = run(lab, "hana", "hana", *BENCH, "--rig=labgrid:uno-1", "--rig-flash")
        hana.wait(timeout=SESSION_S)
    log = lab.log("hana")
    assert hana.returncode == 0 and re.search(r"^1 passed", log, re.M), log
    assert re.search(r"^rig: flashed \S+ onto /dev/pts/\d+: \d+ B written in [\d.]+ s, "
                     r"verified in [\d.]+ s$", log, re.M), log
    times(log, "uno-1")
    assert places(lab)["uno-1"] == (None, None)


def test_a_held_place_is_refused_naming_its_holder_or_waited_for_with_progress(
        lab, monkeypatch):
    monkeypatch.setenv("LG_COORDINATOR", lab.address)
    monkeypatch.setenv("LG_USERNAME", "carol")
    with sessions() as run:
        with Place("labgrid:uno-2") as held:
            assert held.name == "uno-2"
            # dave's session is refused in one sentence that names carol
            dave = run(lab, "dave", "dave", *BENCH, "--rig=labgrid:unit=sim2")
            dave.wait(timeout=SESSION_S)
            log = lab.log("dave")
            assert dave.returncode == pytest.ExitCode.USAGE_ERROR, log
            refusal = [line for line in log.splitlines() if "is held" in line]
            assert len(refusal) == 1 and (
                f"--rig=labgrid:unit=sim2: a place tagged unit=sim2 is held: uno-2 (by "
                f"{HOST}/carol); wait for it with --rig-wait SECONDS, or choose another place"
                in refusal[0]), log
            # erin's rig command waits, bounded, and says so while it waits
            erin = subprocess.run(
                [sys.executable, "-m", "rig", "run", "still", "--rig", "labgrid:uno-2",
                 "--rig-wait", "6"], capture_output=True, text=True, timeout=120,
                env=lab.env("erin"), cwd=paths.ROOT)
            assert erin.returncode == 2, erin.stderr
            assert f"rig: waiting for place uno-2, held: uno-2 (by {HOST}/carol) (5 of 6 s)" \
                in erin.stderr, erin.stderr
            assert re.search(rf"rig: place uno-2 is still held after [67] s of waiting: uno-2 "
                             rf"\(by {HOST}/carol\); try later, or choose another place$",
                             erin.stderr.strip()), erin.stderr
            # frank's session waits for it and runs once carol lets go
            frank = run(lab, "frank", "frank", *BENCH, "--rig=labgrid:uno-2", "--rig-wait",
                        "600")
            deadline = time.monotonic() + 120
            while "rig: waiting for place uno-2" not in lab.log("frank"):
                assert frank.poll() is None and time.monotonic() < deadline, lab.log("frank")
                time.sleep(0.2)
        frank.wait(timeout=SESSION_S)
    log = lab.log("frank")
    assert frank.returncode == 0 and re.search(r"^1 passed", log, re.M), log
    times(log, "uno-2")
    assert places(lab)["uno-2"] == (None, None)


FAILING_TEST = '''
def test_the_unit_is_a_clone_with_another_who_am_i(rig):
    assert rig.boot.who_am_i == 0x72
'''


@pytest.mark.parametrize("end", ["a failed test", "SIGINT", "SIGTERM"])
def test_a_place_is_released_when_its_session_fails_or_is_interrupted(lab, tmp_path, end):
    with sessions() as run:
        if end == "a failed test":
            (tmp_path / "test_failing.py").write_text(FAILING_TEST)
            # outside the repository rig's plugin comes from its entry point, as for a user
            proc = run(lab, "gina", "gina", str(tmp_path / "test_failing.py"),
                       "--rig=labgrid:uno-2")
        else:
            proc = run(lab, "gina", "gina", *BENCH, "--rig=labgrid:uno-2")
            deadline = time.monotonic() + 120
            while "labgrid place uno-2 acquired" not in lab.log("gina"):
                assert proc.poll() is None and time.monotonic() < deadline, lab.log("gina")
                time.sleep(0.2)
            assert places(lab)["uno-2"][0] == f"{HOST}/gina"
            os.kill(proc.pid, getattr(signal, end))
        proc.wait(timeout=120)
    log = lab.log("gina")
    if end == "a failed test":
        assert proc.returncode == pytest.ExitCode.TESTS_FAILED, log
        assert "assert 104 == 114" in log, log
    else:
        assert proc.returncode == pytest.ExitCode.INTERRUPTED, log
    assert places(lab)["uno-2"] == (None, None)


def test_no_coordinator_is_one_sentence(monkeypatch):
    with socket.socket() as unused:
        unused.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{unused.getsockname()[1]}"
    monkeypatch.setenv("LG_COORDINATOR", address)
    with pytest.raises(RigError) as refused:
        Place("labgrid:uno-1").__enter__()
    assert str(refused.value).startswith(f"no labgrid coordinator answers at {address} (")
    assert str(refused.value).endswith("start one with `labgrid-coordinator` or set "
                                       "LG_COORDINATOR=HOST:PORT")
