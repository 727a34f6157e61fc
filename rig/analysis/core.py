"""ctypes binding of the host build of the estimation core (build/host/libinscore.so).

The structures mirror firmware/core/ins.h, ins_cal.h, ins_noise.h and ins_att.h field for
field; `Core.check_layout()` proves the mirror's sizes against the C library (ins_init and
ins_cal_start clear exactly sizeof(struct) bytes), so a drifted mirror fails loudly.
Used by the core unit tests and by the bench.
"""

import ctypes as C
from functools import cache

import numpy as np

from rig import RigError
from rig.paths import CORE_LIB, built

PIPELINE_DEFAULT, PIPELINE_SEED = 0, 1
FILTER_NONE, FILTER_KALMAN, FILTER_NOISE, FILTER_SMA = 0, 1, 2, 3
FILTERS = {"none": FILTER_NONE, "kalman": FILTER_KALMAN, "noise": FILTER_NOISE, "sma": FILTER_SMA}
DRIFT_NONE, DRIFT_SLOWPASS, DRIFT_ZUPT = 0, 1, 2
CAL_MODE_DEFAULT, CAL_MODE_SEED = 0, 1
CAL_IDLE, CAL_RUNNING, CAL_CONVERGED, CAL_FAILED_MOVED, CAL_FAILED_NO_CONVERGENCE = range(5)
EV_RUNNING, EV_ITERATION_DONE, EV_CONVERGED, EV_FAILED_MOVED, EV_FAILED_NO_CONVERGENCE = range(5)
SMA_MAX = 16
ACC_ONE = 1 << 20  # internal accel unit: 1 g
Q30 = float(1 << 30)

f3 = C.c_float * 3
i16x3 = C.c_int16 * 3
i32x3 = C.c_int32 * 3


class Tilt(C.Structure):
    _fields_ = [("gy", C.c_int16), ("h", C.c_uint16)]


class Raw(C.Structure):
    _fields_ = [("acc", i16x3), ("gyro", i16x3), ("temp", C.c_int16)]


class CalResult(C.Structure):
    _fields_ = [("acc_offset", i16x3), ("gyro_offset", i16x3),
                ("acc_residual", f3), ("gyro_residual", f3),
                ("acc_matrix", C.c_float * 9), ("gyro_matrix", C.c_float * 9),
                ("acc_fs_g", C.c_uint8), ("gyro_fs_dps", C.c_uint16), ("clock_ppm", C.c_float)]


class CalStatus(C.Structure):
    _fields_ = [("state", C.c_uint8), ("mode", C.c_uint8), ("iteration", C.c_uint8),
                ("samples", C.c_uint16), ("acc_mean", f3), ("gyro_mean", f3),
                ("acc_offset", i16x3), ("gyro_offset", i16x3),
                ("acc_residual", f3), ("gyro_residual", f3), ("ready", C.c_uint8)]


class Cal(C.Structure):
    _fields_ = [("status", CalStatus), ("result", CalResult),
                ("acc_sum", i32x3), ("gyro_sum", i32x3),
                ("ref_acc", i16x3), ("ref_gyro", i16x3),
                ("mean1_a", f3), ("mean1_g", f3), ("shift_a", f3), ("shift_g", f3),
                ("n1", C.c_uint16), ("discard", C.c_uint16), ("count", C.c_uint16),
                ("n_avg", C.c_uint16), ("max_iter", C.c_uint8),
                ("move_acc", C.c_int16), ("move_gyro", C.c_int16)]


class CalSix(C.Structure):
    _fields_ = [("n", (C.c_float * 4) * 4), ("y", (C.c_float * 4) * 3), ("count", C.c_uint8)]


class CalTurn(C.Structure):
    _fields_ = [("sum", f3), ("gain", C.c_float * 9)]


class Config(C.Structure):
    _fields_ = [("pipeline", C.c_uint8), ("filter", C.c_uint8), ("sma_n", C.c_uint8),
                ("drift", C.c_uint8), ("acc_fs_g", C.c_uint8), ("gyro_fs_dps", C.c_uint16),
                ("rate_hz", C.c_uint16), ("kalman_q", C.c_float), ("kalman_r", C.c_float),
                ("noise_big", C.c_int16), ("noise_small", C.c_int16),
                ("noise_npl", C.c_float), ("att_q_angle", C.c_float),
                ("att_q_bias", C.c_float), ("att_r", C.c_float),
                ("still_acc_mg", C.c_float), ("still_gyro_dps", C.c_float),
                ("still_ms", C.c_uint16), ("slowpass_alpha", C.c_float),
                ("lead_us", C.c_uint16), ("cal", CalResult)]


class Output(C.Structure):
    _fields_ = [("acc_f", i16x3), ("vel", i16x3), ("pos", i32x3), ("still", C.c_uint8),
                ("acc", i32x3), ("grav", i32x3)]


class Noise(C.Structure):
    _fields_ = [("ring", (C.c_int16 * 3) * SMA_MAX), ("sum", i32x3), ("x", i32x3),
                ("p", C.c_float), ("q", C.c_float), ("r", C.c_float), ("gain", C.c_int16),
                ("big", C.c_int16), ("small", C.c_int16), ("npl", C.c_uint16),
                ("kind", C.c_uint8), ("n", C.c_uint8), ("idx", C.c_uint8),
                ("scale", C.c_uint8), ("gain_settled", C.c_uint8), ("started", C.c_uint8)]


class Att(C.Structure):
    _fields_ = [("g", i32x3), ("bias", i32x3), ("sum_m", i32x3), ("sum_w", i32x3),
                ("prev_m", i32x3), ("prev_w", i32x3), ("turn", i32x3),
                ("k0", C.c_int16),
                ("k1", C.c_int16), ("k1_shift", C.c_uint8), ("pshift", C.c_uint8),
                ("count", C.c_uint8), ("blk_still", C.c_uint8), ("prev_ok", C.c_uint8),
                ("blocks", C.c_uint8), ("block_n", C.c_uint8)]


class Axis(C.Structure):
    _fields_ = [("free_prev", C.c_int32), ("vsum", C.c_int32), ("vsum_prev", C.c_int32),
                ("psum", C.c_int32), ("move_vsum", C.c_int32), ("move_psum", C.c_int32),
                ("hold_p", C.c_int32), ("snap_v", C.c_int32), ("snap_p", C.c_int32),
                ("lp_free", C.c_int16), ("lp_rate", C.c_int16)]


class Fix(C.Structure):
    _fields_ = [("mat_a", C.c_int16 * 9), ("mat_w", C.c_int16 * 9), ("off_a", i32x3),
                ("off_w", i16x3), ("cross_a", i32x3), ("cross_w", i32x3), ("acc", i32x3),
                ("rate", i16x3),
                ("rate_free", i16x3), ("att", Att), ("ax", Axis * 3), ("n", C.c_uint32),
                ("move_start", C.c_uint32), ("snap_n", C.c_uint32),
                ("quiet_count", C.c_uint16), ("rate_quiet", C.c_uint16),
                ("recover_n", C.c_uint16),
                ("still_acc", C.c_int16),
                ("still_rate", C.c_int16), ("still_n", C.c_uint16), ("vel_mul", C.c_uint16),
                ("pos_mul", C.c_uint16),
                ("vel_shift", C.c_uint8), ("pos_shift", C.c_uint8),
                ("psum_shift16", C.c_uint8), ("acc_f_shift", C.c_uint8),
                ("acc_q", C.c_uint8), ("x_shift", C.c_uint8), ("row", C.c_uint8),
                ("lead_q8", C.c_int16), ("lp_shift", C.c_uint8), ("started", C.c_uint8)]


class Flt(C.Structure):
    _fields_ = [("acc", f3), ("kx", f3), ("kp", f3), ("angle", C.c_float * 2),
                ("bias", C.c_float * 2), ("p", ((C.c_float * 2) * 2) * 2),
                ("free_prev", f3), ("vel", f3), ("vel_prev", f3), ("pos", f3),
                ("slow_a", f3), ("slow_v", f3), ("in_prev_a", f3), ("in_prev_v", f3),
                ("grav", f3), ("dt", C.c_float)]


class PipelineState(C.Union):
    _fields_ = [("fx", Fix), ("fl", Flt)]


class State(C.Structure):
    _fields_ = [("cfg", Config), ("nf", Noise), ("acc_x", i32x3), ("u", PipelineState),
                ("vel", i16x3), ("pos", i32x3), ("still", C.c_uint8)]


def _sig(lib, name, res, *args):
    fn = getattr(lib, name)
    fn.restype = res
    fn.argtypes = list(args)


class Core:
    """The loaded library with typed functions."""

    def __init__(self, path=None):
        self.lib = C.CDLL(str(path or built(CORE_LIB)))
        lib, P = self.lib, C.POINTER
        _sig(lib, "ins_config_default", None, P(Config))
        _sig(lib, "ins_config_seed", None, P(Config))
        _sig(lib, "ins_init", None, P(State), P(Config))
        for name in ("ins_filter", "ins_fuse"):
            _sig(lib, name, None, P(State), P(Raw))
        _sig(lib, "ins_integrate", None, P(State))
        _sig(lib, "ins_update", C.c_bool, P(State))
        _sig(lib, "ins_zero_position", None, P(State))
        _sig(lib, "ins_output", None, P(State), P(Output))
        _sig(lib, "ins_tilt_pitch", C.c_float, P(C.c_int32), P(Tilt))
        _sig(lib, "ins_tilt_roll", C.c_float, P(Tilt))
        _sig(lib, "ins_cal_result_default", None, P(CalResult))
        _sig(lib, "ins_cal_sample_rate", C.c_float, P(CalResult), C.c_uint16)
        _sig(lib, "ins_cal_start", None, P(Cal), C.c_int, P(C.c_int16), P(C.c_int16),
             C.c_uint8, C.c_uint16)
        _sig(lib, "ins_cal_feed", C.c_int, P(Cal), P(Raw))
        _sig(lib, "ins_cal_six_init", None, P(CalSix))
        _sig(lib, "ins_cal_six_add", None, P(CalSix), P(C.c_float), P(C.c_float))
        _sig(lib, "ins_cal_six_solve", C.c_int, P(CalSix), P(CalResult))
        _sig(lib, "ins_cal_turn_init", None, P(CalTurn))
        _sig(lib, "ins_cal_turn_begin", None, P(CalTurn))
        _sig(lib, "ins_cal_turn_feed", None, P(CalTurn), P(Raw), P(CalResult))
        _sig(lib, "ins_cal_turn_end", C.c_int, P(CalTurn), C.c_uint8, C.c_float, C.c_uint16,
             P(CalResult))
        _sig(lib, "ins_isqrt32", C.c_uint16, C.c_uint32)
        _sig(lib, "ins_div_q15", C.c_uint16, C.c_uint16, C.c_uint16)
        _sig(lib, "ins_atan2", C.c_int16, C.c_int32, C.c_int32)
        _sig(lib, "ins_noise_init", None, P(Noise), C.c_uint8, C.c_uint8, C.c_float, C.c_float,
             C.c_int16, C.c_int16, C.c_float)
        _sig(lib, "ins_noise_step", None, P(Noise), P(C.c_int16), P(C.c_int32))
        _sig(lib, "ins_kalman1_gain", C.c_float, P(C.c_float), C.c_float, C.c_float)
        _sig(lib, "ins_att_gains", None, C.c_float, C.c_float, C.c_float, C.c_float,
             P(C.c_float), P(C.c_float))
        self.check_layout()

    def check_layout(self):
        """The mirror's sizes against C: the init functions clear exactly their struct."""
        for struct, init in ((State, self._init_probe), (Cal, self._cal_probe)):
            size = C.sizeof(struct)
            buf = (C.c_uint8 * (size + 64))(*([0xA5] * (size + 64)))
            init(buf)
            cleared = max(i for i in range(size + 64) if buf[i] != 0xA5) + 1
            if cleared != size:
                raise RigError(f"rig/analysis/core.py mirror of {struct.__name__} is {size} bytes, "
                               f"the C struct {cleared}: update the mirror")

    def _init_probe(self, buf):
        cfg = self.config()
        self.lib.ins_init(C.cast(buf, C.POINTER(State)), C.byref(cfg))

    def _cal_probe(self, buf):
        z = i16x3()
        self.lib.ins_cal_start(C.cast(buf, C.POINTER(Cal)), 0, z, z, 2, 250)

    def config(self, seed=False, **fields):
        cfg = Config()
        (self.lib.ins_config_seed if seed else self.lib.ins_config_default)(C.byref(cfg))
        for k, v in fields.items():
            if k == "filter" and isinstance(v, str):
                v = FILTERS[v]
            setattr(cfg, k, v)
        return cfg

    def pipeline(self, cfg):
        return Pipeline(self, cfg)

    # fast approximations
    def isqrt(self, x):
        return self.lib.ins_isqrt32(int(x))

    def div_q15(self, num, den):
        return self.lib.ins_div_q15(int(num), int(den))

    def atan2_bam(self, y, x):
        return self.lib.ins_atan2(int(y), int(x))

    def noise_filter(self, kind, x, sma_n=3, q=169.0, r=13.0, big=200, small=150, npl=0.01):
        """Run the counts-domain noise filter on (N, 3) counts; returns (out, scale)."""
        f = Noise()
        kind = FILTERS.get(kind, kind)
        self.lib.ins_noise_init(C.byref(f), kind, sma_n, q, r, big, small, npl)
        x = np.asarray(x, dtype=np.int16)
        out = np.empty(x.shape, dtype=np.int64)
        o = i32x3()
        for i, row in enumerate(x):
            self.lib.ins_noise_step(C.byref(f), i16x3(*row.tolist()), o)
            out[i] = list(o)
        return out, f.scale

    def kalman1_gains(self, q, r, n, p0=1.0):
        p = C.c_float(p0)
        return np.array([self.lib.ins_kalman1_gain(C.byref(p), q, r) for _ in range(n)])

    def att_gains(self, q_angle, q_bias, r, dt):
        k0, k1 = C.c_float(), C.c_float()
        self.lib.ins_att_gains(q_angle, q_bias, r, dt, C.byref(k0), C.byref(k1))
        return k0.value, k1.value


@cache
def shared() -> Core:
    """The host library, loaded and checked once per process."""
    return Core()


class Pipeline:
    """One ins_t: feed raw count arrays, get per-sample outputs as numpy arrays."""

    def __init__(self, core, cfg):
        self.core = core
        self.cfg = cfg
        self.state = State()
        core.lib.ins_init(C.byref(self.state), C.byref(cfg))

    def step(self, acc, gyro, temp=0):
        raw = Raw(i16x3(*acc), i16x3(*gyro), temp)
        lib = self.core.lib
        lib.ins_filter(C.byref(self.state), C.byref(raw))
        lib.ins_fuse(C.byref(self.state), C.byref(raw))
        lib.ins_integrate(C.byref(self.state))
        lib.ins_update(C.byref(self.state))

    def output(self):
        out = Output()
        self.core.lib.ins_output(C.byref(self.state), C.byref(out))
        return out

    def zero_position(self):
        self.core.lib.ins_zero_position(C.byref(self.state))

    def run(self, acc, gyro, every=1):
        """Process (N, 3) count arrays; return a dict of per-sample outputs (every n-th)."""
        acc = np.asarray(acc, dtype=np.int16)
        gyro = np.asarray(gyro, dtype=np.int16)
        n = len(acc)
        keep = range(0, n, every)
        fields = ("acc_f", "vel", "pos", "still", "acc", "grav")
        res = {k: [] for k in (*fields, "roll", "pitch")}
        lib, st = self.core.lib, C.byref(self.state)
        raw = Raw()
        out = Output()
        tilt = Tilt()
        for i in range(n):
            raw.acc[:] = acc[i].tolist()
            raw.gyro[:] = gyro[i].tolist()
            lib.ins_filter(st, C.byref(raw))
            lib.ins_fuse(st, C.byref(raw))
            lib.ins_integrate(st)
            lib.ins_update(st)
            if i % every == 0:
                lib.ins_output(st, C.byref(out))
                for k in fields:
                    v = getattr(out, k)
                    res[k].append(list(v) if hasattr(v, "__len__") else v)
                # the firmware's ATTITUDE angles, from the same vector
                res["pitch"].append(lib.ins_tilt_pitch(out.grav, C.byref(tilt)))
                res["roll"].append(lib.ins_tilt_roll(C.byref(tilt)))
        out_arr = {k: np.asarray(v) for k, v in res.items()}
        out_arr["index"] = np.asarray(keep)
        out_arr["vel_ms"] = out_arr["vel"] * 1e-4
        out_arr["pos_m"] = out_arr["pos"] * 1e-6
        out_arr["up"] = out_arr["grav"] / Q30
        return out_arr


class Calibration:
    """One ins_cal_t."""

    def __init__(self, core, mode, acc_offset, gyro_offset, acc_fs_g=2, gyro_fs_dps=250):
        self.core = core
        self.c = Cal()
        core.lib.ins_cal_start(C.byref(self.c), mode, i16x3(*acc_offset),
                               i16x3(*gyro_offset), acc_fs_g, gyro_fs_dps)

    def feed(self, acc, gyro):
        raw = Raw(i16x3(*[int(v) for v in acc]), i16x3(*[int(v) for v in gyro]), 0)
        return self.core.lib.ins_cal_feed(C.byref(self.c), C.byref(raw))

    @property
    def status(self):
        return self.c.status

    @property
    def result(self):
        return self.c.result

