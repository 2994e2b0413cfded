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


def _table_with_a_standing_trip(n_moving: int = 8, moving_blocks: int = 30, standing_blocks: int = 90, seed: int = 0) -> res.BlockTable:
    """Moving trips whose physics part is 400 W short everywhere (a correction learns it), and
    one standing-only trip on which the physics part is 400 W over: a learner that never saw a
    standstill carries the moving trips' +400 W to it, 800 W off instead of 400 W."""
    rng = np.random.default_rng(seed)
    speed, resid, keys = [], [], []
    for k in range(n_moving):
        speed.append(rng.uniform(5, 25, moving_blocks))
        resid.append(400.0 + rng.normal(0, 50, moving_blocks))
        keys += [f"v/t{k}"] * moving_blocks
    speed.append(np.zeros(standing_blocks))
    resid.append(-400.0 + rng.normal(0, 50, standing_blocks))
    keys += ["v/stand"] * standing_blocks
    x = np.concatenate(speed)[:, None]
    return res.BlockTable(x, ("speed_mps",), np.concatenate(resid), np.full(x.shape[0], res.BLOCK_S), np.array(keys), np.arange(x.shape[0]))


def test_the_correction_is_judged_on_every_training_trip_held_out():
    """The check that decides whether the correction is used holds every training trip out once
    (group k-fold by trip), not one random third. Here held-out moving trips gain 400 W, and the
    held-out standing trip loses 400 W over three times as long a time: with every trip held out
    the correction makes held-out energy worse (squared trip-energy error 17 -> 36 units of a
    moving trip's) and is not used, whatever the seed. One random third missed the standing trip
    for most seeds (the trial's case: a standing trip 0.0 % -> 11.5 % off, MAPE 0.35 -> 1.24 %)."""
    table = _table_with_a_standing_trip()
    rows = np.arange(table.duration_s.size)
    for seed in range(6):
        assert res.fit_correction(table, rows, seed=seed) is None, seed
    # and a correction that helps every trip is still used
    helpful = _table_with_a_standing_trip(standing_blocks=0)
    assert res.fit_correction(helpful, np.arange(helpful.duration_s.size), seed=0) is not None
