"""From one readable file to processed trips: split, hash, clean, derive, summarise.

Needs a frame in contract columns (``pipeline.ingest.native.to_contract``).
Each trip is handled on its own, so one bad trip is quarantined while the
rest of the file is stored.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import polars as pl

from pipeline.clean.events import CleaningEvent
from pipeline.clean.trip import TripRejected, clean_trip
from pipeline.derive.trip import derive_trip, summarise_trip
from pipeline.ingest.hashing import trip_content_hash
from pipeline.ingest.native import RowRejects


@dataclass
class ProcessedTrip:
    vehicle_id: str
    trip_id: str
    content_hash: str
    n_rows_in: int
    samples: pl.DataFrame | None  # None when unchanged or rejected
    summary: dict | None
    events: list[CleaningEvent] = field(default_factory=list)
    status: str = "new"  # new | replaced | unchanged | rejected
    reject_rule: str | None = None
    reject_reason: str | None = None
    n_samples: int = 0  # cleaned samples stored (kept when ``samples`` is released after writing)

    @property
    def stored(self) -> bool:
        """The trip's content is written by this run (new or replaced)."""
        return self.status in ("new", "replaced")


def split_trips(frame: pl.DataFrame) -> list[tuple[str, str, pl.DataFrame]]:
    """(vehicle_id, trip_id, rows) per trip, in order of first appearance."""
    vehicle, trip = frame["vehicle_id"], frame["trip_id"]
    if frame.height and vehicle.n_unique() == 1 and trip.n_unique() == 1:  # most files hold one trip: no partition needed
        return [(str(vehicle[0]), str(trip[0]), frame)]
    parts = frame.partition_by(["vehicle_id", "trip_id"], maintain_order=True, as_dict=True)
    return [(str(k[0]), str(k[1]), part) for k, part in parts.items()]


def reader_events(rejects: RowRejects, vehicle_id: str, trip_id: str) -> list[CleaningEvent]:
    """The reader's dropped rows and nulled values for one trip, as cleaning events."""
    out = []
    for (v, t, rule), n in sorted(rejects.dropped.items()):
        if (v, t) == (vehicle_id, trip_id):
            out.append(CleaningEvent(rule.split(":")[0], "dropped", n, rejects.details.get(rule, rule)))
    for (v, t, rule), n in sorted(rejects.nulled.items()):
        if (v, t) == (vehicle_id, trip_id):
            out.append(CleaningEvent(rule.split(":")[0], "nulled" if rule != "timestamp_naive_assumed_utc" else "flagged", n, rejects.details.get(rule, rule)))
    return out


def process_trip(vehicle_id: str, trip_id: str, rows: pl.DataFrame, known_hash: str | None, rejects: RowRejects) -> ProcessedTrip:
    """Hash a trip and, unless its content is already stored, clean, derive and summarise it."""
    dropped_by_reader = sum(n for (v, t, _), n in rejects.dropped.items() if (v, t) == (vehicle_id, trip_id))
    content_hash = trip_content_hash(rows)
    n_in = rows.height + dropped_by_reader
    if known_hash == content_hash:
        return ProcessedTrip(vehicle_id, trip_id, content_hash, n_in, None, None, status="unchanged")
    events = reader_events(rejects, vehicle_id, trip_id)
    try:
        cleaned = clean_trip(rows)
    except TripRejected as exc:
        return ProcessedTrip(
            vehicle_id, trip_id, content_hash, n_in, None, None, events, status="rejected", reject_rule=exc.rule, reject_reason=exc.reason
        )
    derived = derive_trip(cleaned.frame)
    summary = summarise_trip(derived, cleaned.has_battery_data and not derived.battery_set_aside, cleaned.sample_rate_hz)
    summary["n_rows_in"] = n_in
    return ProcessedTrip(
        vehicle_id,
        trip_id,
        content_hash,
        n_in,
        derived.frame,
        summary,
        events + cleaned.events + derived.events,
        status="replaced" if known_hash is not None else "new",
        n_samples=derived.frame.height,
    )
