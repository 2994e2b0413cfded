"""State of charge between the steps of a quantised SOC signal.

Loggers report SOC in steps of 0.5 or 1 % (OBD PIDs, BMS frames). A threshold on
the logged value is then off by up to half a step: with 1 % steps a logged "90"
covers a true 89.5-90.5 %, and a regeneration limit above 90 % starts up to half
a percent of charge late, which on a short urban trip that spans 1-2 % of SOC is
a large share of its braking (an outside fleet's trips crossing the limit came out
3-8 % low).

When the value is rounded, the true SOC passed the midpoint of two levels when
the logged value stepped between them, so those midpoints, at the step times, are
unbiased knots; SOC is taken linearly in time between them (charge is the
integral of current, smooth at this scale) and kept inside the band its logged
level allows. Before the first and after the last step the slope of the nearest
pair of knots is carried on, again inside the band. A trip with fewer than two
steps gives no rate and keeps its logged values.
"""

from __future__ import annotations

import numpy as np

from pipeline.clean.speed import segments

MIN_RUN_SAMPLES = 3.0
"""Median samples per logged level below which the signal is taken as continuous and left alone."""


def quantisation_step_pct(soc_pct: np.ndarray) -> float | None:
    """The SOC resolution [%] of a trip's signal, or None if it does not look quantised.

    The smallest step between successive finite values, accepted only when every
    value lies on that grid and the signal holds each level for several samples.
    """
    s = np.asarray(soc_pct, float)
    s = s[np.isfinite(s)]
    if s.size < 2:
        return None
    d = np.abs(np.diff(s))
    steps = d[d > 1e-9]
    if steps.size == 0:
        return None
    q = float(steps.min())
    if q < 0.05 or s.size / (steps.size + 1) < MIN_RUN_SAMPLES:
        return None
    on_grid = np.abs(s / q - np.round(s / q)) < 1e-3
    return q if on_grid.all() else None


def dequantised_soc_pct(t_s: np.ndarray, soc_pct: np.ndarray) -> np.ndarray:
    """SOC [%] of one trip with its quantisation steps interpolated (module docstring).

    ``t_s`` are the sample times [s] in order; NaN SOC stays NaN. A signal that
    is not quantised (``quantisation_step_pct`` is None) is returned unchanged.

    >>> levels = np.repeat([91.0, 90.0, 89.0], 4)  # a true 91.5 - t / 4 rounded to 1 %
    >>> dequantised_soc_pct(np.arange(12.0), levels).round(2).tolist()[:6]
    [91.38, 91.12, 90.88, 90.62, 90.38, 90.12]
    """
    t = np.asarray(t_s, float)
    s = np.asarray(soc_pct, float)
    q = quantisation_step_pct(s)
    if q is None:
        return s.copy()
    ok = np.flatnonzero(np.isfinite(s))
    sv, tv = s[ok], t[ok]
    change = np.flatnonzero(np.abs(np.diff(sv)) > 1e-9)
    # a step between two adjacent levels happened between the two samples; a larger jump (a
    # gap in the log) says nothing about when the levels in between were passed
    adjacent = np.abs(sv[change + 1] - sv[change]) <= q * 1.001
    change = change[adjacent]
    if change.size < 2:
        # one step gives a time but no rate: the far halves of both levels stay unknown
        return s.copy()
    knot_t = 0.5 * (tv[change] + tv[change + 1])
    knot_v = 0.5 * (sv[change] + sv[change + 1])
    out = np.interp(tv, knot_t, knot_v)
    lead = (knot_v[1] - knot_v[0]) / max(knot_t[1] - knot_t[0], 1e-9)
    tail = (knot_v[-1] - knot_v[-2]) / max(knot_t[-1] - knot_t[-2], 1e-9)
    out = np.where(tv < knot_t[0], knot_v[0] + lead * (tv - knot_t[0]), out)
    out = np.where(tv > knot_t[-1], knot_v[-1] + tail * (tv - knot_t[-1]), out)
    res = s.copy()
    res[ok] = np.clip(out, sv - q / 2, sv + q / 2)
    return res


def dequantised_soc_by_trip(t_s: np.ndarray, soc_pct: np.ndarray, trip: np.ndarray) -> np.ndarray:
    """``dequantised_soc_pct`` on each trip of samples stored trip after trip."""
    out = np.asarray(soc_pct, float).copy()
    for a, b in segments(trip):
        out[a:b] = dequantised_soc_pct(t_s[a:b], out[a:b])
    return out
