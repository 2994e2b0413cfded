"""Physics-residual model: the baseline plus a learned correction of what it leaves unexplained.

The residual power (measured battery power - baseline power) is averaged
over short blocks (``BLOCK_S``) of each trip, where sensor noise and filter
lag average out, and a gradient-boosted regressor
(``sklearn.ensemble.HistGradientBoostingRegressor``) learns it from the
block's conditions: speed, acceleration, grade, ambient temperature, SOC,
road surface and condition, drive mode, and the logged auxiliary power when
the logger has it. It is trained with whole trips held out
(``GroupKFold``), so every stored prediction of a trip with battery data
comes from a model that never saw that trip.

Where a logger measures the motor torque on every trip of a vehicle, the
physics part is not the road-load baseline but the powertrain fed by the
measured shaft power (``TorquePowertrain``): the wheel work is then
measured, with whatever payload, rolling resistance in the cold, wind and
grade the trip had, and only the conversion to battery power is identified.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl
from sklearn.ensemble import HistGradientBoostingRegressor
from sklearn.model_selection import GroupKFold
from threadpoolctl import threadpool_limits

from pipeline.schema import DRIVE_MODES, ROAD_CONDITIONS, ROAD_SURFACES

BLOCK_S = 10.0
MAX_VEHICLE_FEATURES = 64
"""Vehicles given an indicator feature (beyond, the learner has only the driving conditions)."""
NUMERIC = ("speed_mps", "accel_mps2", "grade_pct", "ambient_temp_c", "soc_pct", "aux_power_w")


@dataclass(frozen=True)
class BlockTable:
    """Per-block features and targets; ``sample_block`` maps each sample to its block row."""

    features: np.ndarray
    feature_names: tuple[str, ...]
    residual_w: np.ndarray  # block mean residual power (NaN without battery data)
    duration_s: np.ndarray
    trip_key: np.ndarray  # "vehicle/trip" per block
    sample_block: np.ndarray


def block_table(samples: pl.DataFrame, residual_w: np.ndarray) -> BlockTable:
    """Blocks of ``BLOCK_S`` seconds per trip segment, time-weighted means of the features.

    Needs columns vehicle_id, trip_id, segment_id, elapsed_s, dt_s and the
    feature columns (nulls allowed: the learner handles missing values).
    """
    frame = samples.select(
        pl.concat_str("vehicle_id", pl.lit("/"), "trip_id").alias("trip_key"),
        "segment_id",
        (pl.col("elapsed_s") // BLOCK_S).cast(pl.Int64).alias("block"),
        pl.col("dt_s"),
        (pl.col("accel_mps2").clip(lower_bound=0) * pl.col("speed_mps")).alias("traction_av"),
        (pl.col("accel_mps2").clip(upper_bound=0) * pl.col("speed_mps")).alias("braking_av"),
        (pl.col("speed_mps") ** 2).alias("speed_sq"),
        *[pl.col(c).cast(pl.Float64) for c in NUMERIC],
        *[(pl.col("road_surface") == s).cast(pl.Float64).alias(f"surface_{s}") for s in ROAD_SURFACES],
        *[(pl.col("road_condition") == s).cast(pl.Float64).alias(f"condition_{s}") for s in ROAD_CONDITIONS],
        *[(pl.col("drive_mode") == s).cast(pl.Float64).alias(f"mode_{s}") for s in DRIVE_MODES],
        # the vehicle: what its physics leaves unexplained is its own (a constant identified
        # from its trips, a table value that is off), and a correction learned on one vehicle's
        # trips was applied to another's (an outside fleet: -22 % on a warm trip of a car whose
        # table was right, from a van whose identified constant load held the mean heater)
        *[(pl.col("vehicle_id") == v).cast(pl.Float64).alias(f"vehicle_{v}") for v in sorted(samples["vehicle_id"].unique().to_list())[:MAX_VEHICLE_FEATURES]],
        pl.Series("residual", residual_w),
    ).with_row_index("row")
    names = [c for c in frame.columns if c not in ("row", "trip_key", "segment_id", "block", "dt_s", "residual")]
    w = pl.col("dt_s")
    grouped = (
        frame.group_by("trip_key", "segment_id", "block", maintain_order=True)
        .agg(
            pl.col("row"),
            w.sum().alias("duration_s"),
            # over the samples that have the value: polars' sum skips nulls, so dividing by every
            # sample's time turned a trip without SOC into SOC 0 % (NaN when none has it)
            *[((pl.col(c) * w).sum() / w.filter(pl.col(c).is_not_null()).sum()).alias(c) for c in names],
            ((pl.col("residual") * w).sum() / w.sum()).alias("residual"),
        )
        .with_row_index("block_row")
    )
    sample_block = np.empty(samples.height, dtype=np.int64)
    exploded = grouped.select("block_row", "row").explode("row")
    sample_block[exploded["row"].to_numpy()] = exploded["block_row"].to_numpy()
    return BlockTable(
        features=np.ascontiguousarray(grouped.select(names).to_numpy(), dtype=float),
        feature_names=tuple(names),
        residual_w=grouped["residual"].fill_null(np.nan).to_numpy(),
        duration_s=grouped["duration_s"].to_numpy(),
        trip_key=grouped["trip_key"].to_numpy(),
        sample_block=sample_block,
    )


@dataclass(frozen=True)
class TorquePowertrain:
    """Battery power from the logged motor torque, identified on training trips.

    The motor's shaft power is T omega = T v G / r (gear ratio G, wheel radius
    r); the baseline powertrain (physics_catalogue.md; seed 000 eqs. (1)-(5))
    divides it by eta_drive in traction and multiplies it by eta_regen in
    regen. G / r is seldom in the vehicle table, so the two products are
    identified as they enter:

        P_batt = k_traction (T v)+ + k_regen (T v)- + P_const + P_aux,logged

    with k_traction = G / (r eta_drive) and k_regen = G eta_regen / r, both in
    W per (N m * m/s) = 1/m, and P_const the constant auxiliary load the logger
    does not measure. BMW i3 (G = 9.665, r = 0.35 m): k_traction 29.6 /m,
    i.e. eta_drive = 27.6 / 29.6 = 0.93.
    """

    traction_per_m: float
    regen_per_m: float
    constant_w: float
    n_samples: int


def torque_battery_power_w(motor_torque_nm, speed_mps, p: TorquePowertrain, logged_aux_w=0.0):
    """Battery power [W], + = discharge, from motor torque [N m] and speed [m/s] (``TorquePowertrain``).

    >>> p = TorquePowertrain(30.0, 28.0, 800.0, 0)
    >>> float(torque_battery_power_w(100.0, 10.0, p))  # 30 /m * 100 N m * 10 m/s + 800 W
    30800.0
    """
    tv = np.asarray(motor_torque_nm, dtype=float) * np.asarray(speed_mps, dtype=float)
    return p.traction_per_m * np.maximum(tv, 0.0) + p.regen_per_m * np.minimum(tv, 0.0) + p.constant_w + logged_aux_w


def fit_torque_powertrain(motor_torque_nm, speed_mps, battery_power_w, dt_s, logged_aux_w=None) -> TorquePowertrain | None:
    """Least squares of battery power (net of logged auxiliary power) on (T v)+, (T v)- and 1, weighted by dt.

    Samples with a null in any input are left out; None when fewer than 600
    remain (ten minutes at 1 Hz) or when either torque direction is missing.
    """
    t = np.asarray(motor_torque_nm, float)
    v = np.asarray(speed_mps, float)
    y = np.asarray(battery_power_w, float) - (np.nan_to_num(np.asarray(logged_aux_w, float)) if logged_aux_w is not None else 0.0)
    w = np.asarray(dt_s, float)
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(y) & (w > 0)
    tv = t[ok] * v[ok]
    if ok.sum() < 600 or not ((tv > 0).any() and (tv < 0).any()):
        return None
    sw = np.sqrt(w[ok])
    x = np.column_stack([np.maximum(tv, 0.0), np.minimum(tv, 0.0), np.ones(tv.size)])
    coef = np.linalg.lstsq(x * sw[:, None], y[ok] * sw, rcond=None)[0]
    return TorquePowertrain(float(coef[0]), float(coef[1]), float(coef[2]), int(ok.sum()))


def new_learner(seed: int = 0) -> HistGradientBoostingRegressor:
    # Shallow trees and a modest learning rate: the correction should be smooth in
    # speed and temperature, and the per-trip noise is large against it.
    return HistGradientBoostingRegressor(max_iter=200, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=40, l2_regularization=1.0, random_state=seed)


INNER_FOLDS = 3
"""Folds by trip inside the training trips that decide whether the correction is used."""
MIN_GAIN = 0.02
"""The correction must cut the held-out trips' squared energy error by 2 % to be used at all:
on data the baseline already explains, the learner would otherwise fit noise and make
predictions worse."""


def fit_correction(table: BlockTable, rows: np.ndarray, seed: int = 0) -> HistGradientBoostingRegressor | None:
    """:func:`_fit_correction` on one OpenMP thread: on a few thousand blocks more threads gain
    little, and on a busy machine their spin-waits made the boosting 20-50x slower."""
    with threadpool_limits(limits=1, user_api="openmp"):
        return _fit_correction(table, rows, seed)


def _fit_correction(table: BlockTable, rows: np.ndarray, seed: int = 0) -> HistGradientBoostingRegressor | None:
    """Fit the learner on the given block rows; None when too few (under 50 blocks or 3 trips) or when it does not generalise.

    Whether it generalises is checked by group k-fold by trip inside ``rows``
    (``sklearn.model_selection.GroupKFold``, ``INNER_FOLDS`` folds, every
    trip held out once): the correction is kept only when, over all those
    held-out trips, it lowers their squared trip-energy error by
    ``MIN_GAIN`` and does not raise their block power error, against no
    correction. One random third held out decided it before, and on a
    vehicle with a standing-only trip it kept a correction that took that
    trip from 0.0 % to 11.5 % off (held-out MAPE 0.35 % baseline, 1.24 %
    with the correction): whether the check held out the odd trip was luck.
    """
    # Blocks shorter than half a block (segment ends) are left out rather than
    # down-weighted: weighted binning in scikit-learn costs ~50x the fit itself.
    use = rows[np.isfinite(table.residual_w[rows]) & (table.duration_s[rows] >= 0.5 * BLOCK_S)]
    if use.size < 50:
        return None
    trip_keys = table.trip_key[use]
    trips, trip_of = np.unique(trip_keys, return_inverse=True)
    if trips.size < 3:
        # no trip to hold out beside two to learn from: a correction that cannot be checked is
        # not used (learnt from one trip it took a two-trip vehicle from 0.3 % to 4.3 % MAPE)
        return None
    y = table.residual_w[use]
    c = np.zeros(use.size)
    for train, held in GroupKFold(n_splits=min(INNER_FOLDS, trips.size)).split(use, groups=trip_keys):
        c[held] = predict_correction(_fit_on(table, use[train], seed), table, use[held])
    # Judged on what the model is for: the held-out trips' energy, and not at
    # the cost of their power error.
    dur = table.duration_s[use]
    e_none = np.bincount(trip_of, weights=y * dur)
    e_model = np.bincount(trip_of, weights=(y - c) * dur)
    energy_ok = np.sum(e_model**2) <= (1.0 - MIN_GAIN) * np.sum(e_none**2)
    power_ok = np.mean((y - c) ** 2) <= np.mean(y**2)
    if not (energy_ok and power_ok):
        return None
    return _fit_on(table, use, seed)


def _fit_on(table: BlockTable, rows: np.ndarray, seed: int) -> HistGradientBoostingRegressor:
    """The learner on ``rows``, on the features logged there at all (a channel no trip logs is
    no information, and scikit-learn cannot bin a column that is all missing)."""
    cols = np.flatnonzero(~np.isnan(table.features[rows]).all(axis=0))
    model = new_learner(seed).fit(table.features[np.ix_(rows, cols)], table.residual_w[rows])
    model.evpipe_columns_ = cols
    return model


def predict_correction(model, table: BlockTable, rows: np.ndarray) -> np.ndarray:
    if model is None:
        return np.zeros(rows.size)
    return model.predict(table.features[np.ix_(rows, model.evpipe_columns_)])
