"""The bench code path (rig.targets.board.SerialTarget, as for /dev/ttyACM0) against the emulated
Uno exposed on a pty: handshake, hash check, raw-count injection, metrics."""

import socket
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from rig import RigError, analysis, paths
from rig.analysis import replay
from rig.mavlink import dialect
from rig.mavlink.messages import param_set
from rig.model import imu, mpu6050
from rig.procedures.run import RunOptions, run_profile
from rig.procedures.session import still_profile
from rig.sim import Harness
from rig.targets.base import samples_of
from rig.targets.board import SerialTarget

pytestmark = pytest.mark.sim_only
# at 1 kHz a RIG_INJECT a sample (~90 cycles a byte to receive and parse) overloads the loop
RATE_HZ = 250


@pytest.fixture
def uno_on_a_pty():
    """The emulated Uno on a pty, paced at real time and fed a still stimulus meanwhile."""
    sensor = imu.Sensor("typical", 1)
    with Harness(paths.FIRMWARE_ELF, uart="pty", realtime=True,
                 accel_factory=sensor.chip.accel_factory_offsets) as harness:
        stop = threading.Event()

        def feed():
            for _, inputs in sensor.stream(still_profile(600.0), chunk=100):
                if stop.is_set():
                    break
                harness.send_samples(inputs.stimulus())
            harness.end()

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        yield harness.url
        stop.set()


def test_serial_target_injects_a_profile_and_the_estimates_follow_the_counts(uno_on_a_pty):
    with SerialTarget(uno_on_a_pty) as target:
        assert target.boot.who_am_i == 0x68
        result = run_profile(target, RunOptions(
            "tilt", params={"RATE_HZ": RATE_HZ}, calibrate=False))
    m = result.metrics
    assert m["rig"] == f"serial:{uno_on_a_pty}" and m["rate_hz"] == RATE_HZ
    # every injected sample taken in order and recorded: at 250 Hz the host's index steps by
    # one chip sample (4 ms), not by four of the stimulus's milliseconds
    assert m["samples"]["overruns"] == 0 and m["samples"]["lost"] == 0
    assert m["samples"]["received"] >= m["samples"]["sent"] - 1
    run = result.run
    assert np.all(np.diff(run.t) > 0)  # injected samples carry the host's index
    # same counts in, same estimates out: the injected samples, from the first (the core
    # restarted on the switch to injection; the sensor's records before it are another
    # stream, as long as the switch took), through the host build give the firmware's
    # attitude (every record came: lost 0, above)
    rec = samples_of(result.capture)
    first = np.flatnonzero(rec["flags"] & dialect.module().RIG_SAMPLE_INJECTED)[0]
    rec = {k: v[first:] for k, v in rec.items()}
    out = replay.pipeline_outputs(SimpleNamespace(acc=rec["acc"], gyro=rec["gyro"]), None,
                                  seed=False, rate_hz=RATE_HZ)
    err = analysis.tilt_error_deg(rec["up"] / analysis.UP_ONE, out["up"])
    assert err.max() < 0.01, err.max()  # 0.0026 deg: the float core on two machines
    # and it followed the tilt as this uncalibrated chip measures it: the turn of the gravity
    # its accelerometer reads between the still ends, off by at most what its gyro's bias
    # (read at rest, uncorrected) integrates over the run
    turned = analysis.tilt_error_deg(run.up[-1], run.up[0])
    measured = analysis.tilt_error_deg(run.acc[-200:].mean(axis=0), run.acc[:200].mean(axis=0))
    bias_dps = np.linalg.norm(run.gyro[:200].mean(axis=0)) / mpu6050.GYRO_LSB_PER_DPS[0]
    assert abs(turned - measured) < bias_dps * run.t[-1] + 0.5, (turned, measured, bias_dps)


def test_serial_target_refuses_a_firmware_mismatch(uno_on_a_pty, tmp_path):
    other = tmp_path / "other.elf"
    other.with_suffix(".hash").write_text("0xdeadbeef\n")
    with pytest.raises(RigError, match="runs firmware .* this build is 0xdeadbeef.*--rig-flash"):
        SerialTarget(uno_on_a_pty, firmware=other)


def test_a_port_in_use_is_refused(uno_on_a_pty):
    with SerialTarget(uno_on_a_pty), pytest.raises(RigError, match=uno_on_a_pty):
        SerialTarget(uno_on_a_pty)


def test_live_reads_the_boards_sample_rate_for_its_time_axis(uno_on_a_pty):
    from rig import live
    from rig.mavlink.link import Link
    with Link(uno_on_a_pty) as link:
        link.send(param_set("RATE_HZ", 250))
        # bounds for a stalled emulator on a loaded machine, not rates
        link.wait_for("PARAM_VALUE", timeout=10.0, condition=lambda m: m.param_id == "RATE_HZ")
        traces = live.Traces(live.sample_rate(link))
        for msg in link.messages(timeout=10.0):
            if msg.get_type() == "RIG_SAMPLE":
                traces.add(msg)
                if len(traces.rows) == 100:
                    break
    t = traces.arrays()[:, 0]
    assert traces.rate_hz == 250
    assert len(t) == 100 and np.allclose(np.diff(t), 1 / 250)  # seconds, not thousandths


def test_a_board_runs_the_suites_profiles_injected_within_their_limits(within_limits):
    """The suite's bench path end to end, as on a Uno: an emulated board whose EEPROM holds the
    calibration of its own chip (unit 2's), injected with unit 1, one target for several runs.
    The injected unit is calibrated in the board's RAM first (nothing is stored);
    injected samples go at 500 Hz by default and are refused at 1 kHz; a run's parameters do
    not stay into the next (each starts from a reboot)."""
    from rig.model import motion
    from rig.serve import looping_uno
    short_still = motion.from_dict({"name": "short", "segments": [
        {"type": "still", "duration": 1.0}]}, source="<test>")
    with looping_uno("still", "typical", 2) as harness, \
            SerialTarget(harness.url) as target:
        with pytest.raises(RigError, match="takes injected samples at up to 500 Hz"):
            run_profile(target, RunOptions("rail", rate_hz=1000))
        few = run_profile(target, RunOptions(
            short_still, params={"TLM_DIV": 50}, calibrate=False))
        assert few.metrics["samples"]["received"] <= 12  # a record every 50th sample
        result = run_profile(target, RunOptions("rail", seed=1))
    m = result.metrics
    assert m["rate_hz"] == 500
    assert m["samples"]["received"] >= m["samples"]["sent"] - 1  # TLM_DIV back at 1
    within_limits(m, "displacement", "samples")
    cal = m["calibration"]
    assert cal["converged"] and cal["iterations"] <= 2
    assert 2 * 2.5 < cal["still_s"] < 2 * 3.0  # the emulator's samples, at half the rate
    assert max(map(abs, cal["residual_accel_mg"])) < 0.5


def test_injection_behind_a_usb_bridge_loses_nothing_and_sends_each_frame_at_once():
    """Behind the Uno's USB bridge the board's replies come up in bursts, at its 4 ms flush
    timer. On a socket (an emulated board served on TCP, a ser2net port) Nagle's algorithm then
    held the host's injected samples until the next burst acknowledged them, and they went two
    or three together: the board took ~250 of its 500 samples a second, ~430 with each frame
    sent at once (`python -m benchmarks throughput`). That pace is a wall-clock figure, the
    benchmark's: on a loaded machine it falls as low without Nagle (measured: a median of 258
    with four busy processes beside the test), so the test holds the cause instead, the link's
    socket sending each frame at once, and what must hold at any pace: every sample taken,
    every record received."""
    from usb_bridge import bridged

    from rig.model import motion
    from rig.serve import looping_uno
    still = motion.from_dict({"name": "still", "segments": [
        {"type": "still", "duration": 6.0}]}, source="<test>")
    with looping_uno("still", "typical", 2) as harness, \
            bridged(harness.url) as url, SerialTarget(url) as target:
        with socket.fromfd(target.link.port.fileno(), socket.AF_INET,
                           socket.SOCK_STREAM) as sock:
            assert sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
        result = run_profile(target, RunOptions(still, calibrate=False))
    samples = result.metrics["samples"]
    assert result.error is None
    assert samples["lost"] == 0 and samples["overruns"] == 0
    assert samples["received"] >= samples["sent"] - 1
