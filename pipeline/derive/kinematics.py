"""Time steps, travelled distance and acceleration, per segment."""

from __future__ import annotations

import numpy as np

from pipeline.clean.speed import segments


def integration_steps_s(t_s: np.ndarray, segment_id: np.ndarray) -> np.ndarray:
    """Forward step dt_i = t_{i+1} - t_i [s], 0 at the last sample of each segment.

    Energy and distance are sums of value_i * dt_i, so nothing is integrated
    across a gap.
    """
    t = np.asarray(t_s, float)
    dt = np.zeros_like(t)
    for a, b in segments(segment_id):
        dt[a : b - 1] = np.diff(t[a:b])
    return dt


def distance_m(speed_mps: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
    """Cumulative distance [m] by the trapezoid rule, d_{i+1} = d_i + (v_i + v_{i+1}) / 2 dt_i."""
    v = np.asarray(speed_mps, float)
    step = 0.5 * (v[:-1] + v[1:]) * dt_s[:-1]
    return np.concatenate(([0.0], np.cumsum(step)))


def acceleration_mps2(speed_mps: np.ndarray, t_s: np.ndarray, segment_id: np.ndarray) -> np.ndarray:
    """a = dv/dt [m/s^2] by central differences on the filtered speed, per segment."""
    v = np.asarray(speed_mps, float)
    t = np.asarray(t_s, float)
    a = np.zeros_like(v)
    for s, e in segments(segment_id):
        if e - s >= 2:
            a[s:e] = np.gradient(v[s:e], t[s:e])
    return a


def heading_deg(lat_deg: np.ndarray, lon_deg: np.ndarray, distance_m_: np.ndarray, min_step_m: float = 10.0) -> np.ndarray:
    """Course over ground [deg, 0 = north, clockwise] from positions at least ``min_step_m`` apart.

    Each sample takes the bearing from the last position at least
    ``min_step_m`` of travel behind it to the next one as far ahead, so GPS
    jitter while crawling does not spin the heading. NaN where unknown.
    """
    lat = np.radians(np.asarray(lat_deg, float))
    lon = np.radians(np.asarray(lon_deg, float))
    d = np.asarray(distance_m_, float)
    n = d.size
    out = np.full(n, np.nan)
    if n < 2 or not np.isfinite(lat).any():
        return out
    back = np.clip(np.searchsorted(d, d - min_step_m, side="right") - 1, 0, n - 1)
    ahead = np.clip(np.searchsorted(d, d + min_step_m, side="left"), 0, n - 1)
    p1, p2 = lat[back], lat[ahead]
    dl = lon[ahead] - lon[back]
    y = np.sin(dl) * np.cos(p2)
    x = np.cos(p1) * np.sin(p2) - np.sin(p1) * np.cos(p2) * np.cos(dl)
    brg = (np.degrees(np.arctan2(y, x)) + 360.0) % 360.0
    ok = np.isfinite(brg) & (d[ahead] - d[back] >= min_step_m)
    out[ok] = brg[ok]
    return out


EARTH_RADIUS_M = 6_371_008.8
SPEED_SCALE_WINDOW_S = 10.0
"""GPS chords over this long: GPS position noise (a few metres) is small against 100-300 m of
travel, and a road's curvature over it costs well under 1 % (straight windows only, below)."""
SPEED_SCALE_STEP_S = 2.0
SPEED_SCALE_STRAIGHT = 0.995
"""A window counts when its chord is at least this share of the path through its 2 s points:
curves and jittery positions make the chord shorter than the road."""
SPEED_SCALE_MIN_TRAVEL_M = 50.0
SPEED_SCALE_MIN_WINDOWS = 30
SPEED_SCALE_MAX_WINDOW_ERROR = 0.5
"""A window whose chord/travel is more than this share off the trip's median is a held, frozen or
jumping position, and is left out (a receiver holding its fix between updates of 1-2 s puts honest
windows 20-30 % off, both ways: MOTIVES)."""
SPEED_SCALE_MAX_CORRECTION = 0.08
"""Beyond this a mismatch is no tyre radius (a worn, soft or non-standard tyre is a few % off)."""
SPEED_SCALE_TOLERANCE = 0.01
"""Scale errors below this are left alone: on four simulators' fleets with exact speed the trips'
estimates (30 windows or more) stay within 0.6 % of 1 (curvature, GPS noise and quantised speed),
so a smaller "correction" would as likely add an error as remove one."""


def _wrap_rad(dlon: np.ndarray) -> np.ndarray:
    """A longitude difference [rad] into [-pi, pi): across the +-180 deg meridian."""
    return (dlon + np.pi) % (2.0 * np.pi) - np.pi


def gps_speed_scale(t_s: np.ndarray, speed_mps: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray, segment_id: np.ndarray) -> tuple[float, int]:
    """(GPS distance / integrated speed, windows used) over straight, moving 10 s windows; see ``gps_speed_windows``.

    >>> t = np.arange(0.0, 600.0)
    >>> lat = 48.0 + np.arange(600.0) * 15.0 / 111_195.0  # due north at 15 m/s
    >>> r, n = gps_speed_scale(t, np.full(600, 15.0 / 1.02), lat, np.full(600, 11.0), np.zeros(600, int))
    >>> round(r, 3), n
    (1.02, 59)
    """
    chord, travel, n = gps_speed_windows(t_s, speed_mps, lat_deg, lon_deg, segment_id)
    return (chord / travel if n else float("nan")), n


def gps_speed_windows(t_s: np.ndarray, speed_mps: np.ndarray, lat_deg: np.ndarray, lon_deg: np.ndarray, segment_id: np.ndarray) -> tuple[float, float, int]:
    """(summed GPS chord [m], summed integrated speed [m], windows used) over straight, moving 10 s windows.

    A wheel-speed signal is only as right as the tyre radius the vehicle assumes: worn,
    under-inflated or non-standard tyres put every speed, distance and road-load power off
    by the same factor (real MOTIVES logs: GPS travels 1.4-1.7 % further than the speed
    says on every trip). GPS positions are an independent measure of distance. Each
    segment is cut into consecutive windows of ``SPEED_SCALE_WINDOW_S``; a window is used
    when every position in it is known, it covers ``SPEED_SCALE_MIN_TRAVEL_M`` and it is
    straight (``SPEED_SCALE_STRAIGHT``). The sums, not their ratio, are returned so that the
    windows of several trips of one vehicle can be pooled (``pipeline.models.speed_scale``).
    (0, 0, 0) with no usable window.
    """
    t = np.asarray(t_s, float)
    v = np.asarray(speed_mps, float)
    la, lo = np.radians(np.asarray(lat_deg, float)), np.radians(np.asarray(lon_deg, float))
    chords, travels = [], []
    for a, b in segments(segment_id):
        tt, vv, x, y = t[a:b], v[a:b], la[a:b], lo[a:b]
        if tt.size < 3 or tt[-1] - tt[0] < SPEED_SCALE_WINDOW_S:
            continue
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tt))))
        missing = np.concatenate(([0], np.cumsum(~(np.isfinite(x) & np.isfinite(y)))))
        k = np.unique(np.searchsorted(tt, np.arange(tt[0], tt[-1], SPEED_SCALE_STEP_S)))
        per = int(round(SPEED_SCALE_WINDOW_S / SPEED_SCALE_STEP_S))
        nw = (k.size - 1) // per
        if nw < 1:
            continue
        idx = k[: nw * per + 1]
        win = np.stack([idx[j : j + nw * per : per] for j in range(per + 1)], axis=1)  # (nw, per + 1)
        known = (missing[win[:, -1] + 1] - missing[win[:, 0]]) == 0
        xs, ys = x[win], y[win]
        with np.errstate(invalid="ignore"):
            steps = EARTH_RADIUS_M * np.hypot(np.diff(xs, axis=1), _wrap_rad(np.diff(ys, axis=1)) * np.cos(0.5 * (xs[:, 1:] + xs[:, :-1])))
            chord = EARTH_RADIUS_M * np.hypot(xs[:, -1] - xs[:, 0], _wrap_rad(ys[:, -1] - ys[:, 0]) * np.cos(0.5 * (xs[:, -1] + xs[:, 0])))
            path = steps.sum(axis=1)
            travel = cum[win[:, -1]] - cum[win[:, 0]]
            use = known & (travel >= SPEED_SCALE_MIN_TRAVEL_M) & (path > 0) & (chord >= SPEED_SCALE_STRAIGHT * path)
        chords.append(chord[use])
        travels.append(travel[use])
    if not chords or not sum(c.size for c in chords):
        return 0.0, 0.0, 0
    chord, travel = np.concatenate(chords), np.concatenate(travels)
    # A window far off the trip's own ratio is a held, frozen or jumping position, not the
    # speed's scale; the ratio of sums over the rest keeps GPS noise's telescoping.
    ratio = chord / travel
    keep = np.abs(ratio - np.median(ratio)) <= SPEED_SCALE_MAX_WINDOW_ERROR * np.median(ratio)
    return float(chord[keep].sum()), float(travel[keep].sum()), int(keep.sum())
