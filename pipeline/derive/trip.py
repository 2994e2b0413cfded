"""Derive per-sample distance, heading, grade and battery power, and the trip summary.

Needs a frame from ``pipeline.clean.trip.clean_trip``; adds ``distance_m``,
``heading_deg``, ``altitude_smooth_m``, ``grade_pct`` and ``battery_power_w``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from pipeline.clean.events import CleaningEvent
from pipeline.clean.util import runs, with_series
from pipeline.derive.grade import GradeResult, grade_by_segment
from pipeline.derive.kinematics import (
    SPEED_SCALE_MAX_CORRECTION,
    SPEED_SCALE_MIN_WINDOWS,
    SPEED_SCALE_STEP_S,
    SPEED_SCALE_TOLERANCE,
    distance_m,
    gps_speed_windows,
    heading_deg,
)
from pipeline.derive.style import style_metrics
from pipeline.schema import DRIVE_MODES, ROAD_CONDITIONS, ROAD_SURFACES

MPH_KMH = 1.609344
"""km/h per mph."""
MPH_TOLERANCE = 0.015
"""A GPS-to-speed distance ratio within this of ``MPH_KMH`` is a speed logged in mph: tyre errors
stay within a few %, and the GPS check reads exact speeds within 0.6 % of 1."""


@dataclass(frozen=True)
class DerivedTrip:
    frame: pl.DataFrame
    grade: GradeResult
    events: list[CleaningEvent]
    speed_scale: float = 1.0  # factor the speed was put on GPS distance by (1 when left as logged)
    gps_chord_m: float = 0.0  # the GPS check's windows (gps_speed_windows), measured with the speed as logged:
    gps_travel_m: float = 0.0  # pooled per vehicle by the models (pipeline.models.speed_scale)
    gps_windows: int = 0
    battery_set_aside: bool = False  # the speed cannot be trusted: the trip is not to be fitted on (see derive_trip)


def _float_nan(col: pl.Series) -> np.ndarray:
    """A Float64 column as an array with NaN for null (``fill_null(nan)``; ``to_numpy`` gives NaN for null without a query)."""
    return col.to_numpy() if col.null_count() == 0 or col.dtype == pl.Float64 else col.fill_null(np.nan).to_numpy()


def derive_trip(frame: pl.DataFrame) -> DerivedTrip:
    v = frame["speed_mps"].to_numpy()
    dt = frame["dt_s"].to_numpy()
    lat = _float_nan(frame["latitude_deg"])
    lon = _float_nan(frame["longitude_deg"])
    events = []
    # Positions the cleaning held before the first or after the last fix, or bridged over more
    # than a step, measure no distance (a held start reads as a standing car that the speed says
    # moved); a bridge between fixes 1 s apart (GPS at 1 Hz in a 10 Hz log) is kept.
    t_s = frame["elapsed_s"].to_numpy()
    filled = frame["flag_gps_filled"].to_numpy()
    unmeasured = np.zeros(filled.size, bool)
    for a, b in runs(filled):
        if a == 0 or b == filled.size or t_s[b] - t_s[a - 1] > SPEED_SCALE_STEP_S:
            unmeasured[a:b] = True
    unmeasured |= frame["flag_speed_repaired"].to_numpy()  # nor is an interpolated speed a measured one
    chord_m, travel_m, n_windows = gps_speed_windows(
        t_s, v, np.where(unmeasured, np.nan, lat), np.where(unmeasured, np.nan, lon), frame["segment_id"].to_numpy()
    )
    scale = chord_m / travel_m if n_windows else float("nan")
    applied = 1.0
    set_aside = False
    enough = n_windows >= SPEED_SCALE_MIN_WINDOWS
    if enough and abs(scale / MPH_KMH - 1.0) <= MPH_TOLERANCE:
        # the unit, caught over the whole trip: every speed was logged in miles per hour
        applied = MPH_KMH
        events.append(
            CleaningEvent(
                "speed_unit_mph", "repaired", frame.height,
                f"GPS travels {scale:.3f} times the distance the speed signal says over {n_windows} straight windows: "
                f"speed logged in mph, not km/h; converted (x {MPH_KMH}; speed_raw_kmh keeps the values as logged)",
            )
        )
    elif enough and abs(scale - 1.0) > SPEED_SCALE_MAX_CORRECTION:
        # no tyre is that far off: a sensor fault (or a unit other than mph), which the speed rules
        # above have already been applied to; said, not silently rescaled, and not fitted on:
        # one such trip took its vehicle's other trips from 0.2 % to 10 % held-out error
        set_aside = bool(frame["battery_current_a"].is_not_null().any())
        events.append(
            CleaningEvent(
                "speed_scale_implausible", "flagged", frame.height,
                f"GPS travels {scale:.3f} times the distance the speed signal says over {n_windows} straight windows; speed kept as logged"
                + ("; the trip's battery data is set aside (a trip without battery data: every model predicts it, none is fitted on it)" if set_aside else ""),
            )
        )
        if set_aside:
            frame = with_series(frame, battery_voltage_v=pl.Series([None] * frame.height, dtype=pl.Float64), battery_current_a=pl.Series([None] * frame.height, dtype=pl.Float64))
    elif enough and abs(scale - 1.0) >= SPEED_SCALE_TOLERANCE:
        # speed, acceleration and so distance and grade follow the tyre radius the logger assumed:
        # all are put on GPS distance (speed_raw_kmh keeps what the log said)
        applied = scale
        events.append(
            CleaningEvent(
                "speed_scale_corrected", "repaired", frame.height,
                f"the speed signal covers {abs(1.0 / scale - 1.0) * 100:.1f} % {'more' if scale < 1 else 'less'} distance than GPS over {n_windows} straight 10 s windows "
                f"(a tyre radius other than the logger assumes): speed and acceleration scaled by {scale:.4f}",
            )
        )
    if applied != 1.0:  # a unit or a tyre: speed and acceleration by one factor
        frame = with_series(frame, speed_mps=frame["speed_mps"] * applied, speed_kmh=frame["speed_kmh"] * applied, accel_mps2=frame["accel_mps2"] * applied)
        v = frame["speed_mps"].to_numpy()
    d = distance_m(v, dt)
    alt = _float_nan(frame["altitude_m"])
    g = grade_by_segment(d, alt, frame["segment_id"].to_numpy())
    if not g.available:
        events.append(CleaningEvent("altitude_unavailable", "flagged", frame.height, f"{g.reason}: grade set to 0 %"))
    elif g.n_bridged:
        events.append(
            CleaningEvent("altitude_gap_bridged", "repaired", g.n_bridged, "missing or removed altitude bridged over distance by the smoothed profile; where a segment begins or ends without a fix, held at the nearest one (grade 0)")
        )
    # NaN -> null on construction (nan_to_null), as fill_nan(None) did, without a query each.
    out = with_series(
        frame,
        distance_m=pl.Series(d),
        heading_deg=pl.Series(heading_deg(lat, lon, d), nan_to_null=True),
        altitude_smooth_m=pl.Series(g.altitude_smooth_m, nan_to_null=True),
        grade_pct=pl.Series(g.grade_pct),
        battery_power_w=frame["battery_voltage_v"] * frame["battery_current_a"],
    )
    return DerivedTrip(out, g, events, applied, chord_m, travel_m, n_windows, set_aside)


def _share_by_distance(frame: pl.DataFrame, column: str, levels: tuple[str, ...], step_m: np.ndarray) -> dict[str, float | None]:
    values = frame[column]
    total = float(step_m.sum())
    if total <= 0 or values.null_count() == values.len():
        return {f"share_{lvl}_pct": None for lvl in levels}
    if values.null_count() == 0:  # compared in polars: a bool mask per level, no Python strings
        return {f"share_{lvl}_pct": 100.0 * float(step_m[(values == lvl).to_numpy()].sum()) / total for lvl in levels}
    vals = values.to_numpy()
    return {f"share_{lvl}_pct": 100.0 * float(step_m[vals == lvl].sum()) / total for lvl in levels}


def _first_last(col: pl.Series) -> tuple:
    """First and last non-null value (None for a column of nulls); ``drop_nulls().head(1).item()``."""
    if col.null_count() == 0:
        return col[0], col[-1]
    known = col.drop_nulls()
    return (known[0], known[-1]) if known.len() else (None, None)


def _most_common(col: pl.Series, levels: tuple[str, ...]):
    """Most frequent non-null value, the first in sort order on a tie; None for a column of nulls.

    ``drop_nulls().mode().sort().head(1).item()``, counted level by level when
    every value is one of ``levels`` (as the reader leaves a categorical column).
    """
    n_known = col.len() - col.null_count()
    if n_known == 0:
        return None
    counts = {lvl: int((col == lvl).sum()) for lvl in levels}
    if sum(counts.values()) != n_known:
        return col.drop_nulls().mode().sort().head(1).item()
    top = max(counts.values())
    return min(lvl for lvl, n in counts.items() if n == top)


def summarise_trip(derived: DerivedTrip, has_battery_data: bool, sample_rate_hz: float) -> dict:
    """One row of table ``trips`` (without keys, file and run bookkeeping)."""
    f = derived.frame
    v = f["speed_mps"].to_numpy()
    dt = f["dt_s"].to_numpy()
    step_m = v * dt
    distance_km = float(f["distance_m"][-1]) / 1000.0
    power = f["battery_power_w"]
    power_w = power.to_numpy() if power.null_count() == 0 else power.fill_null(0.0).to_numpy()
    energy_kwh = float((power_w * dt).sum()) / 3.6e6 if has_battery_data else None
    temp = _float_nan(f["ambient_temp_c"])
    tw = np.isfinite(temp) & (dt > 0)
    ts = f["timestamp"]
    seg = f["segment_id"].to_numpy()
    soc_first, soc_last = _first_last(f["soc_pct"])
    mode = _most_common(f["drive_mode"], DRIVE_MODES)
    aux = f["aux_power_w"]
    row = {
        "start_time": ts[0],
        "end_time": ts[-1],
        "duration_s": float((ts[-1] - ts[0]).total_seconds()),
        "driving_time_s": float(dt.sum()),
        "n_segments": int(seg.max()) + 1,
        "n_samples": f.height,
        "sample_rate_hz": sample_rate_hz,
        "distance_km": distance_km,
        "has_battery_data": has_battery_data,
        "energy_kwh_measured": energy_kwh,
        "kwh_per_100km": (100.0 * energy_kwh / distance_km) if (energy_kwh is not None and distance_km > 0.1) else None,
        "mean_ambient_temp_c": float(np.sum(temp[tw] * dt[tw]) / np.sum(dt[tw])) if tw.any() else None,
        "mean_speed_kmh": 3.6 * float(step_m.sum() / dt.sum()) if dt.sum() > 0 else None,
        "max_speed_kmh": 3.6 * float(v.max()),
        "elevation_gain_m": derived.grade.elevation_gain_m,
        "elevation_loss_m": derived.grade.elevation_loss_m,
        "net_elevation_m": derived.grade.elevation_gain_m - derived.grade.elevation_loss_m,
        "grade_available": derived.grade.available,
        "gps_available": f["latitude_deg"].null_count() < f.height,
        "soc_start_pct": soc_first,
        "soc_end_pct": soc_last,
        "drive_mode": mode,
        "aux_power_mean_w": float(aux.mean()) if aux.null_count() < aux.len() else None,
        "speed_scale": derived.speed_scale,
        "gps_chord_m": derived.gps_chord_m,
        "gps_travel_m": derived.gps_travel_m,
        "gps_windows": derived.gps_windows,
    }
    row.update(_share_by_distance(f, "road_surface", ROAD_SURFACES, step_m))
    row.update(_share_by_distance(f, "road_condition", ROAD_CONDITIONS, step_m))
    row.update(style_metrics(v, f["accel_mps2"].to_numpy(), dt))
    return row
