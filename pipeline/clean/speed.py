"""Speed rules: implausible values and jumps, then a zero-phase low-pass.

Seed 000 sec. III.A filters the logged speed with an IIR Butterworth low-pass
before the longitudinal model uses it (000 Table 1); here it is applied
forward-backward (``scipy.signal.sosfiltfilt``) so the filtered speed has no
lag, and acceleration is derived from it.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import signal

from pipeline.clean.events import CleaningEvent
from pipeline.clean.util import interpolate_nans, rolling_median, runs

MAX_SPEED_KMH = 250.0
"""Above any production EV's top speed: a reading above it is a sensor fault."""

MAX_ACCEL_MPS2 = 8.0
"""About 0.8 g, beyond what tyres give a road car in either direction."""

FILTER_ORDER = 2
CUTOFF_MAX_HZ = 1.0
"""Longitudinal vehicle dynamics sit below about 1 Hz (driver and powertrain bandwidth)."""
CUTOFF_LOW_RATE_HZ = 0.5
"""Cut-off below ``NOISE_ADAPTIVE_FROM_HZ``, where the noise cannot be told from the driving."""
CUTOFF_MIN_HZ = 0.2
CUTOFF_STEP_HZ = 0.05
"""Noise-adapted cut-offs are rounded down to this step (a few filter designs per fleet, cached)."""
CUTOFF_NYQUIST_FRACTION = 0.6
"""At low sample rates the cut-off is this fraction of Nyquist, so noise near Nyquist is still cut."""
FILTER_FROM_HZ = 0.75
"""Below this rate the speed is not low-passed. A central difference then spans 2.7 s or more,
which already averages speed noise of 0.5 km/h sd to under 0.05 m/s^2; a filter at 0.6 of
Nyquist would cut the driving itself (on a simulated fleet logged at 0.2 Hz the baseline's
trip energy came out 3.5 % low against the truth with the filter, 2.9 % without; at 0.5 Hz
3.2 % and 2.9 %: the rest is the dynamics between samples, which no filter restores)."""
NOISE_ADAPTIVE_FROM_HZ = 4.0
"""From this rate on, the speed's second differences are mostly noise (real driving changes
acceleration by under about 0.06 m/s over 0.25 s), so the noise can be measured."""
ACCEL_NOISE_TARGET_MPS2 = 0.05
"""Acceleration noise the cut-off aims at. Noise in the acceleration turns into energy where the
power changes sign, through the unequal drive and regen efficiencies: on an outside fleet logged
at 5 Hz with 0.35 km/h of speed noise, the baseline's trip energy came out +2.45 % high with a
1 Hz cut-off (0.2 m/s^2 of noise) and +0.60 % with 0.5 Hz; without the noise +0.19 % and +0.17 %."""


def speed_noise_sd_mps(v_mps: np.ndarray, segment_id: np.ndarray) -> float:
    """Standard deviation [m/s] of white noise on a speed signal, from its second differences.

    White noise of sd s gives second differences of sd sqrt(6) s; a robust scale (1.4826 MAD)
    of the moving samples' second differences, inside segments, over sqrt(6). 0 with fewer
    than 50 such samples.
    """
    v = np.asarray(v_mps, dtype=float)
    seg = np.asarray(segment_id)
    if v.size < 3:
        return 0.0
    d2 = v[2:] - 2.0 * v[1:-1] + v[:-2]
    ok = (seg[2:] == seg[:-2]) & (v[1:-1] > 1.0) & np.isfinite(d2)
    if ok.sum() < 50:
        return 0.0
    return float(1.4826 * np.median(np.abs(d2[ok])) / np.sqrt(6.0))


def lowpass_cutoff_hz(sample_rate_hz: float, noise_sd_mps: float = 0.0) -> float:
    """Cut-off [Hz] for a sample rate [Hz] and, from ``NOISE_ADAPTIVE_FROM_HZ``, the speed noise [m/s].

    Below that rate: min(0.5 Hz, 0.6 Nyquist). From it on: the cut-off at which white speed
    noise of sd s leaves ``ACCEL_NOISE_TARGET_MPS2`` of acceleration noise, var(a) =
    (8 pi^2 / 3) s^2 fc^3 / fs for an ideal low-pass, within [0.2, 1] Hz (a clean signal keeps
    1 Hz), rounded down to 0.05 Hz.

    >>> lowpass_cutoff_hz(1.0), lowpass_cutoff_hz(2.0), lowpass_cutoff_hz(10.0), lowpass_cutoff_hz(5.0, 0.35 / 3.6)
    (0.3, 0.5, 1.0, 0.35)
    """
    fc = CUTOFF_NYQUIST_FRACTION * sample_rate_hz / 2.0
    if sample_rate_hz < NOISE_ADAPTIVE_FROM_HZ:
        return min(CUTOFF_LOW_RATE_HZ, fc)
    if noise_sd_mps > 0.0:
        fc_noise = (3.0 * sample_rate_hz * ACCEL_NOISE_TARGET_MPS2**2 / (8.0 * np.pi**2 * noise_sd_mps**2)) ** (1.0 / 3.0)
        fc_noise = max(CUTOFF_MIN_HZ, np.floor(fc_noise / CUTOFF_STEP_HZ + 1e-9) * CUTOFF_STEP_HZ)
        return float(min(fc, CUTOFF_MAX_HZ, round(fc_noise, 2)))
    return min(fc, CUTOFF_MAX_HZ)


def repair_speed(speed_kmh: np.ndarray, t_s: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray, list[CleaningEvent]]:
    """Null out impossible readings and single-sample jumps, interpolate them.

    A sample is a spike when it departs from the rolling median of its
    neighbours by more than the vehicle could change speed in one period
    (``MAX_ACCEL_MPS2 * period``) plus four times the local noise. On a
    monotonic ramp the centred median equals the sample, so real hard
    accelerations are not touched.

    Returns (speed_kmh, repaired mask, events).
    """
    v = np.asarray(speed_kmh, dtype=float).copy()
    events = []
    invalid = ~np.isfinite(v) | (v < -0.5) | (v > MAX_SPEED_KMH)
    n_invalid = int(invalid.sum())
    v[invalid] = np.nan
    v[np.isfinite(v) & (v < 0)] = 0.0  # small negative: sensor offset at standstill

    half = max(2, int(round(1.0 / period_s)))
    med = rolling_median(v, half)
    dev = np.abs(v - med)
    noise = 1.4826 * float(np.nanmedian(dev)) if np.isfinite(dev).any() else 0.0
    limit_kmh = MAX_ACCEL_MPS2 * period_s * 3.6 + 4.0 * noise + 1.0
    spike = np.isfinite(v) & (np.abs(v - med) > limit_kmh)
    n_spike = int(spike.sum())
    v[spike] = np.nan

    v, filled = interpolate_nans(v, t_s, max_gap_s=None)
    repaired = filled.copy()
    v = np.where(np.isfinite(v), v, 0.0)
    if n_invalid:
        events.append(CleaningEvent("speed_invalid", "repaired", n_invalid, f"speed not finite, negative or above {MAX_SPEED_KMH:.0f} km/h; interpolated (rows with no speed at all are dropped by the reader as bad_row)"))
    if n_spike:
        events.append(
            CleaningEvent(
                "speed_spike",
                "repaired",
                n_spike,
                f"speed departed from its neighbours by more than {limit_kmh:.1f} km/h (>{MAX_ACCEL_MPS2:g} m/s^2 over one sample); interpolated",
            )
        )
    return v, repaired, events


def lowpass_speed_mps(
    speed_kmh: np.ndarray, segment_id: np.ndarray, sample_rate_hz: float, update_hz: float | None = None
) -> tuple[np.ndarray, CleaningEvent, float | None]:
    """Zero-phase Butterworth low-pass of speed per segment [m/s], clipped at 0; (speed, event, cut-off [Hz]).

    The cut-off is returned for ``smooth_time_base_s``, which must filter the times alike;
    None below ``FILTER_FROM_HZ``, where the speed is only converted and clipped. A speed
    updated slower than it is sampled (``update_rate_hz``) gets the cut-off of its update rate.
    """
    v = np.asarray(speed_kmh, dtype=float) / 3.6
    if sample_rate_hz < FILTER_FROM_HZ:
        detail = f"not filtered at {sample_rate_hz:.2f} Hz (below {FILTER_FROM_HZ} Hz a low-pass would cut the driving, and differences over the long period already average the noise)"
        return np.clip(v, 0.0, None), CleaningEvent("speed_lowpass", "filtered", 0, detail), None
    held = update_hz is not None and update_hz < 0.8 * sample_rate_hz
    noise = speed_noise_sd_mps(v, segment_id) if sample_rate_hz >= NOISE_ADAPTIVE_FROM_HZ and not held else 0.0
    fc = min(lowpass_cutoff_hz(update_hz), CUTOFF_NYQUIST_FRACTION * sample_rate_hz / 2.0) if held else lowpass_cutoff_hz(sample_rate_hz, noise)
    out, n_filtered = _lowpass_by_segment(v, segment_id, fc, sample_rate_hz)
    out = np.clip(out, 0.0, None)
    event = CleaningEvent(
        "speed_lowpass",
        "filtered",
        n_filtered,
        f"Butterworth order {FILTER_ORDER}, cut-off {fc:.2f} Hz at {sample_rate_hz:.2f} Hz"
        + (f" (speed noise {noise * 3.6:.2f} km/h sd)" if noise > 0 else "")
        + (f" (the speed is updated at {update_hz:.2f} Hz and held or interpolated between: cut-off of that rate)" if held else "")
        + ", forward-backward (zero phase), per segment",
    )
    return out, event, fc


def smooth_time_base_s(t_s: np.ndarray, segment_id: np.ndarray, sample_rate_hz: float, cutoff_hz: float | None) -> np.ndarray:
    """The sample times low-passed like the speed [s], for differentiating the filtered speed.

    The speed filter works on the sample index, so it takes out the part of a jittered
    signal that is due to the jitter: the filtered speed follows the *regular* time base.
    Differentiated against the raw, jittered times, its every step is off by the jitter
    over the period (12 ms at 10 Hz: 8.5 % of each central difference), and near zero wheel
    power, when coasting, that noise crosses the drive / regen kink and becomes energy
    (+1 % of trip energy on an outside 10 Hz fleet). The same zero-phase filter on the
    times gives that regular base; a regular base, or a ramp, passes unchanged.

    ``cutoff_hz`` is the speed's own (``lowpass_speed_mps`` returns it): a time base
    filtered wider than the speed keeps jitter the speed no longer has (at 10 Hz the
    speed of a noisy log is cut at 0.35 Hz, where 1 Hz was used before). An unfiltered
    speed (``cutoff_hz`` None) goes with the raw times.
    """
    t = np.asarray(t_s, dtype=float)
    if cutoff_hz is None:
        return t.copy()
    out, _ = _lowpass_by_segment(t, segment_id, cutoff_hz, sample_rate_hz)
    for a, b in _segments(segment_id):
        if not np.all(np.diff(out[a:b]) > 0):  # steps near zero, irregular logging: the raw times stand
            out[a:b] = t[a:b]
    return out


def _lowpass_by_segment(x: np.ndarray, segment_id: np.ndarray, cutoff_hz: float, sample_rate_hz: float) -> tuple[np.ndarray, int]:
    """Zero-phase Butterworth low-pass of ``x`` on each segment; (filtered copy, samples filtered).

    A segment under 8 samples is too short to filter meaningfully and is kept as it is.
    """
    sos = _butter_lowpass_sos(FILTER_ORDER, cutoff_hz, sample_rate_hz)
    zi = _sosfilt_zi_cached(FILTER_ORDER, cutoff_hz, sample_rate_hz)
    out = x.copy()
    n_filtered = 0
    for a, b in _segments(segment_id):
        n = b - a
        if n < 8:
            continue
        out[a:b] = _sosfiltfilt_odd(sos, zi, x[a:b], min(3 * (2 * len(sos) + 1), n - 1))
        n_filtered += n
    return out, n_filtered


def _butter_lowpass_sos(order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """``scipy.signal.butter`` low-pass sections, designed once per (order, cut-off, rate).

    Most trips of a fleet share a sample rate; the design is deterministic and
    cost as much as filtering a trip. A copy, so no caller can alter the cached one.
    """
    return _butter_lowpass_sos_cached(order, cutoff_hz, sample_rate_hz).copy()


@functools.lru_cache(maxsize=64)
def _butter_lowpass_sos_cached(order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    return signal.butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")


@functools.lru_cache(maxsize=64)
def _sosfilt_zi_cached(order: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """``scipy.signal.sosfilt_zi`` of the cached design (read-only: callers only multiply it)."""
    zi = signal.sosfilt_zi(_butter_lowpass_sos_cached(order, cutoff_hz, sample_rate_hz))
    zi.setflags(write=False)
    return zi


def _sosfiltfilt_odd(sos: np.ndarray, zi: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """``scipy.signal.sosfiltfilt(sos, x, padlen=padlen)`` for 1-D ``x`` longer than ``padlen`` >= 1.

    The same steps as SciPy 1.17 (odd extension by ``padlen``, forward pass
    from the steady state ``zi * ext[0]``, backward pass from ``zi * y[-1]``,
    extension cut off), with ``sosfilt_zi`` computed once per design instead
    of once per call: the same floating-point operations, so the same bits.
    """
    n = padlen
    ext = np.concatenate((2 * x[0:1] - x[n:0:-1], x, 2 * x[-1:] - x[-2 : -(n + 2) : -1]))
    y, _ = signal.sosfilt(sos, ext, zi=zi * ext[0:1])
    y, _ = signal.sosfilt(sos, y[::-1], zi=zi * y[-1:])
    return y[::-1][n:-n]


def _segments(segment_id: np.ndarray) -> list[tuple[int, int]]:
    seg = np.asarray(segment_id)
    if seg.size == 0:
        return []
    bounds = np.flatnonzero(np.diff(seg)) + 1
    starts = np.concatenate(([0], bounds))
    stops = np.concatenate((bounds, [seg.size]))
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


segments = _segments
__all__ = ["repair_speed", "lowpass_speed_mps", "lowpass_cutoff_hz", "speed_noise_sd_mps", "smooth_time_base_s", "segments", "runs"]


SIGN_FLIP_SHARE = 0.5
"""A speed negative on more than this share of its moving samples is logged with the wrong sign:
reversing is a few metres at walking pace, not most of a trip."""
GPS_CHORD_S = 30.0
"""Window of the GPS travel check: chords between fixes this far apart, long enough that a parked
receiver's few metres of noise add little (4 m a chord against 400 m at 50 km/h)."""
GPS_TRAVEL_MIN_M = 1000.0
SPEED_GPS_SHARE_MIN = 0.2
"""A speed signal covering under this share of the GPS travel is dead, not a tyre (the scale
check takes 0.92-1.08) nor a unit (mph reads 0.62)."""


def flip_inverted_sign(speed_kmh: np.ndarray) -> tuple[np.ndarray, CleaningEvent | None]:
    """A speed logged negative over most of a trip made positive (``speed_sign_flipped``).

    Sample by sample a negative speed is invalid (``repair_speed``); over a whole trip it is a
    channel with its sign inverted: every value was then interpolated from nothing, and a trip
    driven 15.6 km was stored at 0 km.
    """
    v = np.asarray(speed_kmh, dtype=float)
    moving = np.isfinite(v) & (np.abs(v) > 1.0)
    n_neg = int((moving & (v < 0)).sum())
    if not moving.any() or n_neg <= SIGN_FLIP_SHARE * moving.sum():
        return v, None
    share = n_neg / moving.sum()
    return -v, CleaningEvent(
        "speed_sign_flipped", "repaired", n_neg,
        f"speed negative on {100 * share:.0f} % of the moving samples: logged with its sign inverted; made positive",
    )  # fmt: skip


def gps_travel_m(lat_deg: np.ndarray, lon_deg: np.ndarray, t_s: np.ndarray) -> float:
    """Distance the GPS fixes travel [m], as chords between fixes ``GPS_CHORD_S`` apart (0 without fixes)."""
    from pipeline.derive.kinematics import EARTH_RADIUS_M  # (derive.kinematics imports this module)

    ok = np.isfinite(lat_deg) & np.isfinite(lon_deg)
    if ok.sum() < 2:
        return 0.0
    t, lat, lon = t_s[ok], np.radians(lat_deg[ok]), np.radians(lon_deg[ok])
    ends = np.searchsorted(t, np.arange(t[0], t[-1], GPS_CHORD_S), side="left")
    ends = np.unique(np.append(ends, len(t) - 1))
    a, b = ends[:-1], ends[1:]
    # haversine on the sphere the GPS speed check uses
    h = np.sin((lat[b] - lat[a]) / 2) ** 2 + np.cos(lat[a]) * np.cos(lat[b]) * np.sin((lon[b] - lon[a]) / 2) ** 2
    chord = 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0, 1)))
    # a fix that jumps faster than any car (multipath, a corrupt column) travels nothing
    possible = chord <= MAX_SPEED_KMH / 3.6 * np.maximum(t[b] - t[a], 1e-9)
    return float(np.sum(chord[possible]))


def dead_speed_reason(v_mps: np.ndarray, dt_s: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray, t_s: np.ndarray) -> str | None:
    """Why a trip's speed cannot be used, or None: it covers almost nothing of what GPS travels.

    A speed stuck at 0 (a dead sensor or CAN signal) over a trip the GPS sees driven made a 0 km
    trip whose energy the models trained on (held-out error of the vehicle's other trips 0.2 %
    -> 11 %). Without positions nothing can tell a dead speed from a parked car.
    """
    travel = gps_travel_m(lat_deg, lon_deg, t_s)
    covered = float(np.nansum(v_mps * dt_s))
    if travel < GPS_TRAVEL_MIN_M or covered >= SPEED_GPS_SHARE_MIN * travel:
        return None
    return (
        f"the speed signal covers {covered / 1000:.2f} km where the GPS positions travel {travel / 1000:.1f} km: "
        "a dead or disconnected speed channel; without speed the trip's distance, road load and energy per km cannot be known"
    )


HELD_MIN_SAMPLES = 3
HELD_REGULAR_SHARE = 0.6


def update_rate_hz(speed_kmh: np.ndarray, sample_rate_hz: float) -> float:
    """The rate [Hz] the speed signal is updated at: ``sample_rate_hz``, or less where it is held.

    A logger sampling a CAN bus at 10 Hz whose speed message comes at 1 Hz writes each value
    ten times (or, resampled, a straight line between them). Its noise then reads 0 and its
    steps look like 1 s of change in 0.1 s: the 10 Hz filter kept them, and a trial's 10 Hz
    copy of a 1 Hz trip came out 8 % above it in baseline energy (3 % for the straight lines).
    Held: the value (or, for lines, its slope) changes at regular intervals of 3 samples or
    more, 60 % of the intervals within a quarter of their median, among samples above 2 km/h;
    quantised speed changes at irregular intervals and is not taken for held.
    """
    v = np.asarray(speed_kmh, dtype=float)
    if v.size < 50 or sample_rate_hz < 2.0:
        return sample_rate_hz
    moving = np.isfinite(v) & (v > 2.0)
    scale = max(float(np.nanmax(np.abs(v))), 1.0) * 1e-9
    for d in (np.diff(v), np.diff(v, 2)):  # held values; straight lines between them
        knots = np.flatnonzero((np.abs(d) > scale) & moving[: d.size])
        if knots.size < 10:
            continue
        gaps = np.diff(knots)
        gaps = gaps[gaps <= 100]  # a standstill or a steady cruise is no update interval
        if gaps.size < 10:
            continue
        m = float(np.median(gaps))
        if m >= HELD_MIN_SAMPLES and (np.abs(gaps - m) <= 0.25 * m).mean() >= HELD_REGULAR_SHARE:
            return sample_rate_hz / m
    return sample_rate_hz
