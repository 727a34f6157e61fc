"""numpy reference implementations and synthetic MPU6050 data for the estimation-core tests.

The synthetic sensor follows docs/interfaces.md's digital model closely enough for the core:
specific force and rate in sensor axes -> white noise at the datasheet densities -> the
two-section DLPF -> counts (scale, offsets) -> round and saturate. Truth is closed form.
"""

import numpy as np

G = 9.80665
ACC_NOISE = 400e-6 * G  # m/s^2/sqrt(Hz)
GYRO_NOISE = np.radians(0.005)  # rad/s/sqrt(Hz)


# --- reference filters -----------------------------------------------------------------

def sma(x, n):
    """Window mean, with the window pre-filled by the first sample (as the core starts)."""
    x = np.asarray(x, dtype=float)
    pad = np.concatenate([np.repeat(x[:1], n - 1, axis=0), x])
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), pad]), axis=0)
    return (c[n:] - c[:-n]) / n


def trapezoid(x, dt):
    """Eq. 3.9: y_n = y_{n-1} + dt/2 (x_{n-1} + x_n), y_0 = dt/2 x_0 (x_{-1} = 0)."""
    x = np.asarray(x, dtype=float)
    prev = np.concatenate([np.zeros((1,) + x.shape[1:]), x[:-1]])
    return np.cumsum(0.5 * dt * (prev + x), axis=0)


def kalman1_riccati(q, r):
    """Steady-state gain of the 1-D Kalman (A = H = 1): r K^2 + q K - q = 0."""
    return (-q + np.sqrt(q * q + 4 * r * q)) / (2 * r)


def kalman1(z, q, r, x0, p0=1.0):
    """The thesis's eq. 3.1-3.6 in float64."""
    x, p, out = float(x0), p0, []
    for v in z:
        p += q
        k = p / (p + r)
        x += k * (v - x)
        p *= 1 - k
        out.append(x)
    return np.array(out)


def tkj_gains(q_angle, q_bias, r, dt, n=200000):
    """Steady-state gains of the TKJ 2-state Kalman by iterating its covariance update."""
    p = np.zeros((2, 2))
    k = np.zeros(2)
    for _ in range(n):
        p00 = p[0, 0] + dt * (dt * p[1, 1] - p[0, 1] - p[1, 0] + q_angle)
        p01 = p[0, 1] - dt * p[1, 1]
        p11 = p[1, 1] + q_bias * dt
        s = p00 + r
        kn = np.array([p00 / s, p01 / s])
        p = np.array([[p00 - kn[0] * p00, p01 - kn[0] * p01],
                      [p01 - kn[1] * p00, p11 - kn[1] * p01]])
        if np.allclose(kn, k, rtol=1e-12, atol=0):
            break
        k = kn
    return k


def up_from_roll_pitch(roll, pitch):
    """ins.h's convention: g = (-sin(pitch) cos(roll), sin(roll), cos(pitch) cos(roll))."""
    cr = np.cos(roll)
    return np.stack([-np.sin(pitch) * cr, np.sin(roll), np.cos(pitch) * cr], axis=-1)


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


# --- motion truth ----------------------------------------------------------------------

def min_jerk(distance, duration, rate, still_before, still_after):
    """Position, velocity, acceleration of a min-jerk move with still phases around it."""
    n0, n1, n2 = (int(round(t * rate)) for t in (still_before, duration, still_after))
    t = np.arange(n0 + n1 + n2) / rate
    tau = np.clip((t - still_before) / duration, 0, 1)
    pos = distance * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    vel = distance / duration * (30 * tau**2 - 60 * tau**3 + 30 * tau**4)
    acc = distance / duration**2 * (60 * tau - 180 * tau**2 + 120 * tau**3)
    moving = (t >= still_before) & (t <= still_before + duration)
    return pos, vel * moving, acc * moving


def rotation(angle, duration, rate, still_before, still_after):
    """Angle and rate of a min-jerk rotation by `angle` rad."""
    p, v, _ = min_jerk(angle, duration, rate, still_before, still_after)
    return p, v


# --- sensor ----------------------------------------------------------------------------

def dlpf(x, bw_hz, rate=1000.0):
    """docs/interfaces.md: two cascaded first-order sections, state starts at the input."""
    k = 1 - np.exp(-2 * np.pi * 1.554 * bw_hz / rate)
    y1 = np.empty_like(x)
    y2 = np.empty_like(x)
    a = x[0].copy()
    b = x[0].copy()
    for i in range(len(x)):
        a += k * (x[i] - a)
        b += k * (a - b)
        y1[i] = a
        y2[i] = b
    return y2


def dlpf_noise(x, bw_hz, rate=1000.0):
    """The same two sections as a truncated impulse response (for long noise records: the
    start-up state does not matter there)."""
    k = 1 - np.exp(-2 * np.pi * 1.554 * bw_hz / rate)
    h = k * (1 - k) ** np.arange(int(np.ceil(np.log(1e-12) / np.log(1 - k))))
    h2 = np.convolve(h, h)
    return np.stack([np.convolve(x[:, i], h2)[:len(x)] for i in range(x.shape[1])], axis=1)


def counts(specific_force, rate_rad, rng, acc_lsb=16384, gyro_lsb=131.0, bw_hz=44,
           acc_bias=(0, 0, 0), gyro_bias=(0, 0, 0), acc_gain=None, gyro_gain=None,
           rate=1000.0, noise=True):
    """Raw counts (int16) from specific force (m/s^2) and rate (rad/s) in sensor axes.

    acc_bias in g, gyro_bias in deg/s, *_gain 3x3 sensor gain (measured = gain @ true)."""
    f = np.array(specific_force, dtype=float)
    w = np.array(rate_rad, dtype=float)
    if noise:
        f = f + rng.normal(0, ACC_NOISE * np.sqrt(rate / 2), f.shape)
        w = w + rng.normal(0, GYRO_NOISE * np.sqrt(rate / 2), w.shape)
    if acc_gain is not None:
        f = f @ np.asarray(acc_gain).T
    if gyro_gain is not None:
        w = w @ np.asarray(gyro_gain).T
    f = dlpf(f, bw_hz, rate)
    w = dlpf(w, bw_hz, rate)
    a = f / G * acc_lsb + np.asarray(acc_bias) * acc_lsb
    d = np.degrees(w) * gyro_lsb + np.asarray(gyro_bias) * gyro_lsb
    a = np.clip(np.floor(a + 0.5), -32768, 32767).astype(np.int16)
    d = np.clip(np.floor(d + 0.5), -32768, 32767).astype(np.int16)
    return a, d


def rail(rng, distance=1.2, duration=2.5, still=2.0, hold=4.0, axis=0, **kw):
    """The 1.2 m one-way rail push: level sensor, motion along `axis`."""
    pos, _, acc = min_jerk(distance, duration, 1000.0, still, hold)
    f = np.zeros((len(pos), 3))
    f[:, axis] = acc
    f[:, 2] += G
    a, d = counts(f, np.zeros_like(f), rng, **kw)
    return a, d, pos


def tilt(rng, angle=np.pi / 2, axis=1, duration=1.0, still=2.0, hold=3.0, **kw):
    """Rotation about sensor x (roll) or y (pitch) by `angle`, min-jerk."""
    th, w = rotation(angle, duration, 1000.0, still, hold)
    zero = np.zeros_like(th)
    if axis == 1:
        up = up_from_roll_pitch(zero, th)
    else:
        up = up_from_roll_pitch(th, zero)
    rates = np.zeros((len(th), 3))
    rates[:, axis] = w
    a, d = counts(up * G, rates, rng, **kw)
    return a, d, up
