"""Timestamp rules: sort, drop duplicates, detect gaps.

Policy (documented in the README):

- Rows are sorted by timestamp; the count of rows that arrived out of order
  is reported (``timestamp_unsorted``).
- Exact duplicate rows are dropped; rows that repeat a timestamp with other
  values keep the first (``timestamp_duplicate``): two readings for one
  instant cannot both be right, and the first is the one the logger wrote.
- A gap longer than ``max(5 s, 5 sample periods)`` starts a new segment
  (``timestamp_gap``). The trip is not split: its identity stays the one the
  logger gave it. Filters and derivatives run per segment, and no energy or
  distance is integrated across a gap, because nothing is known about it.
- No resampling: the stored samples are the logged ones, so every value can
  be traced to its row. Filters use the median sample period; the jitter the
  contract allows is small against the cut-off frequencies used.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.clean.events import CleaningEvent

GAP_MIN_S = 5.0
GAP_PERIODS = 5.0


def sort_and_deduplicate(trip: pl.DataFrame) -> tuple[pl.DataFrame, list[CleaningEvent]]:
    """Sort by timestamp and drop duplicated samples. Needs ``timestamp``."""
    events: list[CleaningEvent] = []
    ts = epoch_us(trip["timestamp"]).to_numpy()
    n_unsorted = int((np.diff(ts) < 0).sum()) if ts.size > 1 else 0
    if n_unsorted:
        trip = trip.sort("timestamp", maintain_order=True)
        events.append(
            CleaningEvent("timestamp_unsorted", "repaired", n_unsorted, f"{n_unsorted} rows arrived before an earlier timestamp; trip sorted by time")
        )
    elif ts.size < 2 or bool((np.diff(ts) > 0).all()):
        return trip, events  # strictly increasing timestamps: no row repeats one, nothing to drop
    if trip["timestamp"].null_count() == 0:
        trip, n_exact, n_conflict = _first_per_timestamp(trip, ts if not n_unsorted else epoch_us(trip["timestamp"]).to_numpy())
    else:
        n0 = trip.height
        trip = trip.unique(maintain_order=True)
        n_exact = n0 - trip.height
        n1 = trip.height
        trip = trip.unique(subset=["timestamp"], keep="first", maintain_order=True)
        n_conflict = n1 - trip.height
    if n_exact or n_conflict:
        events.append(
            CleaningEvent(
                "timestamp_duplicate",
                "dropped",
                n_exact + n_conflict,
                f"{n_exact} exact duplicate rows and {n_conflict} rows repeating a timestamp with other values dropped (first kept)",
            )
        )
    return trip, events


def _first_per_timestamp(trip: pl.DataFrame, ts_us: np.ndarray) -> tuple[pl.DataFrame, int, int]:
    """The first row of each timestamp of a time-ordered trip; returns (rows, n exact duplicates, n conflicting).

    The same rows and counts as ``unique()`` then ``unique(subset=timestamp,
    keep=first)``, both order-keeping: the first row of a timestamp is never
    an exact duplicate of an earlier row, so it survives the first step and
    is the one the second keeps. The repeats of a timestamp are consecutive
    here (the trip is sorted, stably), and exact duplicates share a
    timestamp, so they are counted among the rows of repeated timestamps
    only, not over the whole trip.
    """
    first = np.empty(ts_us.size, dtype=bool)
    first[:1] = True
    np.not_equal(ts_us[1:], ts_us[:-1], out=first[1:])
    n_dropped = int(ts_us.size - first.sum())
    if not n_dropped:
        return trip, 0, 0
    repeated = ~first
    repeated[:-1] |= ~first[1:]  # the first row of a repeated timestamp too
    group = trip.filter(pl.Series(repeated))
    n_exact = group.height - group.unique().height
    return trip.filter(pl.Series(first)), n_exact, n_dropped - n_exact


def epoch_us(timestamp: pl.Series) -> pl.Series:
    """Microseconds since 1970 (Int64); a cast for microsecond timestamps (the contract's), without a query."""
    if isinstance(timestamp.dtype, pl.Datetime) and timestamp.dtype.time_unit == "us":
        return timestamp.cast(pl.Int64)
    return timestamp.dt.epoch("us")


def median_period_s(t_s: np.ndarray) -> float:
    """Median sample period [s] of strictly positive steps (1.0 if unknown)."""
    d = np.diff(t_s)
    d = d[d > 0]
    return float(np.median(d)) if d.size else 1.0


def segment_gaps(t_s: np.ndarray, period_s: float | None = None) -> tuple[np.ndarray, list[CleaningEvent], float]:
    """Segment ids that increase after every gap; returns (segment_id, events, gap threshold [s]).

    ``period_s`` is ``median_period_s(t_s)``, computed here unless the caller has it.
    """
    period = median_period_s(t_s) if period_s is None else period_s
    threshold = max(GAP_MIN_S, GAP_PERIODS * period)
    steps = np.diff(t_s, prepend=t_s[:1])
    is_gap = steps > threshold
    seg = np.cumsum(is_gap).astype(np.int16)
    events = []
    n = int(is_gap.sum())
    if n:
        total = float(steps[is_gap].sum())
        events.append(
            CleaningEvent(
                "timestamp_gap",
                "flagged",
                n,
                f"{n} gap(s) longer than {threshold:.1f} s ({total:.0f} s in all) start new segments; nothing is integrated across them",
            )
        )
    return seg, events, threshold
