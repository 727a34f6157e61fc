"""The HIL suite's metrics in JUnit XML (`--junitxml`): a <property> of each testcase, and no
warning from pytest about them, even as an error (pyproject.toml sets the family)."""

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytestmark = [pytest.mark.hil, pytest.mark.sim_only]

ROOT = Path(__file__).resolve().parents[2]


def test_metrics_are_junit_properties_without_a_warning(tmp_path):
    xml = tmp_path / "junit.xml"
    test = "tests/hil/test_latency.py::test_cpu_duty_in_service_within_its_budget_at_1khz[still]"
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-W", "error",
                           f"--junitxml={xml}", test], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "warning" not in proc.stdout.lower(), proc.stdout
    (case,) = ET.parse(xml).getroot().iter("testcase")
    props = {p.get("name"): p.get("value") for p in case.iter("property")}
    assert props["profile"] == "still" and 0 < float(props["latency.cpu_duty"]) < 1
