"""The trip regression's logged-auxiliary offset (coefficient 1, not estimated)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline.models.regression import FEATURES, fit_regression, predict_regression


def _features(speed_kmh, aux_kwh_per_100km, vehicle="v"):
    n = len(speed_kmh)
    frame = pl.DataFrame({
        "vehicle_id": [vehicle] * n, "trip_id": [f"t{i}" for i in range(n)],
        "mean_moving_speed_kmh": speed_kmh, "aux_kwh_per_100km": aux_kwh_per_100km,
    }).with_columns(
        (pl.col("mean_moving_speed_kmh") ** 2).alias("mean_moving_speed_kmh_sq"),
        pl.col("aux_kwh_per_100km").cast(pl.Float64),
    )
    # every other feature unlogged: the fit drops it
    return frame.with_columns(pl.lit(None, pl.Float64).alias(f) for f in FEATURES if f not in frame.columns)


def test_logged_aux_enters_one_to_one():
    """Consumption 8 + 0.1 v + aux [kWh/100 km] by construction: six trips leave one coefficient, spent on speed."""
    speed = np.array([30.0, 45.0, 50.0, 60.0, 80.0, 100.0])
    aux = np.array([6.0, 0.2, 2.8, 2.6, 1.6, 0.3])
    y = 8.0 + 0.1 * speed + aux
    fit = fit_regression(_features(speed, aux), y)
    assert fit.features == ("mean_moving_speed_kmh",)
    assert fit.coefficients["mean_moving_speed_kmh"][0] == pytest.approx(0.1)
    # a held-out trip with heavy heating: 8 + 4 + 5
    assert predict_regression(fit, _features([40.0], [5.0]))[0] == pytest.approx(17.0)


def test_trip_without_the_log_takes_its_vehicles_mean():
    speed = np.array([30.0, 45.0, 50.0, 60.0, 80.0, 100.0])
    aux = np.array([6.0, 0.2, 2.8, 2.6, 1.6, 0.3])
    fit = fit_regression(_features(speed, aux), 8.0 + 0.1 * speed + aux)
    assert predict_regression(fit, _features([40.0], [None]))[0] == pytest.approx(12.0 + aux.mean())
    assert predict_regression(fit, _features([40.0], [None], vehicle="other"))[0] == pytest.approx(12.0)


def test_trips_that_repeat_one_cycle_leave_the_vehicle_means():
    """Two vehicles each driving the same two logged cycles (a dyno programme): no feature takes
    three values, so none is kept. The fit stopped with numpy's "all the input array dimensions
    ... must match" (no columns gave no rows beside the dummies); each vehicle's mean stands."""
    speed = np.array([30.0, 60.0, 30.0, 60.0, 30.0, 60.0, 30.0, 60.0])
    frame = pl.concat([_features(speed[:4], [0.0] * 4, vehicle="a"), _features(speed[4:], [0.0] * 4, vehicle="b")])
    y = np.array([14.0, 15.0, 14.0, 15.0, 18.0, 19.0, 18.0, 19.0])
    fit = fit_regression(frame, y)
    assert fit.features == ()
    assert predict_regression(fit, frame) == pytest.approx([14.5] * 4 + [18.5] * 4)


def test_a_feature_the_others_span_is_dropped_not_left_undetermined():
    """Idle share logged as an exact linear function of speed (trips alike in two features): the
    OLS was rank-deficient and statsmodels printed a SingularMatrixWarning on every fit."""
    import warnings

    speed = np.array([30.0, 45.0, 50.0, 60.0, 80.0, 100.0, 35.0, 70.0, 90.0, 55.0, 65.0, 75.0, 40.0, 85.0, 95.0])
    frame = _features(speed, [0.0] * speed.size).with_columns(idle_share_pct=50.0 - 0.4 * pl.col("mean_moving_speed_kmh"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = fit_regression(frame, 8.0 + 0.1 * speed)
    assert "idle_share_pct" in fit.dropped and "idle_share_pct" not in fit.features
    assert fit.coefficients["mean_moving_speed_kmh"][0] == pytest.approx(0.1)
