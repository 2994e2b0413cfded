"""Queries of the trip explorer: one trip at a time, read through one short-lived read-only connection.

The per-sample query returns up to ~72 000 rows (a 2 h trip at 10 Hz), so it
is fetched as Arrow (``.pl()``) rather than row by row as the shared
``query`` does (about 10x faster at that size); the SQL still comes from ``sql/dashboard/`` with bound
parameters, and the connection is the locked-down one of ``run_query``.
All queries of one trip share one connection, so they see one published
state even while an ingestion publishes a new one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qs, quote

import duckdb
import polars as pl

from dashboards.queries.common import database_ready, frame, query, session
from pipeline.models.speed_scale import trip_speed_factors

TIMEOUT_S = 10.0
"""A trip's queries are interrupted after this long (a stuck read must not hold a Dash worker)."""

__all__ = ["TripData", "database_ready", "parse_trip_key", "resolve_trip_key", "trip_data", "trip_key_readings", "trip_from_search", "trip_search", "trips_of_vehicle", "vehicles"]


@dataclass(frozen=True)
class TripData:
    """Everything the explorer shows for one trip (frames empty when absent)."""

    trip_key: str
    summary: dict | None  # the explorer_trip row; None when the trip does not exist
    models: pl.DataFrame  # explorer_models
    events: pl.DataFrame  # explorer_events
    samples: pl.DataFrame  # explorer_samples with explorer_modelled and explorer_diagnosed joined on sample_index, in sample order


def trip_key_readings(trip_key: str | None) -> list[tuple[str, str]]:
    """Every ``(vehicle_id, trip_id)`` a ``vehicle/trip`` key can stand for, split at its first ``/`` first.

    A vehicle or trip id may itself hold a ``/`` ("depot/7"), so ``"depot/7/T1"`` is
    ``("depot", "7/T1")`` or ``("depot/7", "T1")``; ``resolve_trip_key`` asks the database.
    """
    if not trip_key:
        return []
    return [(trip_key[:i], trip_key[i + 1 :]) for i, ch in enumerate(trip_key) if ch == "/" and 0 < i < len(trip_key) - 1]


def parse_trip_key(trip_key: str | None) -> tuple[str, str] | None:
    """``"EV01/T002"`` -> ``("EV01", "T002")``: the first reading (split at the first ``/``), None for no key."""
    readings = trip_key_readings(trip_key)
    return readings[0] if readings else None


def _resolve(con, trip_key: str) -> tuple[str, str] | None:
    readings = trip_key_readings(trip_key)
    if len(readings) > 1:  # only then is a query needed: the reading the database holds, else the first
        for key in readings:
            if frame(con, "explorer_trip", list(key)).height:
                return key
    return readings[0] if readings else None


def resolve_trip_key(db_path: Path, trip_key: str | None) -> tuple[str, str] | None:
    """The ``(vehicle_id, trip_id)`` of a key as the database holds it (see ``trip_key_readings``)."""
    if len(trip_key_readings(trip_key)) <= 1:
        return parse_trip_key(trip_key)
    with session(db_path, TIMEOUT_S) as con:
        return _resolve(con, trip_key)


def trip_search(trip_key: str) -> str:
    """The URL query that opens ``trip_key`` in the explorer, ``?trip=EV01/T002`` (the inverse of ``raw_trip_from_search``)."""
    return "?trip=" + quote(trip_key, safe="/")


def raw_trip_from_search(search: str | None) -> str | None:
    """The ``trip`` value of a URL query as given, well-formed or not (None when absent or empty)."""
    values = parse_qs((search or "").lstrip("?")).get("trip")
    return values[0] if values and values[0] else None


def trip_from_search(search: str | None) -> str | None:
    """The trip key of a URL query such as ``?trip=EV01/T002`` (or ``?trip=EV01%2FT002``), else None."""
    raw = raw_trip_from_search(search)
    return raw if parse_trip_key(raw) else None


def vehicles(db_path: Path) -> pl.DataFrame:
    return query(db_path, "explorer_vehicles")


def trips_of_vehicle(db_path: Path, vehicle_id: str) -> pl.DataFrame:
    return query(db_path, "explorer_trips", [vehicle_id], max_rows=100_000)


def trip_data(db_path: Path, trip_key: str) -> TripData:
    """Summary, model energies, cleaning events and per-sample series of one trip."""
    if parse_trip_key(trip_key) is None:
        raise ValueError(f"not a trip key (vehicle/trip): {trip_key!r}")
    with session(db_path, TIMEOUT_S) as con:
        key = _resolve(con, trip_key)
        params = list(key)

        def read(name: str) -> pl.DataFrame:
            return frame(con, name, params)

        summary = read("explorer_trip")
        if summary.height == 0:
            return TripData(trip_key, None, pl.DataFrame(), pl.DataFrame(), pl.DataFrame())
        row = summary.to_dicts()[0]
        try:  # a database published before the table existed has none: nothing to say then
            scale = frame(con, "explorer_speed_scale", [key[0]])
        except duckdb.CatalogException:
            scale = pl.DataFrame()
        row.update(scale.to_dicts()[0] if scale.height else {"vehicle_speed_scale": None, "vehicle_speed_status": None})
        # the factor the models put this trip's speed on, by the models' own rule
        calibration = pl.DataFrame({"vehicle_id": [key[0]], "speed_scale": [row["vehicle_speed_scale"]], "status": [row["vehicle_speed_status"]]})
        row["model_speed_factor"] = trip_speed_factors(summary, calibration)["speed_factor"][0]
        # Samples and each model's power are read apart and joined here: one three-way join
        # in DuckDB cost ~75 ms for a 62 000-sample trip, the three reads and these joins ~45 ms.
        samples = read("explorer_samples")
        for name in ("explorer_modelled", "explorer_diagnosed"):
            samples = samples.join(read(name), on="sample_index", how="left")
        samples = samples.sort("sample_index")
        return TripData(trip_key, row, read("explorer_models"), read("explorer_events"), samples)
