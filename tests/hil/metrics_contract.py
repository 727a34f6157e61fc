"""The metrics JSON's contract (DESIGN.md, docs/usage.md): the keys every run has, null where
they do not apply."""

METRIC_KEYS = {
    "samples": {"sent", "received", "lost", "overruns"},
    "calibration": {"converged", "iterations", "still_s", "residual_accel_mg",
                    "residual_gyro_dps"},
    "latency": {"compute_cycles_p50", "compute_cycles_p99", "compute_cycles_max", "p99_us",
                "cpu_duty", "output_p50_us", "output_p99_us"},
    "displacement": {"truth_m", "estimate_m", "error_m", "error_pct", "hold_drift_m",
                     "move_error_pct", "compared"},
    "angle": {"tilt_err_still_deg", "tilt_err_peak_deg", "tilt_err_steady_deg"},
    "noise": {"accel_lsb_sigma", "gyro_lsb_sigma"},
    "sim": {"sim_s", "wall_s", "rtf"},
}
