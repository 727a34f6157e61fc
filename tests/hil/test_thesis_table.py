"""The thesis's filter comparison (its Table 3.3) on the same rail stimulus, beside ours.

The thesis reports 0.416 m (Kalman), 0.367 m (noise filter) and 0.025 m (SMA) of error on a
1.2 m push; its pipeline is kept as the `seed` configuration (PIPELINE=1)."""

SEED_PIPELINE = 1


def test_default_pipeline_beats_every_thesis_filter(run_profile, record_property):
    errors = {}
    for name in ("kalman", "noise", "sma"):
        metrics = run_profile("rail", seed=1, filter=name,
                              params={"PIPELINE": SEED_PIPELINE}).metrics
        errors[f"seed/{name}"] = metrics["displacement"]["error_m"]
    ours = run_profile("rail", seed=1).metrics["displacement"]["error_m"]
    for name, error in errors.items():
        record_property(f"table.{name}.error_m", error)
        assert error is not None, f"{name}: no displacement measured"
        assert ours < error, f"default pipeline {ours:.4f} m vs {name} {error:.4f} m"
