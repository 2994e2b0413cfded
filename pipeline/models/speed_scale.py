"""One speed scale per vehicle, pooled from every trip's GPS speed check, for the models.

A wheel-speed signal is off by its tyre's radius, and the tyre belongs to the vehicle, not to
the trip: the ingest puts a trip's speed on GPS distance only when that trip alone has the
evidence for it (``pipeline.derive.trip``: 30 straight 10 s windows or more, at least 1 % off).
Short or winding trips seldom have 30 straight windows, and a true 1.2 % error reads under 1 %
on some long ones, so a vehicle's trips end up part corrected and part not: an inconsistency
the baseline's road-load terms cannot absorb (a 1 % speed error is 1 % of rolling power, 2 %
of inertial and 3 % of aerodynamic power) and which the diagnosis then reads as physics (an
outside fleet with wheel-speed errors of 1.0-1.8 % hid its rotational inertia so).

Here every trip's windows are pooled per vehicle (summed GPS chord over summed integrated
speed, as the trip check does within a trip) and, where the vehicle's scale passes the same
rules as a trip's, the trips that were left as logged are put on it for ``evpipe fit`` and
``evpipe diagnose``: speed and acceleration times the scale, grade (rise over a distance that
grows with the scale) divided by it. The samples keep what the ingest stored; table
``speed_calibration`` says what the models used.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.derive.kinematics import SPEED_SCALE_MAX_CORRECTION

VEHICLE_MIN_WINDOWS = 100
"""Pooled windows a vehicle's scale needs (a trip's own needs ``SPEED_SCALE_MIN_WINDOWS``): the
tolerance below was measured on vehicles with 114-1269 windows; one trip's 30-99 windows scatter as
a trip's do, for which 1 % is the tolerance."""

VEHICLE_SCALE_TOLERANCE = 0.006
"""A vehicle's pooled scale closer to 1 than this is left alone. Pooled over a vehicle's trips the
estimate is much tighter than a trip's (whose tolerance is ``SPEED_SCALE_TOLERANCE``, 1 %): on 49
fleets of four simulators with exact speed (180 vehicles, 114-1269 windows each) every pooled scale
lay within 0.38 % of 1 (0.9962-1.0037; chords run slightly short of winding roads), while an outside
generator's tyre errors of 1.0, 1.2 and 1.8 % came back within 0.15 %."""

CALIBRATION_COLUMNS = {
    "vehicle_id": pl.String,
    "n_trips": pl.Int32,
    "gps_windows": pl.Int64,
    "gps_chord_km": pl.Float64,
    "gps_travel_km": pl.Float64,
    "speed_scale": pl.Float64,
    "n_trips_own_scale": pl.Int32,
    "n_trips_scaled": pl.Int32,
    "status": pl.String,
}


def vehicle_speed_scales(trips: pl.DataFrame) -> pl.DataFrame:
    """Per vehicle: pooled GPS windows, their scale, and whether the models use it (``status``).

    ``status``: ``applied`` (the trips ingested as logged are put on ``speed_scale``),
    ``own_scales_only`` (as far off, but every trip was put on its own scale at ingest: nothing
    left to apply), ``within_tolerance`` (less than ``VEHICLE_SCALE_TOLERANCE`` off),
    ``too_few_windows`` (fewer than ``VEHICLE_MIN_WINDOWS`` over the pooled trips) or
    ``implausible`` (more than ``SPEED_SCALE_MAX_CORRECTION`` off: a unit or a sensor fault, not a
    tyre; left as logged). Left out of the pooling, and never rescaled here: a trip whose own
    windows say more than ``SPEED_SCALE_MAX_CORRECTION`` (flagged ``speed_scale_implausible`` at
    ingest: mph as km/h must not pull its vehicle's exact trips off), and a trip without the
    check's columns (ingested before they were kept: whether the ingest already rescaled it is not
    recorded, so it is left as it is stored).

    >>> t = pl.DataFrame({"vehicle_id": ["a", "a", "a", "b"], "trip_id": ["1", "2", "3", "1"], "speed_scale": [1.0, 1.0, 1.0, 1.0],
    ...                   "gps_chord_m": [8120.0, 4060.0, 1609.0, 500.0], "gps_travel_m": [8000.0, 4000.0, 1000.0, 500.0], "gps_windows": [70, 40, 40, 5]})
    >>> vehicle_speed_scales(t).select("vehicle_id", "speed_scale", "gps_windows", "n_trips_scaled", "status").rows()
    [('a', 1.015, 110, 2, 'applied'), ('b', 1.0, 5, 0, 'too_few_windows')]
    """
    cols = {c: (pl.col(c) if c in trips.columns else pl.lit(None)) for c in ("speed_scale", "gps_chord_m", "gps_travel_m", "gps_windows")}
    per = (
        trips.lazy()
        .select(
            "vehicle_id",
            own=(cols["speed_scale"].cast(pl.Float64).fill_null(1.0) != 1.0),
            chord=cols["gps_chord_m"].cast(pl.Float64).fill_null(0.0),
            travel=cols["gps_travel_m"].cast(pl.Float64).fill_null(0.0),
            windows=cols["gps_windows"].cast(pl.Int64).fill_null(0),
            pooled=_pooled(cols),
        )
        .with_columns(
            chord=pl.when("pooled").then("chord").otherwise(0.0),
            travel=pl.when("pooled").then("travel").otherwise(0.0),
            windows=pl.when("pooled").then("windows").otherwise(0),
            own=pl.col("own") | ~pl.col("pooled"),  # not pooled: not the vehicle's to rescale either
        )
        .group_by("vehicle_id")
        .agg(
            n_trips=pl.len().cast(pl.Int32),
            gps_windows=pl.col("windows").sum(),
            gps_chord_km=pl.col("chord").sum() / 1000.0,
            gps_travel_km=pl.col("travel").sum() / 1000.0,
            n_trips_own_scale=pl.col("own").sum().cast(pl.Int32),
        )
        .sort("vehicle_id")
        .collect()
    )
    scale = np.where(per["gps_travel_km"].to_numpy() > 0, per["gps_chord_km"].to_numpy() / np.maximum(per["gps_travel_km"].to_numpy(), 1e-12), 1.0)
    off = np.abs(scale - 1.0)
    enough = per["gps_windows"].to_numpy() >= VEHICLE_MIN_WINDOWS
    n_as_logged = per["n_trips"].to_numpy() - per["n_trips_own_scale"].to_numpy()
    apply = np.where(n_as_logged > 0, "applied", "own_scales_only")
    status = np.where(
        ~enough, "too_few_windows", np.where(off > SPEED_SCALE_MAX_CORRECTION, "implausible", np.where(off >= VEHICLE_SCALE_TOLERANCE, apply, "within_tolerance"))
    )
    return per.with_columns(
        speed_scale=pl.Series(np.round(scale, 6)),
        n_trips_scaled=pl.Series(np.where(status == "applied", n_as_logged, 0).astype(np.int32)),
        status=pl.Series(status),
    ).select(list(CALIBRATION_COLUMNS))


def _pooled(cols: dict) -> pl.Expr:
    """A trip whose windows join its vehicle's pool: check columns recorded, its own ratio a plausible tyre's."""
    chord, travel = cols["gps_chord_m"].cast(pl.Float64), cols["gps_travel_m"].cast(pl.Float64)
    recorded = cols["speed_scale"].is_not_null() & chord.is_not_null() & travel.is_not_null()
    plausible = (travel <= 0) | ((chord / travel - 1.0).abs() <= SPEED_SCALE_MAX_CORRECTION)
    return (recorded & plausible).fill_null(False)


def trip_speed_factors(trips: pl.DataFrame, calibration: pl.DataFrame) -> pl.DataFrame:
    """(vehicle_id, trip_id, speed_factor): the vehicle's scale for the pooled trips ingested as logged where it is applied, else 1."""
    if "speed_scale" not in trips.columns:  # a database from before the check's columns: nothing is rescaled
        return trips.select("vehicle_id", "trip_id", speed_factor=pl.lit(1.0))
    cols = {c: pl.col(c) for c in ("speed_scale", "gps_chord_m", "gps_travel_m")}
    own = (pl.col("speed_scale").cast(pl.Float64).fill_null(1.0) != 1.0) | ~_pooled(cols)
    return (
        trips.select("vehicle_id", "trip_id", own.alias("_own"))
        .join(calibration.select("vehicle_id", "speed_scale", "status"), on="vehicle_id", how="left", maintain_order="left")
        .select(
            "vehicle_id",
            "trip_id",
            speed_factor=pl.when((pl.col("status") == "applied") & ~pl.col("_own")).then(pl.col("speed_scale")).otherwise(1.0),
        )
    )


def apply_speed_factors(samples: pl.DataFrame, factors: pl.DataFrame) -> pl.DataFrame:
    """Samples with speed, acceleration, distance and grade on each trip's factor (unchanged where it is 1)."""
    if factors.is_empty() or bool((factors["speed_factor"] == 1.0).all()):
        return samples
    f = samples.select("vehicle_id", "trip_id").join(factors, on=["vehicle_id", "trip_id"], how="left", maintain_order="left")["speed_factor"].fill_null(1.0)
    scaled = {c: samples[c] * f for c in ("speed_mps", "speed_kmh", "accel_mps2", "distance_m") if c in samples.columns}
    if "grade_pct" in samples.columns:
        scaled["grade_pct"] = samples["grade_pct"] / f
    return samples.with_columns(**scaled)
