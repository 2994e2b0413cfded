"""physics_residual's learned correction: its block features."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.models import residual as res


def _samples(n_trips: int, with_soc: list[bool], seed: int = 0) -> pl.DataFrame:
    rng = np.random.default_rng(seed)
    frames = []
    for k in range(n_trips):
        n = 600
        frames.append(pl.DataFrame({
            "vehicle_id": [f"v{k % 2}"] * n, "trip_id": [f"t{k}"] * n, "segment_id": np.zeros(n, np.int16),
            "elapsed_s": np.arange(n, dtype=float), "dt_s": np.ones(n),
            "speed_mps": rng.uniform(5, 25, n), "accel_mps2": rng.normal(0, 0.5, n), "grade_pct": rng.normal(0, 2, n),
            "ambient_temp_c": np.full(n, rng.uniform(-5, 25)), "soc_pct": rng.uniform(20, 90, n) if with_soc[k] else np.full(n, None, dtype=object),
            "aux_power_w": np.full(n, None, dtype=object), "road_surface": ["highway"] * n, "road_condition": ["dry"] * n, "drive_mode": ["comfort"] * n,
        }, schema_overrides={"soc_pct": pl.Float64, "aux_power_w": pl.Float64}))
    return pl.concat(frames)


def test_block_means_skip_missing_values_and_name_the_vehicle():
    """A trip without SOC has no SOC in its blocks (it used to read 0 %: polars' sum skips nulls
    and the mean divided by every sample's time); the vehicle is a feature."""
    s = _samples(4, [True, True, True, False])
    t = res.block_table(s, np.zeros(s.height))
    soc = t.features[:, t.feature_names.index("soc_pct")]
    no_soc = t.trip_key == "v1/t3"
    assert np.isnan(soc[no_soc]).all() and (soc[~no_soc] > 19).all()
    assert np.isnan(t.features[:, t.feature_names.index("aux_power_w")]).all()  # logged nowhere
    v1 = t.features[:, t.feature_names.index("vehicle_v1")]
    np.testing.assert_array_equal(v1, np.array([k.startswith("v1/") for k in t.trip_key], float))


def test_a_channel_no_trip_logs_does_not_stop_the_learner():
    """aux_power_w missing everywhere: an all-missing column, which scikit-learn cannot bin
    ("window shape cannot be larger than input array shape", a whole `evpipe fit` failed)."""
    s = _samples(12, [True] * 12, seed=1)
    t = res.block_table(s, np.zeros(s.height))
    y = 50.0 * t.features[:, t.feature_names.index("ambient_temp_c")]
    table = res.BlockTable(t.features, t.feature_names, y, t.duration_s, t.trip_key, t.sample_block)
    rows = np.arange(y.size)
    model = res.fit_correction(table, rows, seed=0)
    assert model is not None
    assert np.mean(np.abs(res.predict_correction(model, table, rows) - y)) < 0.1 * np.mean(np.abs(y))


def test_a_correction_learnt_from_two_trips_is_not_used():
    """With fewer than three trips none can be held out to check the correction, and it was used
    unchecked: a vehicle with two battery trips learnt each fold's correction from one trip, and
    its physics_residual MAPE went from the baseline's 0.3 % to 4.3 %. On six trips a residual
    that follows the temperature is learnt as before."""
    s = _samples(12, [True] * 12, seed=1)
    t = res.block_table(s, np.zeros(s.height))
    y = 50.0 * t.features[:, t.feature_names.index("ambient_temp_c")]
    table = res.BlockTable(t.features, t.feature_names, y, t.duration_s, t.trip_key, t.sample_block)
    two = np.flatnonzero(np.isin(t.trip_key, ["v0/t0", "v1/t1"]))
    assert res.fit_correction(table, two, seed=0) is None
    three = np.flatnonzero(np.isin(t.trip_key, ["v0/t0", "v1/t1", "v0/t2", "v1/t3", "v0/t4", "v1/t5"]))
    assert res.fit_correction(table, three, seed=0) is not None
