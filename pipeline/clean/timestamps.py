"""Timestamp rules: sort, drop duplicates, detect gaps.

Policy (documented in the README):

- Rows are sorted by timestamp; the count of rows that arrived after a later
  one is reported (``timestamp_unsorted``). A clock stepped back (the rows
  after the step repeat instants already logged, a few ms off them) is no
  late delivery: those rows keep the file's order and are re-timed forward by
  the step (``timestamp_clock_step``), since sorted they would zig-zag
  between two stretches of driving.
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


CLOCK_STEP_OVERLAP = 0.5
"""A backward step whose rows land, sorted, within half a sample period of rows already there on
more than this share of them is the logger's clock stepped back, not rows delivered late."""


CLOCK_STEPS_MAX = 10


def clock_steps_back(ts_us: np.ndarray) -> list[tuple[int, int]]:
    """(file row, microseconds) of each backward step of the clock, in file order.

    Late rows (a block written after later ones) fill a hole in the time line when sorted; rows
    after a clock stepped back (an NTP correction) repeat instants already logged, and sorted
    they zig-zag between two stretches of driving a few ms apart (a trial's 30 s step: speeds
    70.6, 74.1, 73.7, 70.6, ... km/h at .786/.790/.755/.782 s).
    """
    d = np.diff(ts_us)
    backward = np.flatnonzero(d < 0) + 1
    if not backward.size or backward.size > CLOCK_STEPS_MAX:
        return []  # many backward steps are rows shuffled, not a clock stepped
    pos = d[d > 0]
    if not pos.size:
        return []
    period = float(np.median(pos))
    steps = []
    for k in backward:
        end = k + 1
        while end < ts_us.size and ts_us[end] > ts_us[end - 1]:
            end += 1
        before = np.sort(ts_us[:k])
        block = ts_us[k:end]
        at = np.clip(np.searchsorted(before, block), 1, before.size - 1)
        nearest = np.minimum(np.abs(block - before[at - 1]), np.abs(before[np.minimum(at, before.size - 1)] - block))
        inside = block <= before[-1]
        # rows on exactly an instant already logged are repeats (timestamp_duplicate), not a clock
        near = (nearest[inside] < 0.5 * period) & (nearest[inside] > 0)
        if inside.sum() >= 3 and near.mean() > CLOCK_STEP_OVERLAP:
            steps.append((int(k), int(ts_us[k - 1] - ts_us[k] + period)))
    return steps


def sort_and_deduplicate(trip: pl.DataFrame) -> tuple[pl.DataFrame, list[CleaningEvent]]:
    """Sort by timestamp and drop duplicated samples. Needs ``timestamp``."""
    events: list[CleaningEvent] = []
    ts = epoch_us(trip["timestamp"]).to_numpy()
    if trip["timestamp"].null_count() == 0 and (steps := clock_steps_back(ts)):
        # the file's order is the time order: the rows after each step re-timed onto the line before it
        shift = np.zeros(ts.size, np.int64)
        for k, us in steps:
            shift[k:] += us
        ts = ts + shift
        trip = trip.with_columns(pl.Series("timestamp", ts).cast(pl.Datetime("us", "UTC")))
        what = ", ".join(f"{us / 1e6:.1f} s at data row {k + 1}" for k, us in steps[:3]) + (", ..." if len(steps) > 3 else "")
        events.append(
            CleaningEvent(
                "timestamp_clock_step", "repaired", int(ts.size - steps[0][0]),
                f"the logger's clock stepped back ({what}; the rows after it repeat instants already logged): kept in the file's order, re-timed forward by the step plus one sample period",
            )
        )  # fmt: skip
    late = ts[1:] < np.maximum.accumulate(ts)[:-1] if ts.size > 1 else np.zeros(0, bool)
    n_unsorted = int(late.sum())
    if n_unsorted:
        trip = trip.sort("timestamp", maintain_order=True)
        events.append(
            CleaningEvent("timestamp_unsorted", "repaired", n_unsorted, f"{n_unsorted} rows arrived after a later timestamp; trip sorted by time")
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
