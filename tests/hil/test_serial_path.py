"""The bench code path (rig.bench.SerialTarget, as for /dev/ttyACM0) against the emulated Uno
exposed on a pty: handshake, hash check, raw-count injection, metrics."""

import threading

import numpy as np
import pytest

from rig import RigError, imu, paths, runner
from rig.bench import SerialTarget
from rig.sim import Harness

pytestmark = pytest.mark.sim_only


@pytest.fixture
def uno_on_a_pty():
    """The emulated Uno on a pty, paced at real time and fed a still stimulus meanwhile."""
    sensor = imu.Sensor("typical", 1)
    with Harness(paths.FIRMWARE_ELF, uart="pty", realtime=True,
                 accel_factory=sensor.chip.accel_factory_offsets) as harness:
        stop = threading.Event()

        def feed():
            for _, inputs in sensor.stream(runner.still_profile(600.0), chunk=100):
                if stop.is_set():
                    break
                harness.send_samples(inputs.stimulus())
            harness.end()

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        yield harness.url
        stop.set()


def test_serial_target_calibrates_and_runs_a_profile_by_injection(uno_on_a_pty):
    with SerialTarget(uno_on_a_pty) as target:
        assert target.boot.who_am_i == 0x68
        unit = runner.Unit(preset="typical", seed=1)
        plan = runner.calibration_plan()
        # one record in four: injection at 1 kHz over the link leaves the loop little room
        plan.messages.insert(0, (0, runner.param_set("TLM_DIV", 4)))
        cal = runner.calibration_metrics(target.execute(plan, unit),
                                         runner.BOOT_S + runner.CAL_S)
        assert cal["converged"], cal
        result = runner.run_profile(target, runner.RunOptions(
            runner.still_profile(2.0), params={"RATE_HZ": 500, "TLM_DIV": 1},
            calibrate=False))
    m = result.metrics
    assert m["rig"] == f"serial:{uno_on_a_pty}" and m["rate_hz"] == 500
    assert m["samples"]["received"] >= 0.95 * m["samples"]["sent"]
    # injected counts carry the host's sample index: the records align with the truth
    run = result.run
    assert np.all(np.diff(run.t) > 0)
    # calibrated by injection, flat and still reads flat
    assert m["angle"]["tilt_err_still_deg"] < 0.2


def test_serial_target_refuses_a_firmware_mismatch(uno_on_a_pty, tmp_path):
    other = tmp_path / "other.elf"
    other.with_suffix(".hash").write_text("0xdeadbeef\n")
    with pytest.raises(RigError, match="runs firmware .* this build is 0xdeadbeef.*--rig-flash"):
        SerialTarget(uno_on_a_pty, firmware=other)


def test_a_port_in_use_is_refused(uno_on_a_pty):
    with SerialTarget(uno_on_a_pty), pytest.raises(RigError, match=uno_on_a_pty):
        SerialTarget(uno_on_a_pty)
