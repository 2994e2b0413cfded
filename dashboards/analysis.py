"""Trip-level analysis behind the overview, temperature, surface and style pages.

Pure functions on numpy arrays of per-trip summaries (one value per trip), no
I/O. Consumption is in kWh/100 km throughout. The fits are ordinary least
squares on a handful of columns, solved from the normal equations (``ols``):
X'X is p x p with p <= 16, so 100 k trips cost a few milliseconds, where
statsmodels' SVD-based OLS takes 40-150 ms on this machine's two shared
cores. The tests check every fit against statsmodels' OLS on the same data
(coefficients, HC1 intervals, confidence and prediction bands).

- Style classes: the fleet's PKE terciles (calm / normal / aggressive), the
  one definition every page and the overview filter use.
- ``fit_temperature_curve``: consumption against ambient temperature as a
  restricted (natural) cubic spline, optionally with mean speed as covariate,
  with the 95 % confidence band of the mean and the 95 % prediction band.
- ``surface_effects``: consumption per surface / road condition, raw and
  normalised for speed, climb and temperature.
- ``calmer_style_saving``: what trips above the calm class's median PKE
  would save if driven at it, from the PKE slope of a regression that holds
  speed, temperature and climb fixed.

References
----------
[1] Harrell, F. E. (2015). Regression Modeling Strategies, 2nd ed., Springer,
    sec. 2.4.5 (restricted cubic splines, eq. 2.25; knot quantiles table 2.3).
[2] MacKinnon, J. G., White, H. (1985). Some heteroskedasticity-consistent
    covariance matrix estimators. J. Econometrics 29, 305-325 (HC1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from pipeline.schema import ROAD_CONDITIONS, ROAD_SURFACES

# --- least squares ---------------------------------------------------------


@dataclass(frozen=True)
class OLSFit:
    """An ordinary least-squares fit y = X b + e: coefficients and their covariance.

    ``cov`` is HC1 (heteroskedasticity-consistent [2]) when fitted with
    ``robust=True``, else the classical s^2 (X'X)^-1.
    """

    params: np.ndarray
    cov: np.ndarray
    xtx_inv: np.ndarray
    scale: float  # residual variance s^2 = SSR / (n - p)
    n: int
    df_resid: int
    r_squared: float

    def t_quantile(self, alpha: float = 0.05) -> float:
        return float(stats.t.ppf(1 - alpha / 2, self.df_resid))

    def conf_int(self, alpha: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
        half = self.t_quantile(alpha) * np.sqrt(np.diag(self.cov))
        return self.params - half, self.params + half

    def predict(self, x, alpha: float = 0.05) -> dict[str, np.ndarray]:
        """Mean prediction at the rows of ``x`` with the 95 % band of the mean and of one new observation."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        mean = x @ self.params
        var_mean = np.einsum("ij,jk,ik->i", x, self.cov, x)
        q = self.t_quantile(alpha)
        se, se_obs = np.sqrt(var_mean), np.sqrt(var_mean + self.scale)
        return {
            "mean": mean,
            "mean_low": mean - q * se,
            "mean_high": mean + q * se,
            "obs_low": mean - q * se_obs,
            "obs_high": mean + q * se_obs,
        }


def ols(y, x, robust: bool = False) -> OLSFit | None:
    """OLS from the normal equations, columns scaled to unit RMS first for conditioning; None if X is rank-deficient.

    b = (X'X)^-1 X'y;  classical cov = s^2 (X'X)^-1;  HC1 cov = n/(n-p) (X'X)^-1 X' diag(e^2) X (X'X)^-1 [2].
    """
    y = np.asarray(y, dtype=float)
    x = np.asarray(x, dtype=float)
    n, p = x.shape
    if n <= p:
        return None
    scale_cols = np.sqrt((x * x).mean(axis=0))
    if np.any(scale_cols == 0):
        return None
    xs = x / scale_cols
    xtx = xs.T @ xs
    if np.linalg.matrix_rank(xtx, tol=1e-10 * np.trace(xtx)) < p:
        return None
    xtx_inv_s = np.linalg.inv(xtx)
    bs = xtx_inv_s @ (xs.T @ y)
    resid = y - xs @ bs
    ssr = float(resid @ resid)
    s2 = ssr / (n - p)
    if robust:
        meat = (xs * (resid * resid)[:, None]).T @ xs
        cov_s = n / (n - p) * xtx_inv_s @ meat @ xtx_inv_s
    else:
        cov_s = s2 * xtx_inv_s
    unscale = np.outer(1 / scale_cols, 1 / scale_cols)
    tss = float(((y - y.mean()) ** 2).sum())
    return OLSFit(
        params=bs / scale_cols,
        cov=cov_s * unscale,
        xtx_inv=xtx_inv_s * unscale,
        scale=s2,
        n=n,
        df_resid=n - p,
        r_squared=1 - ssr / tss if tss > 0 else float("nan"),
    )


# --- style classes ---------------------------------------------------------

STYLE_CLASSES = ("calm", "normal", "aggressive")
# fleet PKE terciles: calm <= q(1/3) < normal <= q(2/3) < aggressive
STYLE_CLASS_QUANTILES = (1.0 / 3.0, 2.0 / 3.0)
STYLE_CLASS_LABELS = {
    "calm": "calm (lowest third of fleet PKE)",
    "normal": "normal (middle third)",
    "aggressive": "aggressive (highest third)",
}


@dataclass(frozen=True)
class StyleThresholds:
    """Fleet PKE terciles [m/s^2] that bound the style classes, and the calm class's median PKE [m/s^2]."""

    calm_max_pke_mps2: float | None
    normal_max_pke_mps2: float | None
    calm_median_pke_mps2: float | None
    n_trips: int = 0

    @property
    def available(self) -> bool:
        return self.calm_max_pke_mps2 is not None and self.normal_max_pke_mps2 is not None


def style_pke_bounds(
    thresholds: StyleThresholds, style_class: str | None
) -> tuple[float | None, float | None]:
    """The PKE interval (low, high] [m/s^2] of a style class; (None, None) means no filter.

    >>> style_pke_bounds(StyleThresholds(0.2, 0.3, 0.15), "normal")
    (0.2, 0.3)
    """
    if not style_class:
        return None, None
    if style_class not in STYLE_CLASSES:
        raise ValueError(f"unknown style class {style_class!r}; expected one of {STYLE_CLASSES}")
    if not thresholds.available:
        return None, None
    if style_class == "calm":
        return None, thresholds.calm_max_pke_mps2
    if style_class == "normal":
        return thresholds.calm_max_pke_mps2, thresholds.normal_max_pke_mps2
    return thresholds.normal_max_pke_mps2, None


def classify_style(pke_mps2, thresholds: StyleThresholds) -> np.ndarray:
    """Style class name per trip from its PKE [m/s^2] (same intervals as ``style_pke_bounds``).

    >>> classify_style(np.array([0.1, 0.25, 0.5]), StyleThresholds(0.2, 0.3, 0.15)).tolist()
    ['calm', 'normal', 'aggressive']
    """
    pke = np.asarray(pke_mps2, dtype=float)
    if not thresholds.available:
        return np.full(pke.shape, "unrated", dtype=object)
    out = np.select(
        [pke <= thresholds.calm_max_pke_mps2, pke <= thresholds.normal_max_pke_mps2],
        ["calm", "normal"],
        "aggressive",
    ).astype(object)
    out[~np.isfinite(pke)] = "unrated"
    return out


# --- restricted cubic spline -----------------------------------------------

# Harrell [1] table 2.3: knot quantiles for 3 to 5 knots
SPLINE_KNOT_QUANTILES = {
    3: (0.10, 0.50, 0.90),
    4: (0.05, 0.35, 0.65, 0.95),
    5: (0.05, 0.275, 0.50, 0.725, 0.95),
}


def spline_knots(x, n_knots: int = 5) -> np.ndarray:
    """Knots at Harrell's quantiles of ``x`` [1] (table 2.3); fewer when ``x`` has few distinct values."""
    x = np.asarray(x, dtype=float)
    knots = np.unique(np.quantile(x, SPLINE_KNOT_QUANTILES[n_knots]))
    return knots


def restricted_cubic_spline_basis(x, knots) -> np.ndarray:
    """Columns [x, s_1(x) .. s_{k-2}(x)] of a restricted cubic spline, Harrell [1] eq. 2.25.

    s_j(x) = (x - t_j)+^3 - (x - t_{k-1})+^3 (t_k - t_j)/(t_k - t_{k-1})
             + (x - t_k)+^3 (t_{k-1} - t_j)/(t_k - t_{k-1}),  divided by (t_k - t_1)^2
    so the spline is cubic between the knots and linear beyond the outer ones
    (a natural spline: no wild tails where the data thin out). Below the first
    knot every s_j is 0:

    >>> restricted_cubic_spline_basis(np.array([-5.0]), np.array([0.0, 10.0, 20.0]))
    array([[-5.,  0.]])
    """
    x = np.asarray(x, dtype=float)
    t = np.asarray(knots, dtype=float)
    k = t.size
    cols = [x]
    if k >= 3:
        scale = (t[-1] - t[0]) ** 2

        def pos3(u):
            return np.clip(u, 0.0, None) ** 3

        tail_a = pos3(x - t[-2])
        tail_b = pos3(x - t[-1])
        for j in range(k - 2):
            cols.append(
                (
                    pos3(x - t[j])
                    - tail_a * (t[-1] - t[j]) / (t[-1] - t[-2])
                    + tail_b * (t[-2] - t[j]) / (t[-1] - t[-2])
                )
                / scale
            )
    return np.column_stack(cols)


# --- temperature curve -----------------------------------------------------


@dataclass(frozen=True)
class TemperatureCurve:
    """Fitted consumption [kWh/100 km] on a temperature grid [degC] with 95 % bands.

    ``mean_*``: confidence band of the mean consumption at that temperature;
    ``obs_*``: prediction band of a single trip. With ``speed_adjusted`` the
    curve is for trips at ``at_speed_kmh`` (the selection's mean speed).
    """

    temp_c: np.ndarray
    kwh_per_100km: np.ndarray
    mean_low: np.ndarray
    mean_high: np.ndarray
    obs_low: np.ndarray
    obs_high: np.ndarray
    knots_c: tuple[float, ...]
    n_trips: int
    speed_adjusted: bool
    at_speed_kmh: float | None
    r_squared: float

    @property
    def minimum_temp_c(self) -> float:
        """Temperature of the lowest fitted consumption on the grid [degC]."""
        return float(self.temp_c[int(np.argmin(self.kwh_per_100km))])

    def at(self, temp_c) -> np.ndarray:
        """The fitted curve interpolated at ``temp_c`` [degC] (inside the grid)."""
        return np.interp(temp_c, self.temp_c, self.kwh_per_100km)


MIN_TRIPS_FOR_CURVE = 8


def _temperature_design(temp_c, knots, speed_kmh=None, speed_mean_kmh=None) -> np.ndarray:
    cols = [np.ones(np.size(temp_c)), restricted_cubic_spline_basis(temp_c, knots)]
    if speed_kmh is not None:
        dv = np.asarray(speed_kmh, dtype=float) - speed_mean_kmh
        cols += [dv, dv * dv]
    return np.column_stack(cols)


def fit_temperature_curve(
    temp_c, kwh_per_100km, speed_kmh=None, n_knots: int = 5, n_grid: int = 81
) -> TemperatureCurve | None:
    """OLS of consumption on a restricted cubic spline of temperature (+ speed, speed^2), with 95 % bands.

    Parameters
    ----------
    temp_c : array [degC], mean ambient temperature per trip
    kwh_per_100km : array [kWh/100 km], consumption per trip
    speed_kmh : array [km/h] or None; when given, mean speed and its square
        enter centred on the selection's mean, so the curve is that of a trip
        at the mean speed (winter trips are slower on snow: without it the
        speed effect would leak into the temperature curve)
    n_knots : knots of the spline, at Harrell's quantiles [1]; fewer
        (down to a straight line) when there are few trips

    Returns None with fewer than ``MIN_TRIPS_FOR_CURVE`` trips. The grid spans
    the 1st to 99th percentile of temperature, where the data carry the fit.
    """
    t = np.asarray(temp_c, dtype=float)
    y = np.asarray(kwh_per_100km, dtype=float)
    v = None if speed_kmh is None else np.asarray(speed_kmh, dtype=float)
    ok = (
        np.isfinite(t)
        & np.isfinite(y)
        & (np.ones_like(t, dtype=bool) if v is None else np.isfinite(v))
    )
    t, y, v = t[ok], y[ok], (None if v is None else v[ok])
    n = t.size
    if n < MIN_TRIPS_FOR_CURVE or np.ptp(t) <= 0:
        return None
    # about 10 trips per spline coefficient at the least
    n_knots = int(min(n_knots, max(2, (n // 10) - (2 if v is not None else 0))))
    knots = spline_knots(t, n_knots) if n_knots >= 3 else np.array([t.min(), t.max()])
    v_mean = None if v is None else float(v.mean())
    x = _temperature_design(t, knots, v, v_mean)
    res = ols(y, x)
    if res is None:
        return None
    lo, hi = np.quantile(t, [0.01, 0.99])
    grid = np.linspace(lo, hi, n_grid)
    xg = _temperature_design(grid, knots, None if v is None else np.full(n_grid, v_mean), v_mean)
    pred = res.predict(xg)
    return TemperatureCurve(
        temp_c=grid,
        kwh_per_100km=pred["mean"],
        mean_low=pred["mean_low"],
        mean_high=pred["mean_high"],
        obs_low=pred["obs_low"],
        obs_high=pred["obs_high"],
        knots_c=tuple(float(k) for k in knots),
        n_trips=n,
        speed_adjusted=v is not None,
        at_speed_kmh=v_mean,
        r_squared=float(res.r_squared),
    )


def binned_means(x, y, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean of ``y`` per bin of ``x`` of ``width`` (centres, means, counts): a model-free view of the shape."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return np.array([]), np.array([]), np.array([])
    b = np.floor(x[ok] / width).astype(np.int64)
    b0 = b.min()
    idx = b - b0
    counts = np.bincount(idx)
    sums = np.bincount(idx, weights=y[ok])
    keep = counts > 0
    centres = (np.arange(counts.size) + b0 + 0.5) * width
    return centres[keep], sums[keep] / counts[keep], counts[keep]


# --- surface effects -------------------------------------------------------


@dataclass(frozen=True)
class Effect:
    """One surface's (or condition's) consumption [kWh/100 km] with its 95 % interval."""

    name: str
    raw_kwh_per_100km: float
    raw_low: float
    raw_high: float
    adjusted_kwh_per_100km: float | None
    adjusted_low: float | None
    adjusted_high: float | None
    exposure_km: float  # distance driven on it in the selection


@dataclass(frozen=True)
class SurfaceEffects:
    """Raw and normalised consumption per surface and the road-condition extras [kWh/100 km].

    ``surfaces``: the level of a dry trip driven entirely on that surface
    (raw: shares only; adjusted: at the selection's mean speed, climb and
    temperature). ``conditions``: the extra over a dry road (dry itself 0).
    """

    surfaces: tuple[Effect, ...]
    conditions: tuple[Effect, ...]
    n_trips: int
    adjusted: bool
    note: str
    at_speed_kmh: float
    at_climb_m_per_km: float
    at_temp_c: float | None
    dropped: tuple[str, ...]  # surfaces / conditions not driven in the selection


MIN_TRIPS_FOR_ADJUSTMENT = 30


def _ols_hc1(y, x):
    res = ols(y, x, robust=True)
    if res is None:
        return None
    low, high = res.conf_int(0.05)
    return res.params, low, high


def surface_effects(
    kwh_per_100km,
    surface_share_pct,
    condition_share_pct,
    speed_kmh,
    climb_m_per_km,
    temp_c,
    distance_km,
    pke_mps2,
) -> SurfaceEffects | None:
    """Consumption per surface and condition, raw and normalised for speed, climb, temperature and driving style.

    Model (OLS, HC1 errors [2]), one row per trip:

        y = sum_s b_s f_s + sum_c d_c g_c                       (raw)
        y = sum_s b_s f_s + sum_c d_c g_c + a1 dv + a2 dv^2
            + a3 dclimb + a4 dPKE + spline(T) - spline(T_mean)   (adjusted)

    with f_s the share of the trip's distance on surface s (sum 1, so the
    b_s act as the intercept: b_s is the consumption of a trip 100 % on s),
    g_c the share on wet, snow and ice roads (dry is the reference, d_dry = 0),
    dv = v - v_mean [km/h], dclimb = climb - climb_mean [m/km] and dPKE =
    PKE - PKE_mean [m/s^2]. Adjusted b_s is what a trip on s would use at the
    selection's mean speed, climb, temperature and PKE: the surface's own
    cost, not that of the routes driven there (motorways are fast, cobbles
    are in town where stop-and-go raises PKE).

    Parameters
    ----------
    kwh_per_100km : array (n,) [kWh/100 km]
    surface_share_pct : array (n, 5) [% of distance], columns ROAD_SURFACES
    condition_share_pct : array (n, 4) [% of distance], columns ROAD_CONDITIONS
    speed_kmh, climb_m_per_km, temp_c, distance_km, pke_mps2 : arrays (n,) [km/h], [m/km], [degC], [km], [m/s^2];
        temperature may be NaN (not logged): it then stays out of the model
    """
    y = np.asarray(kwh_per_100km, dtype=float)
    f = np.asarray(surface_share_pct, dtype=float) / 100.0
    g = np.asarray(condition_share_pct, dtype=float) / 100.0
    v = np.asarray(speed_kmh, dtype=float)
    c = np.asarray(climb_m_per_km, dtype=float)
    t = np.asarray(temp_c, dtype=float)
    d = np.asarray(distance_km, dtype=float)
    k = np.asarray(pke_mps2, dtype=float)
    ok = (
        np.isfinite(y)
        & np.isfinite(f).all(axis=1)
        & np.isfinite(g).all(axis=1)
        & np.isfinite(v)
        & np.isfinite(c)
        & np.isfinite(k)
    )
    y, f, g, v, c, t, d, k = y[ok], f[ok], g[ok], v[ok], c[ok], t[ok], d[ok], k[ok]
    n = y.size
    if n < 3:
        return None
    km_surface = (f * d[:, None]).sum(axis=0)
    km_condition = (g * d[:, None]).sum(axis=0)
    # a surface or condition nobody drove on cannot be estimated: leave it out
    s_keep = f.sum(axis=0) > 0
    c_keep = (g.sum(axis=0) > 0) & (np.arange(len(ROAD_CONDITIONS)) > 0)  # dry is the reference
    dropped = tuple(s for s, k in zip(ROAD_SURFACES, s_keep, strict=True) if not k) + tuple(
        cn for cn, k in zip(ROAD_CONDITIONS[1:], c_keep[1:], strict=True) if not k
    )
    base = np.column_stack([f[:, s_keep], g[:, c_keep]])
    n_s = int(s_keep.sum())
    raw = _ols_hc1(y, base)
    if raw is None:
        return None
    raw_b, raw_lo, raw_hi = raw

    v_mean, c_mean = float(v.mean()), float(c.mean())
    t_ok = np.isfinite(t)
    use_t = bool(t_ok.all()) and np.ptp(t) > 0
    covariates = [v - v_mean, (v - v_mean) ** 2, c - c_mean, k - k.mean()]
    t_mean = None
    if use_t:
        t_mean = float(t.mean())
        n_knots = 4 if n >= 200 else 2
        knots = spline_knots(t, n_knots) if n_knots >= 3 else np.array([t.min(), t.max()])
        spline = restricted_cubic_spline_basis(t, knots)
        covariates += list((spline - restricted_cubic_spline_basis(np.array([t_mean]), knots)).T)
    x = np.column_stack([base, *covariates])
    adj = _ols_hc1(y, x) if n >= max(MIN_TRIPS_FOR_ADJUSTMENT, 3 * x.shape[1]) else None
    adjusted = adj is not None
    if adjusted:
        adj_b, adj_lo, adj_hi = adj
        note = (
            f"adjusted to {v_mean:.0f} km/h, {c_mean:.1f} m climb per km, PKE {k.mean():.2f} m/s²"
            + (
                f" and {t_mean:.1f} °C"
                if use_t
                else " (temperature not logged on every trip: not adjusted for it)"
            )
        )
    else:
        note = f"too few trips ({n}) to normalise for speed, climb, temperature and style; raw figures only"

    def effects(names, keep, offset, km, reference=None):
        out = []
        j = offset
        for name, k, km_i in zip(names, keep, km, strict=True):
            if name == reference:
                out.append(
                    Effect(
                        name,
                        0.0,
                        0.0,
                        0.0,
                        0.0 if adjusted else None,
                        0.0 if adjusted else None,
                        0.0 if adjusted else None,
                        float(km_i),
                    )
                )
                continue
            if not k:
                continue
            out.append(
                Effect(
                    name,
                    float(raw_b[j]),
                    float(raw_lo[j]),
                    float(raw_hi[j]),
                    float(adj_b[j]) if adjusted else None,
                    float(adj_lo[j]) if adjusted else None,
                    float(adj_hi[j]) if adjusted else None,
                    float(km_i),
                )
            )
            j += 1
        return tuple(out)

    return SurfaceEffects(
        surfaces=effects(ROAD_SURFACES, s_keep, 0, km_surface),
        conditions=effects(ROAD_CONDITIONS, c_keep, n_s, km_condition, reference="dry"),
        n_trips=n,
        adjusted=adjusted,
        note=note,
        at_speed_kmh=v_mean,
        at_climb_m_per_km=c_mean,
        at_temp_c=t_mean,
        dropped=dropped,
    )


# --- calmer driving --------------------------------------------------------


@dataclass(frozen=True)
class CalmerStyleSaving:
    """What driving the trips above the calm median PKE at it would save.

    ``slope``: consumption per unit PKE at fixed speed, temperature and climb
    [kWh/100 km per m/s^2]; savings [kWh/100 km over the selection's distance,
    kWh per year for the selection's vehicles], each with its 95 % interval
    (the saving is linear in the slope, so its interval is the slope's, scaled).
    """

    slope_kwh_per_100km_per_mps2: float
    slope_low: float
    slope_high: float
    target_pke_mps2: float
    n_trips_fit: int
    n_trips_above: int
    distance_km: float
    consumption_kwh_per_100km: float  # measured, distance-weighted over the fit trips
    saving_kwh_per_100km: float
    saving_low: float
    saving_high: float
    saving_kwh_per_year: float
    saving_year_low: float
    saving_year_high: float
    days_span: float

    @property
    def saving_pct(self) -> float:
        return (
            100.0 * self.saving_kwh_per_100km / self.consumption_kwh_per_100km
            if self.consumption_kwh_per_100km
            else float("nan")
        )


MIN_TRIPS_FOR_SAVING = 20


def calmer_style_saving(
    kwh_per_100km,
    pke_mps2,
    speed_kmh,
    temp_c,
    climb_m_per_km,
    distance_km,
    start_day,
    target_pke_mps2: float,
) -> CalmerStyleSaving | None:
    """Predicted saving if every trip above ``target_pke_mps2`` were driven at it.

    Model (OLS, HC1 [2]) on the trips with consumption:

        y = a + b PKE + a1 dv + a2 dv^2 + spline(T) + a3 climb

    Saving of trip i [kWh] = b (PKE_i - PKE_target)+ d_i / 100, over every
    selected trip with a PKE (with or without battery data: the saving is a
    model figure). Per 100 km: the sum over the selection's distance; per
    year: the sum scaled by 365.25 / the days the selection spans.

    Parameters
    ----------
    kwh_per_100km : array [kWh/100 km], NaN for trips without battery data
    pke_mps2 : array [m/s^2], positive kinetic energy per distance
    speed_kmh, temp_c, climb_m_per_km, distance_km : arrays [km/h], [degC], [m/km], [km]
    start_day : array [days], trip start (any origin)
    target_pke_mps2 : the calm class's median PKE [m/s^2]

    Example: slope 15 kWh/100 km per m/s^2, one 100 km trip at PKE 0.4 and a
    target of 0.2 save 15 * 0.2 * 100 / 100 = 3 kWh, i.e. 3 kWh/100 km.
    """
    y = np.asarray(kwh_per_100km, dtype=float)
    p = np.asarray(pke_mps2, dtype=float)
    v = np.asarray(speed_kmh, dtype=float)
    t = np.asarray(temp_c, dtype=float)
    c = np.asarray(climb_m_per_km, dtype=float)
    d = np.asarray(distance_km, dtype=float)
    day = np.asarray(start_day, dtype=float)
    usable = np.isfinite(p) & np.isfinite(d) & (d > 0)
    fit_rows = usable & np.isfinite(y) & np.isfinite(v) & np.isfinite(c)
    use_t = bool(np.isfinite(t[fit_rows]).all()) if fit_rows.any() else False
    n = int(fit_rows.sum())
    if n < MIN_TRIPS_FOR_SAVING or np.ptp(p[fit_rows]) <= 0:
        return None
    yf, pf, vf, cf, tf = y[fit_rows], p[fit_rows], v[fit_rows], c[fit_rows], t[fit_rows]
    dv = vf - vf.mean()
    cols = [np.ones(n), pf, dv, dv * dv, cf]
    if use_t and np.ptp(tf) > 0:
        knots = spline_knots(tf, 4) if n >= 200 else np.array([tf.min(), tf.max()])
        cols.append(restricted_cubic_spline_basis(tf, knots))
    x = np.column_stack(cols)
    fit = _ols_hc1(yf, x) if n >= 3 * x.shape[1] else None
    if fit is None:  # too few trips or collinear covariates: PKE alone
        fit = _ols_hc1(yf, np.column_stack([np.ones(n), pf]))
    if fit is None:
        return None
    b, lo, hi = fit
    slope, slope_lo, slope_hi = float(b[1]), float(lo[1]), float(hi[1])
    excess = np.clip(p[usable] - target_pke_mps2, 0.0, None)
    excess_km = float((excess * d[usable]).sum())  # [m/s^2 km]
    distance = float(d[usable].sum())
    per_100km = 100.0 * excess_km / distance  # [m/s^2], distance-weighted excess PKE
    days = float(np.ptp(day[usable])) + 1.0 if np.isfinite(day[usable]).all() else float("nan")
    per_year = excess_km / 100.0 * 365.25 / days  # [m/s^2 * 100 km per year]
    consumption = float(100.0 * (yf * d[fit_rows] / 100.0).sum() / d[fit_rows].sum())
    return CalmerStyleSaving(
        slope_kwh_per_100km_per_mps2=slope,
        slope_low=slope_lo,
        slope_high=slope_hi,
        target_pke_mps2=float(target_pke_mps2),
        n_trips_fit=n,
        n_trips_above=int((excess > 0).sum()),
        distance_km=distance,
        consumption_kwh_per_100km=consumption,
        saving_kwh_per_100km=slope * per_100km / 100.0,
        saving_low=slope_lo * per_100km / 100.0,
        saving_high=slope_hi * per_100km / 100.0,
        saving_kwh_per_year=slope * per_year,
        saving_year_low=slope_lo * per_year,
        saving_year_high=slope_hi * per_year,
        days_span=days,
    )
