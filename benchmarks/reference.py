"""The filters people would otherwise use, run on the raw counts our firmware saw.

Each takes accelerometer and gyroscope counts (N, 3), already converted by the caller to g and
°/s with the range sensitivities and the unit's calibration residuals, and returns the
estimated 'up' direction in sensor axes (what a still sensor's accelerometer reads) and the
earth-frame linear acceleration in m/s² (gravity removed; x, y horizontal, z up). Library
defaults throughout, except the sample rate, which each must know.
"""

import numpy as np

G0 = 9.80665


def fusion(acc_g: np.ndarray, gyro_dps: np.ndarray, rate_hz: float):
    """x-io Fusion AHRS (imufusion), default settings, no magnetometer."""
    import imufusion

    ahrs = imufusion.Ahrs()
    ahrs.set_sample_period(1.0 / rate_hz)
    n = len(acc_g)
    up, lin = np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        ahrs.update_no_magnetometer(gyro_dps[i], acc_g[i])
        up[i] = ahrs.get_gravity()
        lin[i] = ahrs.get_earth_acceleration()
    return up, lin * G0


def _ahrs_package(cls, acc_g, gyro_dps, rate_hz):
    """Madgwick or Mahony from the ahrs package; its quaternion rotates sensor to earth."""
    from ahrs import Quaternion

    acc = acc_g * G0
    f = cls(gyr=np.radians(gyro_dps), acc=acc, frequency=float(rate_hz))
    rot = np.array([Quaternion(q).to_DCM() for q in f.Q])  # sensor -> earth, (N, 3, 3)
    up = rot[:, 2, :]  # R^T z: earth's up in sensor axes
    lin = np.einsum("nij,nj->ni", rot, acc) - [0.0, 0.0, G0]
    return up, lin


def madgwick(acc_g, gyro_dps, rate_hz):
    """Madgwick (ahrs 0.4.0), default IMU gain 0.033."""
    from ahrs.filters import Madgwick
    return _ahrs_package(Madgwick, acc_g, gyro_dps, rate_hz)


def mahony(acc_g, gyro_dps, rate_hz):
    """Mahony (ahrs 0.4.0), default k_P 1, k_I 0.3."""
    from ahrs.filters import Mahony
    return _ahrs_package(Mahony, acc_g, gyro_dps, rate_hz)


FILTERS = {"x-io Fusion (imufusion)": fusion, "Madgwick (ahrs)": madgwick,
           "Mahony (ahrs)": mahony}


def trapezoid(acc: np.ndarray, rate_hz: float) -> np.ndarray:
    """Position from acceleration by two trapezoid steps per sample, from rest at the first
    sample, with no drift control (the reference filters have none)."""
    dt = 1.0 / rate_hz
    vel = np.concatenate([np.zeros((1, 3)), np.cumsum((acc[1:] + acc[:-1]) * dt / 2, axis=0)])
    return np.concatenate([np.zeros((1, 3)), np.cumsum((vel[1:] + vel[:-1]) * dt / 2, axis=0)])
