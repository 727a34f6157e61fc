"""Host simulations through the core: the 1.2 m rail push and the 90 deg tilt, with the
datasheet's noise and the 44 Hz DLPF, for units with datasheet-typical scale and cross-axis
errors that went through the calibration (six faces, two 90 deg turns) as on the line. The
seed pipeline (the thesis: no scale calibration) runs on the same stimulus; its figures are
printed, not asserted."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import ctypes as C  # noqa: E402

import core_reference as ref  # noqa: E402

from rig import analysis
from rig.analysis.core import CalResult, CalSix, CalTurn, Core, Raw, i16x3
from rig.model import motion

SEEDS = range(10)


@pytest.fixture(scope="module")
def core():
    return Core()


def raw_unit(rng):
    """A unit off the line, datasheet-typical (sigma = tolerance / 3): accel scale 1 %,
    cross-axis 0.67 %, gyro the same; biases as the registers leave them (+-3 mg, +-0.1
    deg/s: the level calibration then takes them to its residual)."""
    def gain():
        return np.eye(3) + np.diag(rng.normal(0, 0.01, 3)) + \
            rng.normal(0, 0.0067, (3, 3)) * (1 - np.eye(3))
    return dict(acc_gain=gain(), gyro_gain=gain(), acc_bias=rng.normal(0, 3e-3, 3),
                gyro_bias=rng.normal(0, 0.1, 3))


def calibrate(core, rng, unit):
    """The production calibration, through the core: six static faces on the tilt fixture
    (2 s each: means of noisy, DLPF'd counts) for the accel, a 90 deg turn about x and one
    about y for the gyro. Returns the ins_cal_result_t for the config."""
    res = CalResult()
    core.lib.ins_cal_result_default(C.byref(res))
    six = CalSix()
    core.lib.ins_cal_six_init(C.byref(six))
    for up in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]):
        up = np.array(up, dtype=float)
        f = np.tile(up * ref.G, (2000, 1))
        a, d = ref.counts(f, np.zeros_like(f), rng, **unit)
        core.lib.ins_cal_six_add(C.byref(six), (C.c_float * 3)(*a[200:].mean(0)),
                                 (C.c_float * 3)(*up))
    assert core.lib.ins_cal_six_solve(C.byref(six), C.byref(res)) == 0
    # gyro residual from the still samples of the level face, then the turns
    f = np.tile([0, 0, ref.G], (2000, 1))
    _, d = ref.counts(f, np.zeros_like(f), rng, **unit)
    res.gyro_residual[:] = (-d[200:].mean(0)).tolist()
    turn = CalTurn()
    core.lib.ins_cal_turn_init(C.byref(turn))
    for axis in (0, 1):
        core.lib.ins_cal_turn_begin(C.byref(turn))
        th, w = ref.rotation(np.pi / 2, 1.0, 1000.0, 0.2, 0.2)
        rates = np.zeros((len(w), 3))
        rates[:, axis] = w
        up = np.tile([0, 0, 1.0], (len(w), 1))  # the accel does not matter here
        _, d = ref.counts(up * ref.G, rates, rng, **unit)
        for row in d:
            core.lib.ins_cal_turn_feed(C.byref(turn), C.byref(Raw(i16x3(0, 0, 0),
                                       i16x3(*row.tolist()), 0)), C.byref(res))
        assert core.lib.ins_cal_turn_end(C.byref(turn), axis, np.pi / 2, 1000,
                                         C.byref(res)) == 0
    return res


def calibrated_config(core, rng, unit, seed_pipeline=False):
    cfg = core.config(seed=seed_pipeline)
    if not seed_pipeline:   # the thesis's procedure has no scale calibration
        cfg.cal = calibrate(core, rng, unit)
    return cfg


def rail_figures(core, seed, seed_pipeline=False):
    rng = np.random.default_rng(1000 + seed)
    unit = raw_unit(rng)
    cfg = calibrated_config(core, rng, unit, seed_pipeline)
    a, d, truth = ref.rail(rng, **unit)
    r = core.pipeline(cfg).run(a, d)
    x = r["pos_m"][:, 0]
    stop = int(4.5 * 1000)            # 2 s still + 2.5 s move
    settle = stop + 500               # the stillness detector needs 0.25 s
    err_pct = (x[settle] - truth[-1]) / truth[-1] * 100
    drift_m = np.abs(x[settle:] - x[settle]).max()
    return err_pct, drift_m


def test_rail_push_default_pipeline(core, capsys):
    figs = np.array([rail_figures(core, s) for s in SEEDS])
    seed_figs = np.array([rail_figures(core, s, True) for s in SEEDS])
    with capsys.disabled():
        print(f"\nrail 1.2 m, 10 seeds: default error % {np.round(figs[:, 0], 3).tolist()} "
              f"max |err| {np.abs(figs[:, 0]).max():.3f} %, hold drift max "
              f"{figs[:, 1].max() * 1e3:.2f} mm; seed pipeline error % "
              f"{np.round(seed_figs[:, 0], 1).tolist()}, drift max {seed_figs[:, 1].max():.3f} m")
    assert np.all(np.abs(figs[:, 0]) < 1.0)
    assert np.all(figs[:, 1] < 5e-3)
    # and beats the thesis's pipeline on every unit, error and drift
    assert np.all(np.abs(figs[:, 0]) < np.abs(seed_figs[:, 0]))
    assert np.all(figs[:, 1] < seed_figs[:, 1])


def test_zupt_holds_position_over_a_long_still_hold(core):
    """After the move, 20 s still with a 0.5 mg residual bias: position does not move."""
    rng = np.random.default_rng(77)
    a, d, truth = ref.rail(rng, hold=20.0, acc_bias=(0.5e-3, -0.5e-3, 0.5e-3),
                           gyro_bias=(0.02, -0.02, 0.02))
    r = core.pipeline(core.config()).run(a, d, every=10)
    x = r["pos_m"][:, 0]
    settle = int(5.0 * 100)
    assert np.abs(x[settle:] - x[settle]).max() < 5e-3
    assert r["still"][settle:].mean() > 0.99
    # without the zero-velocity update the same bias runs away (this test can fail)
    r0 = core.pipeline(core.config(drift=0)).run(a, d, every=10)
    assert np.abs(r0["pos_m"][-1, 0] - r0["pos_m"][settle, 0]) > 0.05


def tilt_figures(core, seed, axis, seed_pipeline=False):
    rng = np.random.default_rng(2000 + seed)
    unit = raw_unit(rng)
    cfg = calibrated_config(core, rng, unit, seed_pipeline)
    a, d, up = ref.tilt(rng, axis=axis, still=3.0, hold=5.0, **unit)
    r = core.pipeline(cfg).run(a, d)
    est = r["up"]
    err = ref.angle_deg(est, up)
    rot = slice(3000, 4000)
    steady = slice(5000, 9000)        # the hold, after 1 s (as rig.analysis measures)
    return err[rot].max(), err[steady].mean()


@pytest.mark.parametrize("axis,name", [(1, "pitch"), (0, "roll")])
def test_tilt_90_degrees(core, axis, name, capsys):
    figs = np.array([tilt_figures(core, s, axis) for s in SEEDS])
    seed_figs = np.array([tilt_figures(core, s, axis, True) for s in SEEDS])
    with capsys.disabled():
        print(f"\ntilt 90 {name}, 10 seeds: default peak max {figs[:, 0].max():.3f} deg, "
              f"steady max {figs[:, 1].max():.4f} deg; seed pipeline peak max "
              f"{seed_figs[:, 0].max():.3f}, steady max {seed_figs[:, 1].max():.3f} deg")
    assert np.all(figs[:, 0] < 0.5)
    assert np.all(figs[:, 1] < 0.05)
    assert np.all(figs < seed_figs)  # peak and steady, on every unit


def tilted_mount_push(core, seed, mount_deg):
    """A level rail push along the fixture's x of 1.2 m, the sensor mounted `mount_deg` (roll,
    pitch, yaw) off: its move in the level frame of docs/profiles.md ("Frames") against the
    truth there, as a vector (error in % of the distance)."""
    rng = np.random.default_rng(3000 + seed)
    q = motion.quat_from_euler(*np.radians(mount_deg))  # sensor -> fixture (= navigation)
    pos, _, acc = ref.min_jerk(1.2, 2.5, 1000.0, 2.0, 4.0)
    f_nav = np.zeros((len(pos), 3))
    f_nav[:, 0] = acc
    f_nav[:, 2] = ref.G
    to_sensor = motion.quat_conjugate(q)
    a, d = ref.counts(motion.quat_rotate(to_sensor, f_nav), np.zeros_like(f_nav), rng)
    r = core.pipeline(core.config()).run(a, d)
    up = motion.quat_rotate(to_sensor, np.array([0.0, 0.0, 1.0]))
    truth = analysis.level_from_sensor(up) @ motion.quat_rotate(to_sensor, [1.2, 0.0, 0.0])
    settle = int(5.0 * 1000)             # 2 s still, 2.5 s move, 0.5 s to the ZUPT and after
    return np.linalg.norm(r["pos_m"][settle] - truth) / 1.2 * 100


@pytest.mark.parametrize("mount_deg", [(3.0, -3.0, 0.0), (-5.0, 5.0, 4.0), (0.0, 0.0, 0.0)],
                         ids=lambda m: "mount" + "_".join(f"{v:g}" for v in m))
def test_rail_push_is_in_the_level_frame_on_any_mount(core, mount_deg):
    """Mounted 3° off about x and y the position kept in sensor axes was 5 % off in direction
    (the length right): the core now levels each move at its zero-velocity update. Ideal unit
    (no scale or bias errors): what is left is the accelerometer's white noise, ~0.5 % at
    most on these seeds level or not (docs: N T^1.5 / sqrt(3) ~ 6 mm)."""
    errs = [tilted_mount_push(core, s, mount_deg) for s in range(3)]
    assert max(errs) < 1.0, errs
