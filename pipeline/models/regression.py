"""Trip-level statistical energy model: multiple linear regression of consumption.

Seed 001 sec. 1 surveys energy models built as multiple linear regressions
of consumption on trip features (speed, acceleration, road, weather). This is
one such model, kept deliberately readable: ordinary least squares
(statsmodels) of trip consumption [kWh/100 km] on

- ``mean_moving_speed_kmh`` and its square (aero grows with speed, urban
  stop-and-go costs at low speed),
- ``pke_mps2`` (positive kinetic energy: how much the driver accelerates),
- ``net_climb_m_per_km`` and ``total_climb_m_per_km`` (net and total
  elevation change per km),
- ``mean_ambient_temp_c`` and its square (heating in the cold, cooling in
  the heat: the U shape),
- ``idle_share_pct`` and the rough-surface share (rural coarse + cobblestone),
- one intercept per vehicle (fixed effects): a van and a hatchback differ
  far more than any trip feature can say,

with heteroscedasticity-robust HC3 standard errors. Where a logger measures
the auxiliary (HVAC) power, its energy per distance (``OFFSET``) reaches the
battery one to one: it is an offset with coefficient 1, taken off the target
before the fit and added back to the prediction, rather than a coefficient
that a small fleet (BMW i3: 6 training trips, 1 coefficient) cannot afford. A feature with no
variation in the training trips is dropped (and listed), so a fleet driven
only in summer does not get a temperature coefficient it cannot know.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import polars as pl
import statsmodels.api as sm

# In order of priority: with few trips, only the first (n - 2) / 3 are used.
FEATURES = (
    "mean_moving_speed_kmh",
    "net_climb_m_per_km",
    "mean_ambient_temp_c",
    "pke_mps2",
    "mean_ambient_temp_c_sq",
    "mean_moving_speed_kmh_sq",
    "total_climb_m_per_km",
    "idle_share_pct",
    "rough_surface_share_pct",
)
TARGET = "kwh_per_100km"
OFFSET = "aux_kwh_per_100km"


def trip_features(trips: pl.DataFrame) -> pl.DataFrame:
    """The regression's features from rows of table ``trips`` (keys kept)."""
    km = pl.col("distance_km").clip(lower_bound=0.1)
    return trips.select(
        "vehicle_id",
        "trip_id",
        # Logged auxiliary (HVAC) energy per distance: it reaches the battery one to one, and
        # it is a logged input, not the battery measurement (BMW i3: 0.3-6.5 kWh/100 km).
        (pl.col("aux_power_mean_w") * pl.col("duration_s") / 3.6e6 / km * 100.0).alias("aux_kwh_per_100km"),
        pl.col("mean_moving_speed_kmh"),
        (pl.col("mean_moving_speed_kmh") ** 2).alias("mean_moving_speed_kmh_sq"),
        pl.col("pke_mps2"),
        (pl.col("net_elevation_m") / km).alias("net_climb_m_per_km"),
        ((pl.col("elevation_gain_m") + pl.col("elevation_loss_m")) / km).alias("total_climb_m_per_km"),
        pl.col("mean_ambient_temp_c"),
        ((pl.col("mean_ambient_temp_c") - 18.0) ** 2).alias("mean_ambient_temp_c_sq"),
        pl.col("idle_share_pct"),
        (pl.col("share_rural_coarse_pct").fill_null(0.0) + pl.col("share_cobblestone_pct").fill_null(0.0)).alias("rough_surface_share_pct"),
    )


@dataclass(frozen=True)
class RegressionFit:
    features: tuple[str, ...]
    dropped: tuple[str, ...]
    coefficients: dict  # name -> (estimate, stderr, ci_low, ci_high, p_value)
    fill_values: dict  # name -> training mean, for rows with a missing feature
    vehicles: tuple[str, ...]  # fixed effects: the first is the intercept's
    n_trips: int
    r_squared: float
    result: object  # statsmodels results, for prediction
    offset_fill: dict = field(default_factory=dict)  # vehicle -> mean logged aux offset [kWh/100 km] of its training trips


def _matrix(features: pl.DataFrame, names, fill, vehicles: tuple[str, ...] = ()):
    # (with no feature left, a frame of no columns has no rows: the vehicle dummies stand alone)
    x = features.select([pl.col(n).fill_null(fill[n]).fill_nan(fill[n]) for n in names]).to_numpy() if names else np.zeros((features.height, 0))
    # Vehicle fixed effects: one dummy per vehicle but the first (the intercept's).
    dummies = [(features["vehicle_id"] == v).cast(pl.Float64).to_numpy()[:, None] for v in vehicles[1:]]
    x = np.hstack([x, *dummies]) if dummies else x
    return sm.add_constant(x, has_constant="add")


def _offset(features: pl.DataFrame, fill: dict[str, float]) -> np.ndarray:
    """Logged auxiliary energy per distance [kWh/100 km] per row.

    A trip without the log takes its vehicle's training mean (``fill``; 0 for
    a vehicle that never logs it): the synthetic loggers, for one, record the
    HVAC power only on trips with battery data.
    """
    if OFFSET not in features.columns:
        return np.zeros(features.height)
    vehicle_mean = features["vehicle_id"].replace_strict(fill, default=0.0, return_dtype=pl.Float64)
    return features[OFFSET].fill_nan(None).fill_null(vehicle_mean).to_numpy()


def _offset_fill(features: pl.DataFrame) -> dict[str, float]:
    if OFFSET not in features.columns:
        return {}
    means = features.group_by("vehicle_id").agg(pl.col(OFFSET).fill_nan(None).mean())
    return {v: float(m) for v, m in means.iter_rows() if m is not None}


def fit_regression(features: pl.DataFrame, target: np.ndarray) -> RegressionFit:
    """OLS with HC3 errors on trips with a measured consumption (net of the logged auxiliary offset)."""
    usable = []
    dropped = []
    fill = {}
    n = features.height
    vehicles = tuple(sorted(set(features["vehicle_id"].to_list())))
    max_features = max(1, (n - len(vehicles) - 1) // 3)  # keep at least ~3 trips per coefficient
    for name in FEATURES:
        col = features[name].fill_nan(None)
        if col.null_count() > 0.5 * n or col.drop_nulls().n_unique() < 3 or float(col.std() or 0) < 1e-9:
            dropped.append(name)
            continue
        fill[name] = float(col.mean())
        usable.append(name)
    # a feature the others already span (surface shares summing to one, trips alike in two
    # features) leaves its coefficient undetermined, and statsmodels warned on stderr every fit
    independent: list[str] = []
    for name in usable:
        x_try = _matrix(features, [*independent, name], fill, vehicles)
        if np.linalg.matrix_rank(x_try) == x_try.shape[1]:
            independent.append(name)
        else:
            dropped.append(name)
    usable = independent
    if len(usable) > max_features:
        dropped += usable[max_features:]
        usable = usable[:max_features]
    x = _matrix(features, usable, fill, vehicles)
    offset_fill = _offset_fill(features)
    result = sm.OLS(np.asarray(target, float) - _offset(features, offset_fill), x).fit(cov_type="HC3")
    names = ("const", *usable, *[f"vehicle[{v}]" for v in vehicles[1:]])
    ci = np.asarray(result.conf_int())
    coef = {
        nm: (float(result.params[i]), float(result.bse[i]), float(ci[i, 0]), float(ci[i, 1]), float(result.pvalues[i]))
        for i, nm in enumerate(names)
    }
    return RegressionFit(tuple(usable), tuple(dropped), coef, fill, vehicles, n, float(result.rsquared), result, offset_fill)


def predict_regression(fit: RegressionFit, features: pl.DataFrame) -> np.ndarray:
    """Predicted consumption [kWh/100 km] per row."""
    return np.asarray(fit.result.predict(_matrix(features, fit.features, fit.fill_values, fit.vehicles))) + _offset(features, fit.offset_fill)
