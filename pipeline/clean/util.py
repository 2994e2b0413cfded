"""Small array helpers shared by the cleaning rules."""

from __future__ import annotations

import numpy as np
import polars as pl


def with_series(frame: pl.DataFrame, **columns: pl.Series) -> pl.DataFrame:
    """``frame.with_columns(name=series, ...)`` for ready-made series, without running a query.

    A column of ``frame`` that is named keeps its place and takes the new
    values; the others are appended in the order given. Each series must have
    ``frame.height`` values.
    """
    out = [columns.pop(c).alias(c) if c in columns else frame[c] for c in frame.columns]
    out += [s.alias(c) for c, s in columns.items()]
    return pl.DataFrame(out)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [start, stop) where ``mask`` is true."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    stops = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def interpolate_nans(x: np.ndarray, t: np.ndarray, max_gap_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of NaN runs over ``t``; runs longer than ``max_gap_s`` stay NaN.

    Leading and trailing NaN runs are held at the nearest valid value when
    they are short. Returns (filled, mask of filled samples).
    """
    x = np.asarray(x, dtype=float).copy()
    bad = ~np.isfinite(x)
    filled = np.zeros_like(bad)
    good = ~bad
    if not bad.any() or good.sum() == 0:
        return x, filled
    for a, b in runs(bad):
        span = (t[min(b, len(t) - 1)] - t[max(a - 1, 0)]) if len(t) > 1 else 0.0
        if max_gap_s is not None and span > max_gap_s:
            continue
        filled[a:b] = True
    x[filled] = np.interp(t[filled], t[good], x[good])
    return x, filled


def rolling_median(x: np.ndarray, half_window: int) -> np.ndarray:
    """Centred rolling median ignoring NaN, window 2*half_window+1 (edges shrink)."""
    from scipy.ndimage import median_filter

    x = np.asarray(x, dtype=float)
    if np.isnan(x).any():
        # median_filter cannot skip NaN; fill them by interpolation for the reference only.
        idx = np.arange(x.size)
        good = np.isfinite(x)
        if not good.any():
            return x.copy()
        x = np.interp(idx, idx[good], x[good])
    return median_filter(x, size=2 * half_window + 1, mode="nearest")


def hampel(x: np.ndarray, half_window: int, n_sigmas: float = 3.0, floor: float = 0.0) -> np.ndarray:
    """Hampel outlier mask: |x - median| > max(n_sigmas * 1.4826 * MAD, floor).

    The MAD is the rolling median absolute deviation in the same window, so
    the threshold follows the local noise; ``floor`` keeps ordinary noise from
    being called an outlier where the signal is locally flat.
    """
    med = rolling_median(x, half_window)
    dev = np.abs(np.asarray(x, dtype=float) - med)
    mad = rolling_median(dev, half_window)
    limit = np.maximum(n_sigmas * 1.4826 * mad, floor)
    return np.isfinite(x) & (dev > limit)
