"""The cleaning rules' faster code paths against the straightforward code they replace.

Issue 6 made ingestion faster on the promise that stored results stay bit
for bit the same, so each shortcut is checked here against the reference it
stands for, with exact equality (no tolerance): the same floating-point
operations in the same order give the same bits.
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import polars as pl
import pytest
from scipy import signal

from pipeline.clean import speed, timestamps
from tests.factory import make_trip


@pytest.mark.parametrize("seed", range(30))
def test_sosfiltfilt_with_cached_steady_state_equals_scipy(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 4000))
    rate_hz = float(rng.choice([0.2, 0.5, 1.0, 1.001, 2.0, 10.0, 50.0]))
    fc = speed.lowpass_cutoff_hz(rate_hz)
    sos = speed._butter_lowpass_sos(speed.FILTER_ORDER, fc, rate_hz)
    zi = speed._sosfilt_zi_cached(speed.FILTER_ORDER, fc, rate_hz)
    x = np.abs(np.cumsum(rng.normal(0.0, 1.0, n))) + rng.normal(0.0, 0.3, n)
    padlen = min(3 * (2 * len(sos) + 1), n - 1)
    ref = signal.sosfiltfilt(sos, x, padlen=padlen)
    np.testing.assert_array_equal(speed._sosfiltfilt_odd(sos, zi, x, padlen), ref)


def test_cached_steady_state_cannot_be_altered():
    zi = speed._sosfilt_zi_cached(2, 0.3, 1.0)
    with pytest.raises(ValueError):
        zi[0, 0] = 1.0


def _reference_dedup(trip: pl.DataFrame) -> tuple[pl.DataFrame, int, int]:
    """The two order-keeping ``unique`` calls the rule used before issue 6."""
    n0 = trip.height
    once = trip.unique(maintain_order=True)
    out = once.unique(subset=["timestamp"], keep="first", maintain_order=True)
    return out, n0 - once.height, once.height - out.height


@pytest.mark.parametrize("seed", range(12))
def test_first_row_per_timestamp_equals_two_unique_calls(seed):
    rng = np.random.default_rng(seed)
    trip = make_trip(300, seed=seed)
    # Exact duplicate rows and rows repeating a timestamp with other values, some NaN and null.
    exact = trip[rng.choice(trip.height, 25)]
    other = trip[rng.choice(trip.height, 25)].with_columns(pl.col("speed_kmh") + 1.0)
    nan_rows = trip.head(5).with_columns(
        pl.lit(float("nan")).alias("altitude_m"), pl.lit(None, pl.Float64).alias("soc_pct")
    )
    mixed = pl.concat([trip, exact, other, nan_rows, nan_rows]).sort(
        "timestamp", maintain_order=True
    )
    got, events = timestamps.sort_and_deduplicate(mixed)
    ref, n_exact, n_conflict = _reference_dedup(mixed)
    assert got.equals(ref)
    (event,) = events
    assert event.rule == "timestamp_duplicate"
    assert event.n_samples == n_exact + n_conflict
    assert event.detail.startswith(
        f"{n_exact} exact duplicate rows and {n_conflict} rows repeating"
    )


def test_unsorted_trip_with_duplicates_is_sorted_then_deduplicated_as_before():
    trip = make_trip(120, seed=3)
    shuffled = pl.concat([trip, trip.head(10)]).sample(fraction=1.0, shuffle=True, seed=1)
    got, events = timestamps.sort_and_deduplicate(shuffled)
    ref, n_exact, n_conflict = _reference_dedup(shuffled.sort("timestamp", maintain_order=True))
    assert got.equals(ref)
    assert [e.rule for e in events] == ["timestamp_unsorted", "timestamp_duplicate"]
    assert events[1].n_samples == n_exact + n_conflict == 10


def test_null_timestamps_take_the_reference_path():
    trip = make_trip(50, seed=4)
    ts = trip["timestamp"].to_list()
    ts[10] = None
    ts[11] = ts[12] = dt.datetime(2026, 3, 1, 8, 0, 12, tzinfo=dt.UTC)
    trip = trip.with_columns(pl.Series("timestamp", ts, dtype=pl.Datetime("us", "UTC")))
    got, events = timestamps.sort_and_deduplicate(trip)
    ref, n_exact, n_conflict = _reference_dedup(
        trip
    )  # no step back in time (a null compares as nothing): not sorted
    assert got.equals(ref)
    assert [e.n_samples for e in events] == [n_exact + n_conflict] == [1]


def test_segment_gaps_with_the_period_given_equals_without():
    t = np.concatenate([np.arange(0.0, 100.0), np.arange(130.0, 200.0, 0.5)])
    a = timestamps.segment_gaps(t)
    b = timestamps.segment_gaps(t, timestamps.median_period_s(t))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[2] == b[2]
