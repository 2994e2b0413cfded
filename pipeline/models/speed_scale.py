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

from pipeline.derive.kinematics import SPEED_SCALE_MAX_CORRECTION, SPEED_SCALE_MIN_WINDOWS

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
    ``within_tolerance`` (less than ``VEHICLE_SCALE_TOLERANCE`` off), ``too_few_windows`` (fewer
    than ``SPEED_SCALE_MIN_WINDOWS`` over all trips) or ``implausible`` (more than
    ``SPEED_SCALE_MAX_CORRECTION`` off: a unit or a sensor fault, not a tyre; left as logged).
    Trips without the check's columns (ingested before they were kept) count as no windows.

    >>> t = pl.DataFrame({"vehicle_id": ["a", "a", "b"], "trip_id": ["1", "2", "1"], "speed_scale": [1.0, 1.0, 1.0],
    ...                   "gps_chord_m": [4060.0, 2030.0, 500.0], "gps_travel_m": [4000.0, 2000.0, 500.0], "gps_windows": [20, 10, 5]})
    >>> vehicle_speed_scales(t).select("vehicle_id", "speed_scale", "n_trips_scaled", "status").rows()
    [('a', 1.015, 2, 'applied'), ('b', 1.0, 0, 'too_few_windows')]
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
    enough = per["gps_windows"].to_numpy() >= SPEED_SCALE_MIN_WINDOWS
    status = np.where(
        ~enough, "too_few_windows", np.where(off > SPEED_SCALE_MAX_CORRECTION, "implausible", np.where(off >= VEHICLE_SCALE_TOLERANCE, "applied", "within_tolerance"))
    )
    n_as_logged = per["n_trips"].to_numpy() - per["n_trips_own_scale"].to_numpy()
    return per.with_columns(
        speed_scale=pl.Series(np.round(scale, 6)),
        n_trips_scaled=pl.Series(np.where(status == "applied", n_as_logged, 0).astype(np.int32)),
        status=pl.Series(status),
    ).select(list(CALIBRATION_COLUMNS))


def trip_speed_factors(trips: pl.DataFrame, calibration: pl.DataFrame) -> pl.DataFrame:
    """(vehicle_id, trip_id, speed_factor): the vehicle's scale for trips ingested as logged where it is applied, else 1."""
    own = (pl.col("speed_scale").cast(pl.Float64).fill_null(1.0) != 1.0) if "speed_scale" in trips.columns else pl.lit(False)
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
