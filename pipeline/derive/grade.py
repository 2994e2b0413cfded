"""Road grade from GPS altitude, as a function of travelled distance (seed 000 sec. III.B).

Grade is a property of the road, not of time: a car standing at a light does
not turn its altitude noise into a hill. So:

1. altitude samples are binned on a uniform distance grid (``GRID_STEP_M``);
   samples at one place are averaged, with their weight capped, because GPS
   altitude noise at a standstill is correlated in time, not independent;
2. a cubic smoothing spline over distance (``scipy.interpolate.
   make_smoothing_spline``, computed by ``pipeline.derive.spline`` without
   SciPy's per-point loop, to the same bits) is fitted to the bins; missing
   or removed fixes are simply absent, so the spline bridges them;
3. its smoothness follows the measured noise: the altitude noise is estimated
   from the spread of consecutive moving samples (a robust MAD), and the
   penalty is set so the spline's equivalent smoothing length is
   ``SMOOTH_LENGTH_M`` at the reference noise of 3 m, longer for noisier
   altitude and shorter for cleaner (as the square root of the noise);
   where the noise is correlated from sample to sample, as GPS altitude
   wanders, consecutive samples understate it and it reaches the grade at
   longer wavelengths: its correlation is measured where the vehicle stands
   (any change of altitude in one place is noise) and the noise is taken at
   its white-equivalent level (``noise_correlation``);
4. grade = 100 d(altitude)/d(distance) is the spline's derivative, bounded to
   what public roads allow, read back at every sample's distance (zero-speed
   samples take the grade of the place they stand);
5. elevation gain and loss are the summed rises and falls of the smoothed
   profile.

Measured on the project's synthetic fleet (1 Hz, 3 m altitude noise), see
``tests/derive/test_grade_accuracy.py`` and the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.derive.spline import smoothing_spline

GRID_STEP_M = 5.0
SMOOTH_LENGTH_M = 80.0
"""Equivalent smoothing length [m] at the reference noise; tuned on synthetic fleets
with known grade (it minimised grade RMSE there while keeping elevation gain within a few %)."""
REFERENCE_NOISE_M = 3.0
NOISE_FLOOR_M = 1.0
"""Quantised or sample-and-hold altitude (integer metres, stair steps) shows no sample-to-sample
noise at all; the floor keeps its steps from being read as hills."""
MAX_BIN_WEIGHT = 3.0
STANDSTILL_STEP_M = 0.1
"""Consecutive samples closer than this are at one place (standing, or creeping at 10 Hz)."""
CORRELATION_LAG_SAMPLES = 20
"""Lag at which the standstill variogram stands in for the noise's variance (20 s at 1 Hz): an
underestimate where the noise wanders longer, so the correction stays on the cautious side."""
MIN_CORRELATION_PAIRS = 30
MIN_CORRELATION_STOPS = 2
"""Places the lag pairs must come from unless one stop gives ``MIN_CORRELATION_PAIRS`` of them: one
short stop's 10 pairs gave white noise rho >= 0.5 on 2.5 % of trips (a review)."""
MAX_WHITE_EQUIVALENT_FACTOR = 32.0
"""At most this much more noise than consecutive samples show (rho 0.96): altitude held between
updates at a standstill reads as correlated too, and unbounded (70 at rho 0.98) it flattened a
receiver's real 6.7 % slope to 3.8 % (a review's reproduction). Lower bounds cost real data: the
MOTIVES road trips (20 Hz, factors of 16-32) keep a worst trip of 10.1 % at 32, 13.4 % at 16 and
17.3 % at 8 (22.2 % with no correction)."""
MIN_CORRELATION = 0.5
"""Below this the noise is taken as white: a white noise's estimate scatters up to 0.3 on trips
with few stops (the project's fleets), and the correction is then small anyway."""
MAX_GRADE_PCT = 25.0
"""Steeper than almost every public road (the steepest streets reach about 35 %)."""


@dataclass(frozen=True)
class GradeResult:
    grade_pct: np.ndarray  # per sample
    altitude_smooth_m: np.ndarray  # per sample
    elevation_gain_m: float
    elevation_loss_m: float
    noise_m: float  # estimated altitude noise (sd of consecutive samples' noise)
    n_bridged: int  # samples whose altitude was missing or removed and bridged
    available: bool  # False when there is no usable altitude (missing or constant)
    reason: str = ""  # why not available


def altitude_noise_m(distance_m: np.ndarray, altitude_m: np.ndarray) -> float:
    """Robust sd [m] of altitude noise from consecutive samples at least 0.5 m apart.

    Differences of neighbouring samples are noise (sd sqrt(2) sigma) plus a real
    rise of at most a few decimetres; the MAD ignores the rare large steps.
    """
    good = np.isfinite(altitude_m) & np.isfinite(distance_m)
    d, z = distance_m[good], altitude_m[good]
    step = np.diff(d)
    dz = np.diff(z)[step > 0.5]
    if dz.size < 10:
        return REFERENCE_NOISE_M
    return float(max(1.4826 * np.median(np.abs(dz)) / np.sqrt(2.0), NOISE_FLOOR_M))


def noise_correlation(distance_m: np.ndarray, altitude_m: np.ndarray, segment_id: np.ndarray | None = None) -> float | None:
    """Lag-one correlation of the altitude noise, measured where the vehicle stands; None without enough standing.

    At one place the road does not change, so the altitude's variogram over lags there is the
    noise's: gamma(1) = s^2 (1 - rho) for consecutive samples, and gamma at ``CORRELATION_LAG_SAMPLES``
    stands in for s^2. White noise gives rho = 0; GPS altitude that wanders over tens of seconds
    (an outside fleet: correlation time 12 s, 2-4 m) gives 0.7-0.95.

    >>> rng = np.random.default_rng(0)
    >>> d = np.repeat(np.arange(20) * 100.0, 40)  # 20 stops of 40 samples
    >>> round(noise_correlation(d, rng.normal(0, 3, d.size)), 1)  # white
    0.1
    >>> z = np.zeros(d.size)  # AR(1), correlation 0.92 (12 s at 1 Hz)
    >>> for i in range(1, d.size): z[i] = 0.92 * z[i - 1] + rng.normal(0, 1.2)
    >>> round(noise_correlation(d, z), 1)
    0.9
    """
    d = np.asarray(distance_m, float)
    z = np.asarray(altitude_m, float)
    moved = np.concatenate(([True], ~(np.abs(np.diff(d)) < STANDSTILL_STEP_M)))
    if segment_id is not None:
        moved |= np.concatenate(([True], np.diff(np.asarray(segment_id)) != 0))
    place = np.cumsum(moved)

    def gamma(k: int) -> tuple[float, int, int]:
        """Semivariogram at lag ``k`` within places, its pairs and the places they come from."""
        if d.size <= k:
            return float("nan"), 0, 0
        ok = (place[k:] == place[:-k]) & np.isfinite(z[k:]) & np.isfinite(z[:-k])
        n = int(ok.sum())
        if not n:
            return float("nan"), 0, 0
        return float(np.mean((z[k:][ok] - z[:-k][ok]) ** 2) / 2.0), n, int(np.unique(place[k:][ok]).size)

    g1, n1, _ = gamma(1)
    gk, nk, stops = gamma(CORRELATION_LAG_SAMPLES)
    # lag pairs: 10 from two places or more, or 30 from one long stop
    enough = nk >= MIN_CORRELATION_PAIRS or (nk >= MIN_CORRELATION_PAIRS // 3 and stops >= MIN_CORRELATION_STOPS)
    if n1 < MIN_CORRELATION_PAIRS or not enough or not gk > 0:
        return None
    return float(np.clip(1.0 - g1 / gk, 0.0, 0.98))


def white_equivalent_factor(rho: float | None) -> float:
    """Factor on the consecutive-sample noise sd that gives the white noise of the same long-wavelength power.

    For noise with lag-one correlation rho (AR(1)), consecutive samples see s sqrt(1 - rho) and the
    long-run variance is s^2 (1 + rho) / (1 - rho): together sqrt(1 + rho) / (1 - rho), at most
    ``MAX_WHITE_EQUIVALENT_FACTOR``. 1 for white noise or none measured. The price: hills shorter
    than the longer smoothing (150 m) come out flatter. (On the outside fleet, grade RMSE 2.6 -> 1.3 %, median trip;
    the project's white-noise fleets measure no correlation and are unchanged.)
    """
    if rho is None or rho < MIN_CORRELATION:
        return 1.0
    return float(min(np.sqrt(1.0 + rho) / (1.0 - rho), MAX_WHITE_EQUIVALENT_FACTOR))


def grade_from_altitude(distance_m: np.ndarray, altitude_m: np.ndarray, noise_factor: float = 1.0) -> GradeResult:
    """Per-sample grade [%] and smoothed altitude [m] from altitude [m] over distance [m].

    Needs ``distance_m`` non-decreasing. ``altitude_m`` may contain NaN
    (dropouts, removed spikes). A trip with fewer than 3 valid altitudes, a
    constant altitude (no elevation source) or a travelled distance under a
    few grid steps gets grade 0 and ``available`` False, with the reason.

    >>> d = np.arange(0.0, 2000.0, 10.0)
    >>> r = grade_from_altitude(d, 100.0 + 0.05 * d)  # a steady 5 % climb
    >>> round(float(np.median(r.grade_pct)), 2), round(r.elevation_gain_m)
    (5.0, 100)
    """
    d = np.asarray(distance_m, float)
    z = np.asarray(altitude_m, float)
    good = np.isfinite(z) & np.isfinite(d)
    n = d.size
    n_bridged = int((~good).sum())
    reason = ""
    if good.sum() < 3:
        reason = f"only {int(good.sum())} altitude samples"
    elif np.ptp(z[good]) == 0.0:
        reason = "altitude constant over the whole trip (no elevation source)"
    elif (d[-1] - d[0]) < 4 * GRID_STEP_M:
        reason = f"trip covers {d[-1] - d[0]:.0f} m, too little distance to take a gradient"
    if reason:
        flat = np.full(n, float(np.nanmedian(z)) if good.any() else np.nan)
        return GradeResult(np.zeros(n), flat, 0.0, 0.0, float("nan"), n_bridged, False, reason)

    idx = np.round((d[good] - d[0]) / GRID_STEP_M).astype(int)
    counts = np.bincount(idx)
    sums = np.bincount(idx, weights=z[good])
    have = counts > 0
    # x is the mean distance of the samples in a bin, not its centre: rounding
    # to the grid would add up to half a step of error to every slope.
    x = np.bincount(idx, weights=d[good])[have] / counts[have]
    y = sums[have] / counts[have]
    w = np.minimum(counts[have], MAX_BIN_WEIGHT).astype(float)

    noise = altitude_noise_m(d, z)
    smooth_noise = noise * noise_factor  # (see white_equivalent_factor)
    # Before the first and after the last valid altitude (a segment that begins or ends in a
    # tunnel, where a logger dropout split the trip) there is nothing to bridge to: the profile
    # is held at its end value, grade 0. Evaluated there, the cubic pieces ran away: an outside
    # fleet's trips dipped to -6150 m and peaked at 4176 m, grade pinned at +-25 %.
    d_lo, d_hi = d[good].min(), d[good].max()
    covered = (d >= d_lo) & (d <= d_hi)
    d_in = np.clip(d, d_lo, d_hi)
    if x.size < 5:
        slope = np.polyfit(x, y, 1)[0] if x.size >= 2 else 0.0
        z_s = np.polyval(np.polyfit(x, y, 1), d_in) if x.size >= 2 else np.full(n, y.mean())
        g = np.where(covered, np.clip(100.0 * slope, -MAX_GRADE_PCT, MAX_GRADE_PCT), 0.0)
    else:
        density = w.sum() / max(x[-1] - x[0], GRID_STEP_M)  # weight per metre
        # Penalty lam ~ L^4 * density / 3 gives an equivalent kernel of about L metres;
        # noise enters squared (variance), so L grows as sqrt(noise).
        lam = SMOOTH_LENGTH_M**4 * density * (smooth_noise / REFERENCE_NOISE_M) ** 2 / 3.0
        spline = smoothing_spline(x, y, w, lam)
        z_s = spline(d_in)
        g = np.where(covered, np.clip(100.0 * spline.derivative()(d_in), -MAX_GRADE_PCT, MAX_GRADE_PCT), 0.0)
        grid = np.arange(d_lo, d_hi + GRID_STEP_M, GRID_STEP_M)
        profile = spline(np.minimum(grid, d_hi))
        dz = np.diff(profile)
        return GradeResult(g, z_s, float(dz[dz > 0].sum()), float(-dz[dz < 0].sum()), noise, n_bridged, True)
    dz = np.diff(np.asarray(z_s))
    return GradeResult(g, np.asarray(z_s), float(dz[dz > 0].sum()), float(-dz[dz < 0].sum()), noise, n_bridged, True)


def grade_by_segment(distance_m: np.ndarray, altitude_m: np.ndarray, segment_id: np.ndarray) -> GradeResult:
    """``grade_from_altitude`` on each gap-free segment, joined.

    Across a timestamp gap the car moved an unknown distance, so one spline
    over the whole trip would read the altitude change across the gap as a
    cliff. Each segment gets its own profile; the altitude change across a
    gap (last smoothed altitude before, first after) still counts in the
    elevation gain or loss, because the road climbed or fell there too.
    """
    seg = np.asarray(segment_id)
    # the noise's correlation is the logger's, not the segment's: measured once over the trip
    factor = white_equivalent_factor(noise_correlation(distance_m, altitude_m, seg))
    bounds = np.flatnonzero(np.diff(seg)) + 1
    starts = np.concatenate(([0], bounds))
    stops = np.concatenate((bounds, [seg.size]))
    if starts.size == 1:
        return grade_from_altitude(distance_m, altitude_m, factor)
    parts = [grade_from_altitude(distance_m[a:b], altitude_m[a:b], factor) for a, b in zip(starts, stops, strict=True)]
    usable = [p for p in parts if p.available]
    if not usable:
        return GradeResult(
            np.zeros(seg.size), np.concatenate([p.altitude_smooth_m for p in parts]), 0.0, 0.0, float("nan"),
            sum(p.n_bridged for p in parts), False, parts[0].reason,
        )
    gain = sum(p.elevation_gain_m for p in usable)
    loss = sum(p.elevation_loss_m for p in usable)
    ends = [(p.altitude_smooth_m[0], p.altitude_smooth_m[-1]) for p in usable]
    for (_, before), (after, _) in zip(ends[:-1], ends[1:], strict=True):
        gain += max(after - before, 0.0)
        loss += max(before - after, 0.0)
    return GradeResult(
        grade_pct=np.concatenate([p.grade_pct for p in parts]),
        altitude_smooth_m=np.concatenate([p.altitude_smooth_m for p in parts]),
        elevation_gain_m=float(gain),
        elevation_loss_m=float(loss),
        noise_m=float(np.nanmedian([p.noise_m for p in usable])),
        n_bridged=sum(p.n_bridged for p in parts),
        available=True,
    )
