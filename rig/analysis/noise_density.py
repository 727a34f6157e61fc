"""Sensor noise over a still window: the raw counts' sigma per axis, and the noise density it
implies through the chip's DLPF (what `rig accept` judges against the datasheet)."""

import numpy as np

from rig.analysis.calibration import sensitivities
from rig.model.mpu6050 import INTERNAL_RATE_HZ, dlpf_coefficient


def dlpf_noise_bandwidth_hz(dlpf_cfg: int) -> float:
    """Equivalent noise bandwidth of the chip's DLPF model at the 1 kHz internal rate:
    white noise of density N leaves it with variance N² x this."""
    k = dlpf_coefficient(dlpf_cfg)
    h = np.zeros(4000)
    y1 = y2 = 0.0
    for i in range(h.size):  # impulse response of the two cascaded sections
        y1 += k * ((1.0 if i == 0 else 0.0) - y1)
        y2 += k * (y1 - y2)
        h[i] = y2
    return float(np.sum(h**2) * INTERNAL_RATE_HZ / 2)


def noise_metrics(samples: dict, sel: np.ndarray, params: dict) -> dict:
    """Noise per axis over the still window: raw-count sigma and the density it implies."""
    acc_lsb, gyro_lsb = sensitivities(params)
    bw = dlpf_noise_bandwidth_hz(int(params.get("DLPF_CFG", 1)))
    acc_sigma = np.std(samples["acc"][sel].astype(float), axis=0)
    gyro_sigma = np.std(samples["gyro"][sel].astype(float), axis=0)
    return {
        "accel_lsb_sigma": acc_sigma.tolist(),
        "gyro_lsb_sigma": gyro_sigma.tolist(),
        "accel_density_ug_rthz": (acc_sigma / acc_lsb * 1e6 / np.sqrt(bw)).tolist(),
        "gyro_density_mdps_rthz": (gyro_sigma / gyro_lsb * 1e3 / np.sqrt(bw)).tolist(),
    }
