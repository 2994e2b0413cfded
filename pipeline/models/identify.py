"""Gray-box identification of a vehicle's baseline parameters from its trips (seed 002).

Seed 002 identifies CdA, Cr, converter efficiency and motor constant of an
eco-taxi by prediction-error minimisation of measured current against the
longitudinal model (002 eqs. (11)-(15)). Here the prediction error is the
measured battery power (V I) against the baseline model
(``pipeline.models.baseline``), and the free parameters are whichever of
mass, Cr, CdA, traction and regen efficiency and constant auxiliary power the
vehicle table leaves blank (or all of them, to check the table).

- The error is an energy balance on blocks (``BLOCK_S`` seconds of one
  segment): the battery energy the block drew in traction times eta_drive,
  plus the energy it took back in regen divided by eta_regen, must equal
  the wheel work Cr X + CdA Y + m g dh + m d(v^2)/2, where X and Y are the
  rolling and aerodynamic integrals and dh is the block's altitude change.
  Two choices make this robust to GPS altitude noise, which is the largest
  error in the inputs (grade RMSE near 1 pp at 1 Hz):
  the climb enters only through the altitude change of the smoothed profile
  over the block (its noise does not grow with the block), never through a
  per-sample grade; and whether a sample was in traction or regen is read
  off the measured battery power (P - P_aux >= 0) rather than off the
  modelled wheel power, whose noise would otherwise bias the efficiencies
  (tried: Cr came out 12-20 % high on the synthetic fleet that way).
- Bounded nonlinear least squares (``scipy.optimize.least_squares``); the
  covariance comes from statsmodels OLS of the block residuals on the
  Jacobian at the optimum (the Gauss-Newton linearisation), with HAC
  (Newey-West) errors because neighbouring blocks share road and driver.
- Parameters the data cannot separate (|correlation| > 0.95, e.g. Cr and CdA
  when every block is driven at the same speed) are reported in ``warnings``
  rather than trusted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import statsmodels.api as sm
from scipy.ndimage import uniform_filter1d
from scipy.optimize import least_squares

from pipeline.constants import AIR_DENSITY_BASELINE_KG_M3, GRAVITY_MPS2
from pipeline.models.baseline import PARAMETER_NAMES, STARTING_VALUES, VehicleParameters
from pipeline.models.road_load import grade_angle_rad

BLOCK_S = 45.0
"""Block length [s] of the energy balance: long enough that the altitude error at its ends is
small against the climb inside, short enough to keep thousands of blocks per vehicle.
Chosen on synthetic fleets (seeds 2 and 5): at 30 s the efficiencies scattered past 2 points."""
BOUNDS = {
    "mass_kg": (300.0, 40_000.0),
    "rolling_coefficient": (0.002, 0.05),
    "drag_area_m2": (0.1, 6.0),
    "drivetrain_efficiency": (0.5, 1.0),
    "regen_efficiency": (0.0, 1.0),
    "auxiliary_power_w": (0.0, 15_000.0),
}
CONFOUNDED_CORRELATION = 0.95
STANDING_MPS = 0.2
SIGN_SMOOTH_SAMPLES = 1
MIN_BLOCKS = 30


@dataclass(frozen=True)
class IdentificationResult:
    """Identified baseline parameters of one vehicle with 95 % intervals."""

    vehicle_id: str
    parameters: VehicleParameters
    free: tuple[str, ...]
    intervals: dict  # name -> (low, high), for the free parameters
    stderr: dict  # name -> standard error
    correlation: dict  # (a, b) -> correlation of the estimates, free pairs
    n_samples: int
    n_blocks: int
    n_trips: int
    block_rmse_w: float
    warnings: tuple[str, ...]


def block_index(trip_index: np.ndarray, segment_id: np.ndarray, elapsed_s: np.ndarray, block_s: float = BLOCK_S) -> np.ndarray:
    """Block id per sample: consecutive ``block_s`` stretches of one trip segment."""
    t = np.asarray(elapsed_s, float)
    key = np.asarray(trip_index, np.int64) * 100_000 + np.asarray(segment_id, np.int64) * 10_000 + np.floor(t / block_s).astype(np.int64) % 10_000
    _, inv = np.unique(key, return_inverse=True)
    return inv


def block_mean(values: np.ndarray, blocks: np.ndarray, weights: np.ndarray, n_blocks: int) -> np.ndarray:
    """Time-weighted mean of ``values`` per block."""
    w = np.bincount(blocks, weights=weights, minlength=n_blocks)
    s = np.bincount(blocks, weights=np.asarray(values) * weights, minlength=n_blocks)
    with np.errstate(invalid="ignore", divide="ignore"):
        return s / w


def logged_aux_mean_w(logged_aux_w: np.ndarray | None, dt_s: np.ndarray) -> float:
    """Time-weighted mean [W] of the logged auxiliary power over the samples that log it; 0 without a log.

    >>> logged_aux_mean_w(np.array([300.0, np.nan, 500.0]), np.array([1.0, 1.0, 3.0]))
    450.0
    """
    if logged_aux_w is None:
        return 0.0
    a = np.asarray(logged_aux_w, float)
    w = np.where(np.isfinite(a), np.asarray(dt_s, float), 0.0)
    return float(np.sum(np.nan_to_num(a) * w) / np.sum(w)) if w.sum() > 0 else 0.0


def identify_vehicle(
    vehicle_id: str,
    speed_mps: np.ndarray,
    grade_pct: np.ndarray,
    altitude_smooth_m: np.ndarray,
    battery_power_w: np.ndarray,
    dt_s: np.ndarray,
    blocks: np.ndarray,
    known: dict[str, float | None],
    n_trips: int,
    free: tuple[str, ...] | None = None,
    logged_aux_w: np.ndarray | None = None,
    bounds: dict[str, tuple[float, float]] | None = None,
) -> IdentificationResult:
    """Identify the parameters that ``known`` leaves as None (or ``free``, if given).

    ``auxiliary_power_w``, known or identified, is always the baseline's
    P_aux: the whole constant auxiliary load (physics_catalogue.md; the
    vehicle table's ``auxiliary_power_w`` is the "nominal constant load",
    trip_log_format.md). ``logged_aux_w``, where a logger measures the
    auxiliary (HVAC) power, is a measured part of that load: it is taken out
    of the battery power before the balance, and its time-weighted mean
    ``a_mean`` over these samples is put back into the constant, so the
    balance is solved for the remainder r = P_aux - a_mean (electronics,
    pumps). Identified, r is bounded below by 0 (the whole load is at least
    the logged part) and the returned P_aux is r + a_mean; known (from the
    table), r is P_aux - a_mean, so the known load is counted once and only
    the logged load's departure from its mean is used (counting it on top of
    the table's whole load put 320 W twice into a van's balance: eta_drive
    0.871 and eta_regen 0.772 against the true 0.865 and 0.738). Samples
    where the log is null take the mean: no departure is known there.
    ``bounds`` overrides entries of ``BOUNDS`` (e.g. a curb mass as the lower
    bound of the mass moved).

    Needs per-sample arrays of one vehicle's trips with battery data, in trip
    and time order; ``dt_s`` is 0 at the end of each segment (so increments
    never cross a gap or a trip boundary) and ``blocks`` comes from
    ``block_index``. Samples with null power must carry ``dt_s`` = 0.
    """
    names = tuple(n for n in PARAMETER_NAMES if known.get(n) is None) if free is None else tuple(free)
    fixed = {n: known[n] for n in PARAMETER_NAMES if n not in names}
    if any(v is None for v in fixed.values()):
        raise ValueError(f"{vehicle_id}: parameters {sorted(k for k, v in fixed.items() if v is None)} are neither known nor free")
    v = np.asarray(speed_mps, float)
    w = np.asarray(dt_s, float)
    z = np.nan_to_num(np.asarray(altitude_smooth_m, float))
    p_meas = np.nan_to_num(np.asarray(battery_power_w, float))
    aux_mean_w = logged_aux_mean_w(logged_aux_w, w)
    if aux_mean_w:
        a = np.asarray(logged_aux_w, float)
        p_meas = p_meas - np.where(np.isfinite(a), a, aux_mean_w)
    # From here on auxiliary_power_w is the remainder beyond the logged load (the whole load
    # without a log); the whole load is restored on the way out (``whole``).
    if "auxiliary_power_w" in fixed:
        fixed["auxiliary_power_w"] = fixed["auxiliary_power_w"] - aux_mean_w
    cos_a = np.cos(grade_angle_rad(np.nan_to_num(grade_pct)))
    n_blocks = int(blocks.max()) + 1 if blocks.size else 0
    step = w > 0  # sample i integrates to sample i + 1 of the same segment

    def per_block(x):
        return np.bincount(blocks, weights=x, minlength=n_blocks)

    # Forward increments to the next sample, zero where the step is zero (segment ends).
    nxt = np.minimum(np.arange(v.size) + 1, v.size - 1)
    dz = np.where(step, z[nxt] - z, 0.0)
    dv2 = np.where(step, v[nxt] ** 2 - v**2, 0.0)
    rolling_x = per_block(GRAVITY_MPS2 * cos_a * v * w)  # x m Cr
    aero_y = per_block(0.5 * AIR_DENSITY_BASELINE_KG_M3 * v**3 * w)  # x CdA
    climb = per_block(GRAVITY_MPS2 * dz + 0.5 * dv2)  # x m
    duration = per_block(w)
    usable = duration > 0.5 * BLOCK_S
    warnings: list[str] = []

    def params_of(theta) -> VehicleParameters:
        return VehicleParameters(**{**fixed, **dict(zip(names, theta, strict=True))})

    # At a standstill the wheels do no work: the battery feeds only the auxiliaries,
    # and those samples are kept out of the traction/regen split, where their
    # measurement noise around zero would bias the efficiencies.
    standing = v < STANDING_MPS
    moving_w = np.where(standing, 0.0, w)
    standing_t = per_block(np.where(standing, w, 0.0))
    standing_e = per_block(np.where(standing, p_meas * w, 0.0))
    # Traction or regen by the sign of the measured power net of auxiliaries, smoothed
    # over about a second so noise near zero does not flip it sample by sample.
    p_sign = uniform_filter1d(p_meas, size=SIGN_SMOOTH_SAMPLES, mode="nearest")

    def residual(theta):
        p = params_of(theta)
        net = p_meas - p.auxiliary_power_w
        traction = p_sign - p.auxiliary_power_w >= 0.0
        wheel_from_battery = per_block(np.where(traction, net * p.drivetrain_efficiency, net / max(p.regen_efficiency, 1e-3)) * moving_w)
        wheel_from_physics = p.mass_kg * p.rolling_coefficient * rolling_x + p.drag_area_m2 * aero_y + p.mass_kg * climb
        moving_part = (wheel_from_battery - wheel_from_physics) / np.maximum(duration, 1e-9)
        standing_part = (standing_e - p.auxiliary_power_w * standing_t) / np.maximum(duration, 1e-9)
        return np.concatenate([moving_part[usable], standing_part[usable & (standing_t > 0)]])

    def block_rmse(theta) -> float:
        return float(np.sqrt(np.mean(residual(theta) ** 2)))

    def whole(values: dict) -> dict:
        return {**values, "auxiliary_power_w": values["auxiliary_power_w"] + aux_mean_w}

    if not names:
        p = VehicleParameters(**whole(fixed), source=dict.fromkeys(PARAMETER_NAMES, "vehicle_table"))
        return IdentificationResult(vehicle_id, p, (), {}, {}, {}, v.size, int(usable.sum()), n_trips, block_rmse(np.array([])), ())
    need = max(MIN_BLOCKS, 5 * len(names))
    if usable.sum() < need:
        raise ValueError(f"{vehicle_id}: only {int(usable.sum())} blocks of {BLOCK_S:g} s with battery data; need {need} to identify {', '.join(names)}")

    x0 = np.array([STARTING_VALUES[n] for n in names])
    limits = {**BOUNDS, **(bounds or {})}
    lo = np.array([limits[n][0] for n in names])
    hi = np.array([limits[n][1] for n in names])
    x0 = np.clip(x0, lo, hi)
    fit = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac", method="trf")
    theta = fit.x

    # Covariance: OLS of the residual on the Jacobian at the optimum (the Gauss-Newton
    # step, ~0), HAC errors because neighbouring blocks share road and driver.
    ols = sm.OLS(-fit.fun, fit.jac).fit(cov_type="HAC", cov_kwds={"maxlags": 5})
    cov = np.asarray(ols.cov_params())
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    ci = np.asarray(ols.conf_int(alpha=0.05))
    # Centred on the estimate: theta + the step's interval is the same at an interior optimum (the
    # step is ~0), but with a parameter at its bound the step points past it for every correlated
    # parameter, and the intervals excluded their own estimates (an outside truck: CdA 6.0 at its
    # bound with [6.30, 6.91], Cr 0.00852 with [0.00585, 0.00781]). Clipped to the bounds.
    half = 0.5 * (ci[:, 1] - ci[:, 0])
    shift = {"auxiliary_power_w": aux_mean_w}  # the remainder's interval, moved to the whole load's
    intervals = {n: (float(max(lo[i], theta[i] - half[i])) + shift.get(n, 0.0), float(min(hi[i], theta[i] + half[i])) + shift.get(n, 0.0)) for i, n in enumerate(names)}
    corr = {}
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = cov[i, j] / (se[i] * se[j]) if se[i] > 0 and se[j] > 0 else 0.0
            corr[(names[i], names[j])] = float(c)
            if abs(c) > CONFOUNDED_CORRELATION:
                warnings.append(f"the data cannot separate {names[i]} from {names[j]} (estimates correlated {c:+.2f}); treat both with care")
    for i, n in enumerate(names):
        if np.isclose(theta[i], lo[i], rtol=1e-3) or np.isclose(theta[i], hi[i], rtol=1e-3):
            at = 0.0 if abs(theta[i]) < 1e-9 else theta[i]  # (a bound of 0 comes back as solver noise, 1.6e-13 W)
            if n == "auxiliary_power_w" and aux_mean_w and at == 0.0:
                # No constant load beyond the logged one is a physical answer, not a failure (a
                # trial's SUV: "stopped at its bound 0 ... cannot explain" beside a stored 247.05 W,
                # the true 247 W, all of it logged).
                warnings.append(f"auxiliary_power_w is the logged auxiliary load's mean {aux_mean_w:.4g} W: no constant load beyond it")
                continue
            warnings.append(f"{n} stopped at its bound {at + shift.get(n, 0.0):.4g}: the baseline cannot explain the data with a physical value")
    moving = v > 1.0
    if moving.any() and {"rolling_coefficient", "drag_area_m2"} <= set(names):
        p10, p90 = np.percentile(v[moving] * 3.6, [10, 90])
        if p90 - p10 < 20.0:
            warnings.append(f"little speed variety (10-90 % of moving speed {p10:.0f}-{p90:.0f} km/h): rolling and aerodynamic resistance are hard to tell apart")

    p = VehicleParameters(**whole(params_of(theta).as_dict()), source={**dict.fromkeys(fixed, "vehicle_table"), **dict.fromkeys(names, "identified")})
    return IdentificationResult(
        vehicle_id, p, names, intervals, {n: float(se[i]) for i, n in enumerate(names)}, corr,
        int(v.size), int(usable.sum()), n_trips, float(np.sqrt(np.mean(fit.fun**2))), tuple(warnings),
    )
