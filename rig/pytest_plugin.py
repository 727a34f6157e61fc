"""rig's pytest plugin: options, markers and fixtures for the HIL suite.

The same test body runs against the emulated Uno (default) or a real one (`--rig=serial:PORT`),
with the same stimulus and the same limits.
"""

import io
import json
import re
from pathlib import Path

import pytest
from rich.console import Console
from rich.table import Table

from rig import RigError, paths, report
from rig.cli import seed_option
from rig.limits import judge, load_limits
from rig.model import description as describe
from rig.procedures import foreign, foreign_bench, run
from rig.targets import open_target
from rig.targets.avrdude import flash


def pytest_addoption(parser):
    group = parser.getgroup("rig", "hardware-in-the-loop rig")
    group.addoption("--rig", default="sim", metavar="TARGET",
                    help="sim (emulated Uno, default), serial:PORT (a real Uno) or "
                    "labgrid:PLACE (a Uno on a labgrid farm; labgrid:TAG=VALUE,... any place "
                    "with those tags; coordinator LG_COORDINATOR)")
    group.addoption("--rig-wait", type=float, default=0.0, metavar="SECONDS",
                    help="labgrid: wait up to SECONDS for a place someone holds (default 0: "
                    "refuse at once, naming the holder)")
    group.addoption("--rig-baud", type=int, choices=(1_000_000, 115_200), default=1_000_000,
                    metavar="BAUD", help="baud rate of the Uno's serial link: 1000000 "
                    "(default) or 115200, the firmware's two")
    group.addoption("--rig-firmware", type=Path, default=None, metavar="PATH",
                    help="firmware ELF or Intel HEX (default build/firmware/ins.elf)")
    group.addoption("--rig-describe", type=Path, default=None, metavar="FILE.toml",
                    help="how to read that firmware (docs/any-firmware.md); the fixture "
                    "firmware_under_test runs it")
    group.addoption("--rig-flash", action="store_true",
                    help="flash the firmware onto the Uno with avrdude before the session")
    group.addoption("--rig-seed", type=seed_option, action="append", default=None, metavar="N",
                    help="seed(s) of the emulated unit and its noise (repeatable; default 1 2 3)")
    group.addoption("--rig-seeds", type=int, default=None, metavar="COUNT",
                    help="run the seed-parametrised tests on seeds 1..COUNT")
    group.addoption("--rig-rate", type=int, default=None, metavar="HZ",
                    help="sample rate of the accuracy tests (default: the fastest the target "
                    "takes, 1000 Hz, the firmware's, and 500 Hz for samples injected into a "
                    "board, --rig-mode inject)")
    group.addoption("--rig-imu", default="typical", metavar="PRESET",
                    help="sensor error preset of fixtures/imu (ideal, typical, worst)")
    group.addoption("--rig-mode", choices=("inject", "physical"), default="inject",
                    help="bench: inject the profile as raw counts, or a person moves the unit "
                    "on the fixtures, prompted on the terminal (compared at the fixtures' stops)")
    group.addoption("--rig-instrument", choices=("probes", "uart"), default=None,
                    help="how emulated runs read each sample's outputs: probes (default: from "
                    "the firmware's memory, the firmware as in service) or uart (its "
                    "RIG_SAMPLE records, one a sample); a board has only uart")
    group.addoption("--rig-report", type=Path, default=None, metavar="DIR",
                    help="write .tlog, metrics JSON and plots of every HIL test into DIR")


def pytest_configure(config):
    config.addinivalue_line("markers", "hil: runs against the selected rig (emulator by default)")
    config.addinivalue_line(
        "markers", "labgrid: starts a labgrid farm of emulated Unos on this host (coordinator, "
        "exporter, ser2net) and runs sessions on its places")
    config.addinivalue_line(
        "markers", "sim_only: needs emulator-only features (fault injection); skipped on a bench")
    config.addinivalue_line(
        "markers", "physical: a person performs the motion; runs only with --rig-mode physical")
    config.addinivalue_line(
        "markers", "real_fixtures: the real-fixture family (rig.fixture_family); `-m "
        "real_fixtures --rig-seeds 10` is its 10-seed run")
    if _on_bench(config) and config.getoption("numprocesses", None):
        raise pytest.UsageError("--rig=serial:PORT is one board, which one session at a time "
                                "talks to: run without -n (pytest-xdist)")
    if config.getoption("--rig-mode") == "physical" and not _on_bench(config):
        raise pytest.UsageError("--rig-mode physical needs --rig=serial:PORT: a person moves "
                                "a real Uno on the fixtures")


def _on_bench(config) -> bool:
    return config.getoption("--rig") != "sim"


def pytest_collection_modifyitems(config, items):
    bench = _on_bench(config)
    physical = config.getoption("--rig-mode") == "physical"
    for item in items:
        if item.get_closest_marker("sim_only") and bench:
            item.add_marker(pytest.mark.skip(reason="needs the emulator (sim_only)"))
        if item.get_closest_marker("physical") and not physical:
            item.add_marker(pytest.mark.skip(reason="a person performs it: --rig-mode physical"))


def seeds(config) -> list[int]:
    """The seeds a seed-parametrised test runs on."""
    if config.getoption("--rig-seeds"):
        return list(range(1, config.getoption("--rig-seeds") + 1))
    return config.getoption("--rig-seed") or [1, 2, 3]


FAMILY_SEEDS = [1, 2]
"""The real-fixture family's seeds in CI (tests/hil/test_real_fixtures.py: eight variations);
--rig-seeds 10 (or --rig-seed N) runs it on those instead."""


def family_seeds(config) -> list[int]:
    """The seeds the real-fixture family runs on."""
    if config.getoption("--rig-seeds") or config.getoption("--rig-seed"):
        return seeds(config)
    return FAMILY_SEEDS


def pytest_generate_tests(metafunc):
    if "seed" in metafunc.fixturenames:
        metafunc.parametrize("seed", seeds(metafunc.config), ids=lambda s: f"seed{s}")
    if "family_seed" in metafunc.fixturenames:
        metafunc.parametrize("family_seed", family_seeds(metafunc.config),
                             ids=lambda s: f"seed{s}")


@pytest.fixture(scope="session")
def limits() -> dict:
    """The pass/fail limits of fixtures/limits.toml."""
    return load_limits()


@pytest.fixture(scope="session")
def rig(request):
    """The target of this session, emulated or bench, behind one interface.

    Under pytest-xdist every worker gets its own emulator (ports are picked free)."""
    config = request.config
    spec = config.getoption("--rig")
    labgrid = spec.startswith("labgrid:")
    if config.getoption("--rig-flash"):
        if not _on_bench(config):
            raise pytest.UsageError("--rig-flash needs --rig=serial:PORT or labgrid:PLACE")
        if not labgrid:
            flash(spec.split(":", 1)[1])
    try:
        target = open_target(spec, baud=config.getoption("--rig-baud"),
                             firmware=config.getoption("--rig-firmware"),
                             mode=config.getoption("--rig-mode"),
                             **(dict(flash=config.getoption("--rig-flash"),
                                     wait_s=config.getoption("--rig-wait"),
                                     progress=_say(config)) if labgrid else {}))
    except RigError as err:
        # one sentence for the session, not the same error under every test that follows
        pytest.exit(f"--rig={spec}: {err}", returncode=pytest.ExitCode.USAGE_ERROR)
    with target:
        yield target


def _say(config):
    """A line on the terminal from a session fixture, past pytest's capture."""
    capture = config.pluginmanager.getplugin("capturemanager")
    writer = config.get_terminal_writer()

    def say(text: str) -> None:
        with capture.global_and_fixture_disabled():
            writer.line(f"rig: {text}")
    return say


@pytest.fixture
def within_limits(limits):
    """`within_limits(metrics, "angle", ...)`: every limit of those sections holds; the
    failure names each item outside its limit."""

    def check(metrics: dict, *sections: str) -> None:
        items = judge(metrics, {s: limits[s] for s in sections})
        judged = {i["item"].split(".")[0] for i in items}
        # a section asked for and not measured is no pass (a rail run with no displacement)
        assert judged == set(sections), \
            f"no metric of {sorted(set(sections) - judged)} was measured in this run"
        failed = [f"{i['item']} = {i['value']} (limit {i['bound']} {i['limit']})"
                  for i in items if not i["passed"]]
        assert not failed, "; ".join(failed)
    return check


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


@pytest.fixture
def run_profile(request, rig, record_property):
    """Run a profile on the rig: `run_profile("rail", seed=2, params={...})` -> RunResult; a
    run that ended with an error fails the test (unless it was given faults, whose errors the
    test judges). `instrument="uart"` for a test of the records
    themselves (default: --rig-instrument).

    Metrics go into the JUnit XML as properties; on failure, or always with --rig-report, the
    .tlog, the metrics JSON and plots are kept, named after the test."""
    config = request.config
    report_dir = config.getoption("--rig-report") or (paths.BUILD / "hil-failures")
    results = []

    def run_on_rig(profile, **kwargs):
        kwargs.setdefault("imu", config.getoption("--rig-imu"))
        # no rate asked for: the run's own, as `rig run` chooses it (the firmware's 1000 Hz, a
        # board's injection limit), so that `rig run` repeats the test's run: a RATE_HZ sent
        # anyway starts the profile a PARAM_SET later, on other noise and another warm-up
        kwargs.setdefault("rate_hz", config.getoption("--rig-rate"))
        kwargs.setdefault("instrument", config.getoption("--rig-instrument"))
        if (kwargs["rate_hz"] or 0) > rig.max_rate_hz:
            pytest.skip(f"{kwargs['rate_hz']} Hz: {rig.name} takes injected samples at up to "
                        f"{rig.max_rate_hz} Hz; --rig-mode physical runs the board's own sensor")
        tlog = report_dir / f"{_safe(request.node.name)}-{len(results)}.tlog"
        tlog.parent.mkdir(parents=True, exist_ok=True)
        result = run.run_profile(rig, run.RunOptions(profile=profile, tlog=tlog, **kwargs))
        results.append((tlog, result))
        for key, value in report.flatten(result.metrics).items():
            record_property(key, value)
        if result.error and not kwargs.get("faults"):  # a faulted run's error is the test's
            pytest.fail(f"the run did not complete: {result.error}", pytrace=False)
        return result

    yield run_on_rig
    failed = getattr(request.node, "rig_failed", False)
    for i, (tlog, result) in enumerate(results):
        name = f"{_safe(request.node.name)}-{i}"
        if failed or config.getoption("--rig-report"):
            (report_dir / f"{name}-metrics.json").write_text(
                json.dumps(result.metrics, indent=2) + "\n")
            if result.run is not None:
                report.plot_run(report_dir, name, result.run)
        else:
            tlog.unlink(missing_ok=True)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    rep = yield
    if rep.when == "call" and rep.failed:
        item.rig_failed = True
    return rep


_SUMMARY_COLUMNS = ("calibration.iterations", "latency.compute_cycles_p99", "latency.cpu_duty",
                    "displacement.error_pct", "displacement.move_error_pct",
                    "displacement.hold_drift_m",
                    "angle.tilt_err_peak_deg", "angle.tilt_err_steady_deg", "samples.lost")


def pytest_runtest_logreport(report):
    # Metrics travel as JUnit properties, which pytest-xdist carries back from its workers.
    if report.when == "call" and report.user_properties:
        props = dict(report.user_properties)
        if "profile" in props:
            _rows.append((report.nodeid.split("::")[-1], props))


_rows: list = []


def pytest_terminal_summary(terminalreporter, config):
    if not _rows:
        return
    terminalreporter.section("rig metrics")
    table = Table(box=None, pad_edge=False)
    for column in ["test", "profile"] + [c.split(".")[1] for c in _SUMMARY_COLUMNS]:
        table.add_column(column, no_wrap=True)
    for name, props in _rows:
        table.add_row(name, str(props["profile"]),
                      *[report.fmt(props.get(c)) for c in _SUMMARY_COLUMNS])
    console = Console(file=io.StringIO(), width=10_000, color_system=None)
    console.print(table)
    for line in console.file.getvalue().splitlines():
        terminalreporter.write_line(line.rstrip())


class FirmwareUnderTest:
    """A described firmware on the emulated Uno (rig.procedures.foreign), or on a board in
    physical mode (rig.procedures.foreign_bench: `port`, a person prompted on the terminal):
    run(profile) gives its metrics JSON, or fails the test with rig's one-sentence reason."""

    def __init__(self, firmware: Path | None, description: Path | None, seed: int, preset: str,
                 port: str | None = None):
        self.firmware, self.description = firmware, description
        self.seed, self.preset, self.port = seed, preset, port

    def run(self, profile: str) -> dict:
        try:
            desc = describe.load(self.description) if self.description else None
            if self.port is not None:
                metrics, error = foreign_bench.run(self.port, desc, profile,
                                                   firmware=self.firmware)
            else:
                metrics, error = foreign.run(self.firmware, desc, profile, seed=self.seed,
                                             preset=self.preset)
        except RigError as err:
            pytest.fail(str(err), pytrace=False)
        if error:
            pytest.fail(error, pytrace=False)
        return metrics


@pytest.fixture(scope="session")
def firmware_under_test(request) -> FirmwareUnderTest:
    """The firmware of --rig-firmware read as --rig-describe says, on the emulator; on a
    board (--rig=serial:PORT --rig-mode physical) the one it runs, read as --rig-describe
    says. Skips without them."""
    config = request.config
    firmware, description = config.getoption("--rig-firmware"), config.getoption("--rig-describe")
    seed, preset = (config.getoption("--rig-seed") or [1])[0], config.getoption("--rig-imu")
    if _on_bench(config):
        spec = config.getoption("--rig")
        if not spec.startswith("serial:") or config.getoption("--rig-mode") != "physical":
            pytest.skip("a described firmware runs on the emulator, or on a board in physical "
                        "mode (--rig=serial:PORT --rig-mode physical)")
        if description is None:
            pytest.skip("no --rig-describe given for the board's firmware")
        return FirmwareUnderTest(firmware, description, seed, preset, spec.split(":", 1)[1])
    if firmware is None:
        pytest.skip("no --rig-firmware given")
    return FirmwareUnderTest(firmware, description, seed, preset)
