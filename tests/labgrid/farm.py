"""A labgrid farm on this host, loopback only, for the tests: labgrid-coordinator, emulated
Unos on ptys (`rig sim serve --pty`), a labgrid-exporter whose ser2net serves them over
RFC2217, and places made with labgrid-client as a lab's admin makes them. Everything started
here is stopped when the farm's block ends, however it ends, and checked gone."""

import os
import re
import signal
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path

from rig import paths

START_S = 180  # bounds for a loaded machine (2 cores, other sessions), not rates
LABGRID_BIN = Path(sys.executable).parent


@dataclass
class Uno:
    place: str
    tags: dict
    seed: int = 1


class Farm:
    def __init__(self, root: Path, unos: list):
        self.root, self.unos = root, unos
        self.address = None
        self.procs: list[subprocess.Popen] = []

    def env(self, user: str) -> dict:
        """The environment of a labgrid user's session on this farm."""
        return {**os.environ, "LG_COORDINATOR": self.address, "LG_USERNAME": user}

    def start(self, name: str, cmd: list, **kwargs) -> subprocess.Popen:
        """A process of the farm, in a process group of its own (its children, ser2net the
        exporter's, go with it)."""
        log = (self.root / f"{name}.log").open("w")
        proc = subprocess.Popen(cmd, stdout=kwargs.pop("stdout", log), stderr=log,
                                start_new_session=True, text=True, **kwargs)
        proc.farm_name = name
        self.procs.append(proc)
        return proc

    def log(self, name: str) -> str:
        return (self.root / f"{name}.log").read_text()

    def client(self, *args: str) -> None:
        """labgrid-client, as the lab's admin runs it."""
        done = subprocess.run([str(LABGRID_BIN / "labgrid-client"), "-x", self.address, *args],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, f"labgrid-client {' '.join(args)}: {done.stderr}"

    def stop(self) -> list:
        """Stop every process group started here (SIGTERM, then SIGKILL); returns the names
        of those that had to be killed or left anything behind."""
        stubborn = []
        for proc in reversed(self.procs):
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                stubborn.append(proc.farm_name)
                proc.kill()
                proc.wait()
            deadline = time.monotonic() + 10
            while _group_alive(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.1)
            if _group_alive(proc.pid):
                stubborn.append(f"{proc.farm_name}'s children")
                os.killpg(proc.pid, signal.SIGKILL)
        return stubborn


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie left in the group counts as gone: nothing runs
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                stat = Path(f"/proc/{pid}/stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[2]) == pgid and fields[0] != "Z":
                return True
    return False


def _wait_for(what: str, condition, proc=None, log=None, timeout: float = START_S):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: exited {proc.returncode}: {log() if log else ''}")
        time.sleep(0.2)
    raise AssertionError(f"{what}: not within {timeout} s: {log() if log else ''}")


@contextmanager
def farm(root: Path, unos: list):
    """The farm running, its places made and their resources exported."""
    from rig.targets.labgrid import _Session
    f = Farm(root, unos)
    try:
        coordinator_dir = root / "coordinator"  # its places.yaml and resources.yaml
        coordinator_dir.mkdir()
        coordinator = f.start("coordinator", [str(LABGRID_BIN / "labgrid-coordinator"),
                                              "-l", "127.0.0.1:0"], cwd=coordinator_dir)
        listening = _wait_for("labgrid-coordinator", lambda: re.search(
            r"listening on 127\.0\.0\.1:(\d+)", f.log("coordinator")), coordinator,
            lambda: f.log("coordinator"))
        f.address = f"127.0.0.1:{listening.group(1)}"
        links = []
        for uno in unos:
            link = root / uno.place
            f.start(f"serve-{uno.place}", [sys.executable, "-m", "rig", "sim", "serve", "--pty",
                                          str(link), "--seed", str(uno.seed),
                                          "--flash", str(root / f"{uno.place}.flash")],
                    cwd=paths.ROOT)
            links.append(link)
        for uno, link in zip(unos, links, strict=True):
            _wait_for(f"rig sim serve for {uno.place}", lambda lk=link: lk.is_symlink(),
                      f.procs[-len(unos) + unos.index(uno)],
                      lambda u=uno: f.log(f"serve-{u.place}"))
        # the exporter's ser2net opens a device under /dev: the pty the link points to
        config = "".join(f"{u.place}:\n  RawSerialPort:\n    port: {os.path.realpath(lk)}\n"
                         f"    speed: 1000000\n" for u, lk in zip(unos, links, strict=True))
        (root / "exporter.yaml").write_text(config)
        f.start("exporter", [str(LABGRID_BIN / "labgrid-exporter"), "-c", f.address, "-n",
                             "farm", "--hostname", "127.0.0.1", str(root / "exporter.yaml")])
        for uno in unos:
            f.client("-p", uno.place, "create")
            f.client("-p", uno.place, "add-match", f"farm/{uno.place}/NetworkSerialPort")
            f.client("-p", uno.place, "set-tags", *(f"{k}={v}" for k, v in uno.tags.items()))
        session = _Session.open(f.address)
        try:
            _wait_for("the exporter's resources", lambda: all(
                session.sync() or session.client.resources.get("farm", {}).get(u.place)
                for u in unos), log=lambda: f.log("exporter"))
        finally:
            session.close()
        yield f
    finally:
        stubborn = f.stop()
    assert not stubborn, f"left running after SIGTERM: {stubborn}"


@contextmanager
def sessions():
    """pytest sessions (subprocesses) started with `run`, each ended by the block's end."""
    with ExitStack() as stack:
        def run(f: Farm, user: str, name: str, *args: str) -> subprocess.Popen:
            proc = f.start(name, [sys.executable, "-m", "pytest", "-p", "no:xdist", "-q", *args],
                           env=f.env(user), cwd=paths.ROOT)
            stack.callback(_end, proc)
            return proc
        yield run


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
