"""1-RC equivalent-circuit pack model and its identification from logged V, I and SOC.

The circuit is the one of seed 000 sec. II.C, Fig. 3: an open-circuit voltage
source Voc(SOC) (seed 000 eqs. (11), (15)), an ohmic resistor R0 and one
parallel R1-C1 branch in series. With ``+`` current = discharge,

    V_terminal = Voc(SOC) - R0 I - V1                      seed 000 eq. (14)
    dV1/dt     = -V1 / tau + I / C1,   tau = R1 C1           seed 000 eq. (13)

The RC branch is integrated exactly under a zero-order hold on the current
(I held from sample k to k+1):

    V1[k+1] = V1[k] exp(-dt_k / tau) + R1 (1 - exp(-dt_k / tau)) I[k]

All functions are pure and in SI (SOC in percent, as in the contract column
``soc_pct``; Voc coefficients ascend in the SOC *fraction* s = SOC / 100, as in
``pipeline/simulate/battery.py``). Identification (:func:`identify_battery`)
profiles tau over a grid: for a fixed tau the model is linear in the Voc
coefficients, R0 and R1, solved by bounded least squares (R0, R1 >= 0).

Pack efficiency follows seed 004 (tables 2-3, "round trip battery efficiency"):
see :func:`battery_efficiency`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear, minimize_scalar
from scipy.signal import lfilter

SECONDS_PER_HOUR = 3600.0
J_PER_KWH = 3.6e6

SEED_000_CELL_OCV_COEFFICIENTS_V: tuple[float, ...] = (
    3.889, 0.2454, -0.0582, -0.3701, 0.5634, 0.9252, -0.6813, -0.8228, 0.2381, 0.2456,
)  # fmt: skip
"""Cell Voc(s) of seed 000 eq. (15), ascending powers of s; 3.889 V at s = 0, 4.174 V at s = 1.

The paper does not say whether its SOC is a fraction; read as a fraction the curve
is increasing on [0, 1] (checked on a 201-point grid), which is why it is taken so.
"""

SEED_001_RESISTANCE_COEFFICIENTS: tuple[float, ...] = (0.41, -3.7e-3, 2.04e-5, -3.84e-7)
"""R(|I|) of the TU/e Lupo EL pack, seed 001 eq. (21): ascending powers of |I| [A], R in ohm."""

DEFAULT_TAU_GRID_S: tuple[float, ...] = tuple(float(t) for t in np.geomspace(5.0, 200.0, 32))
"""Time constants tried by :func:`identify_battery` [s], log spaced 5-200 s (32 points)."""

VOC_DEGREE_BY_SOC_RANGE_PCT: tuple[tuple[float, int], ...] = ((1.0, 0), (8.0, 1), (20.0, 2))
"""(SOC range below which, Voc degree): < 1 % constant, < 8 % linear, < 20 % quadratic, else cubic.

Why: a polynomial term is only identifiable when the SOC sweep shows its curvature
above the voltage noise. Over 8 % of SOC a typical NMC pack (96 cells, slope about
1 V per unit SOC per cell) moves about 8 V, and its curvature contributes well under
a volt; quadratic and cubic terms need the wider sweeps.
"""

SOC_METHODS = ("coulomb", "interpolate", "raw")


# --- pure model functions -------------------------------------------------------------


def open_circuit_voltage_v(soc_pct, coeffs):
    """Open-circuit voltage [V] as a polynomial in SOC, seed 000 eq. (15).

    Voc = sum_i c_i s^i, with s = SOC / 100 the SOC fraction and ``coeffs``
    ascending (c_0 first), pack or cell level as the coefficients are.

    Parameters
    ----------
    soc_pct : float or array [%]
        State of charge, 0-100.
    coeffs : sequence of float [V]
        Polynomial coefficients in ascending powers of the SOC fraction.

    Returns
    -------
    float or array [V]

    Examples
    --------
    >>> round(float(open_circuit_voltage_v(50.0, (340.0, 80.0))), 1)  # 340 + 80 * 0.5
    380.0
    """
    s = np.asarray(soc_pct, dtype=float) / 100.0
    return np.polynomial.polynomial.polyval(s, np.asarray(coeffs, dtype=float))


def rc_polarisation_v(current_a, dt_s, r1_ohm, c1_f, v1_initial_v=0.0):
    """Voltage across the R1-C1 branch [V], exact zero-order-hold update, seed 000 eq. (13).

    V1[0] = ``v1_initial_v``;  V1[k+1] = V1[k] a_k + R1 (1 - a_k) I[k],
    a_k = exp(-dt_k / tau), tau = R1 C1. The current is held constant over each
    step, so the update is exact for any step length, and non-uniform steps are
    integrated step by step. Uniform steps use ``scipy.signal.lfilter`` (fast).

    Parameters
    ----------
    current_a : array [A]
        Pack current, + discharge; one contiguous series (reset the state between trips).
    dt_s : float or array [s]
        Step from sample k to k+1: a scalar (uniform), or an array of length n - 1,
        or of length n (the last entry, the step after the last sample, is unused).
    r1_ohm : float [ohm]
    c1_f : float [F]
        ``c1_f = 0`` makes the branch a plain resistor delayed by one sample.
    v1_initial_v : float [V]
        Branch voltage at the first sample (0 for a rested pack).

    Returns
    -------
    array [V], same length as ``current_a``

    Examples
    --------
    A 100 A step through R1 = 50 mOhm, tau = 20 s, after 20 s: 5 V (1 - 1/e) = 3.16 V.

    >>> v1 = rc_polarisation_v(np.full(21, 100.0), 1.0, 0.05, 400.0)
    >>> round(float(v1[20]), 3)
    3.161
    """
    current = np.atleast_1d(np.asarray(current_a, dtype=float))
    n = current.size
    if n == 0:
        return current.copy()
    if r1_ohm == 0.0:  # shorted branch: V1 drops to 0 after the first sample
        return np.r_[float(v1_initial_v), np.zeros(n - 1)]
    if r1_ohm < 0.0 or c1_f < 0.0:
        raise ValueError("r1_ohm and c1_f must be >= 0")
    dt = np.asarray(dt_s, dtype=float)
    if dt.ndim == 0:
        dt = np.full(max(n - 1, 0), float(dt))
    elif dt.size == n:
        dt = dt[:-1]
    elif dt.size != n - 1:
        raise ValueError(f"dt_s has {dt.size} entries for {n} samples (want 1, n - 1 or n)")
    if np.any(dt < 0.0):
        raise ValueError("dt_s must be >= 0")
    tau_s = r1_ohm * c1_f
    with np.errstate(divide="ignore", over="ignore"):
        decay = np.exp(-dt / tau_s) if tau_s > 0.0 else (dt == 0.0).astype(float)
    gain = r1_ohm * (1.0 - decay)  # R1 (1 - a_k)

    out = np.empty(n)
    out[0] = v1_initial_v
    if n == 1:
        return out
    if np.ptp(dt) <= 1e-9 * max(float(dt.max()), 1e-12):
        out[1:] = _zoh_uniform(current, float(decay[0]), float(gain[0]), v1_initial_v)
        return out
    out[1:] = _zoh_varying(current[:-1], decay, gain, float(v1_initial_v))
    return out


_MAX_LOG_SPAN = 300.0
"""Largest decay, in e-folds, inside one chunk of :func:`_zoh_varying`: exp(300) stays
well inside float range (about e^709), and a single step decays by at most e^-300 (already
zero at double precision against the branch's own input)."""


def _zoh_varying(x, decay, gain, y0):
    """y[k+1] = a_k y[k] + g_k x[k] for varying a_k, vectorised in chunks.

    Within a chunk, y[m] = A_m (y_start + sum_{j<m} g_j x_j / A_{j+1}) with
    A_m = prod_{j<m} a_j. A chunk ends before its decay passes ``_MAX_LOG_SPAN``
    e-folds, so 1/A stays within float range; the state carries over. Each
    term's weight A_m / A_{j+1} is at most 1, so the rounding error is relative
    to the latest inputs, not to the large 1/A: stable for any chunk length.
    A trip of 30 min at 1 Hz with tau = 5 s is 2 chunks (64-step chunks made it 28).
    """
    out = np.empty(x.size)
    if x.size == 0:
        return out
    fold = np.minimum(-np.log(np.maximum(decay, 1e-300)), _MAX_LOG_SPAN)  # e-folds per step, >= 0
    total = np.cumsum(fold)
    starts = [0]
    while True:  # each chunk: the longest run whose e-folds stay within the span
        base = total[starts[-1] - 1] if starts[-1] else 0.0
        nxt = int(np.searchsorted(total, base + _MAX_LOG_SPAN, side="right"))
        nxt = max(nxt, starts[-1] + 1)
        if nxt >= x.size:
            break
        starts.append(nxt)
    y = y0
    for start, end in zip(starts, starts[1:] + [x.size], strict=True):
        cum = -np.cumsum(fold[start:end])  # log A_{m+1}, m = 0..len-1
        terms = gain[start:end] * x[start:end] * np.exp(-cum)
        block = np.exp(cum) * (y + np.cumsum(terms))
        out[start:end] = block
        y = float(block[-1])
    return out


def _zoh_uniform(current, decay, gain, v1_initial_v):
    """V1[1:] for a uniform step: V1[k+1] = a V1[k] + g I[k], by ``lfilter`` with zi."""
    # lfilter([g], [1, -a], x, zi) gives y[k] = g x[k] + a y[k-1], y[-1] = V1[0] -> zi = a V1[0]
    y, _ = lfilter([gain], [1.0, -decay], current[:-1], zi=[decay * v1_initial_v])
    return y


def terminal_voltage_v(soc_pct, current_a, dt_s, params):
    """Terminal voltage [V] of the 1-RC pack, seed 000 eq. (14): V = Voc(SOC) - R0 I - V1.

    Parameters
    ----------
    soc_pct : array [%]
    current_a : array [A], + discharge
    dt_s : float or array [s]
        As in :func:`rc_polarisation_v`; one contiguous series, RC state starts at 0.
    params : BatteryParameters

    Examples
    --------
    >>> p = BatteryParameters((340.0, 80.0), r0_ohm=0.1, r1_ohm=0.05, c1_f=400.0)
    >>> float(terminal_voltage_v(np.array([50.0]), np.array([0.0]), 1.0, p)[0])  # rest: Voc
    380.0
    """
    current = np.atleast_1d(np.asarray(current_a, dtype=float))
    voc = open_circuit_voltage_v(soc_pct, params.voc_coefficients_v)
    v1 = rc_polarisation_v(current, dt_s, params.r1_ohm, params.c1_f)
    return voc - params.r0_ohm * current - v1


def current_dependent_resistance_ohm(current_a, coefficients=SEED_001_RESISTANCE_COEFFICIENTS):
    """Internal resistance R(|I|) [ohm], seed 001 eq. (21), same for charge and discharge.

    R = 0.41 - 3.7e-3 |I| + 2.04e-5 |I|^2 - 3.84e-7 |I|^3 for the Lupo EL pack.
    Kept as a reference curve to compare an identified R0 with; the 1-RC model
    itself uses a constant R0.

    >>> round(float(current_dependent_resistance_ohm(0.0)), 2)
    0.41
    """
    return np.polynomial.polynomial.polyval(
        np.abs(np.asarray(current_a, dtype=float)), coefficients
    )


# --- parameter sets and results -------------------------------------------------------


@dataclass(frozen=True)
class BatteryParameters:
    """1-RC pack parameters (seed 000 Fig. 3).

    ``voc_coefficients_v`` ascend in the SOC fraction (pack level, V); a fitted
    Voc is only valid over the SOC range it was fitted on (BatteryFit.soc_range_pct).
    """

    voc_coefficients_v: tuple[float, ...]
    r0_ohm: float
    r1_ohm: float
    c1_f: float

    @property
    def tau_s(self) -> float:
        """RC time constant tau = R1 C1 [s]."""
        return self.r1_ohm * self.c1_f


@dataclass(frozen=True)
class BatteryEfficiency:
    """Pack energy at the terminals vs at Voc over a trip (seed 004 tables 2-3).

    Efficiencies are fractions; ``nan`` where a direction carries no energy
    (e.g. no regen in the trip: ``charge_efficiency`` and ``round_trip_efficiency``).
    """

    discharge_terminal_kwh: float  # int V I dt over I > 0
    discharge_ocv_kwh: float  # int Voc I dt over I > 0
    charge_terminal_kwh: float  # int V |I| dt over I < 0
    charge_ocv_kwh: float  # int Voc |I| dt over I < 0
    discharge_efficiency: float  # discharge_terminal / discharge_ocv
    charge_efficiency: float  # charge_ocv / charge_terminal
    round_trip_efficiency: float  # discharge_efficiency * charge_efficiency
    net_efficiency: float  # seed 004 sec. 4: E_net / (E_net + E_loss)
    loss_kwh: float  # int (Voc - V) I dt, all internal losses
    ohmic_loss_kwh: float  # int R0 I^2 dt
    polarisation_loss_kwh: float  # int V1^2 / R1 dt (heat in R1); 0 without an RC branch


@dataclass(frozen=True)
class BatteryFit:
    """Identified 1-RC pack of one trip (or of several trips of one vehicle).

    Standard errors are from the Gauss-Newton covariance at the optimum (tau
    included), inflated for lag-1 autocorrelation of the residuals; ``nan``
    for a parameter held at its bound (R0 or R1 = 0) or not identified.
    """

    parameters: BatteryParameters
    voc_coefficients_se_v: tuple[float, ...]
    r0_se_ohm: float
    r1_se_ohm: float
    tau_se_s: float
    c1_se_f: float
    rmse_v: float
    mae_v: float
    r_squared: float
    n_samples: int
    n_segments: int
    voc_degree: int
    soc_range_pct: tuple[float, float]
    soc_method: str
    capacity_estimate_ah: float  # from coulomb counting vs logged SOC; nan otherwise
    residual_lag1_autocorrelation: float
    round_trip_efficiency: float
    efficiency: BatteryEfficiency
    warnings: tuple[str, ...] = field(default=())


# --- data preparation -----------------------------------------------------------------


def _as_seconds(time_s) -> np.ndarray:
    t = np.asarray(time_s)
    if np.issubdtype(t.dtype, np.datetime64):
        return (t - t.min()).astype("timedelta64[ns]").astype(np.int64) / 1e9
    return t.astype(float)


def _segment_index(n: int, segment_id, time_s: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... for contiguous runs of ``segment_id``; a new run also where time goes back."""
    new = np.zeros(n, dtype=bool)
    if n:
        new[0] = True
    if segment_id is not None:
        ids = np.asarray(segment_id)
        if ids.shape != (n,):
            raise ValueError("segment_id must have one entry per sample")
        new[1:] |= ids[1:] != ids[:-1]
    new[1:] |= np.diff(time_s) < 0.0
    return np.cumsum(new) - 1


def _steps_s(time_s: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """dt[k] = t[k+1] - t[k] inside a segment, 0 at a segment's last sample (length n)."""
    dt = np.zeros(time_s.size)
    if time_s.size > 1:
        dt[:-1] = np.where(seg[1:] == seg[:-1], np.diff(time_s), 0.0)
    return dt


def _segment_slices(seg: np.ndarray) -> list[slice]:
    starts = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]]) if seg.size else np.array([], int)
    ends = np.r_[starts[1:], seg.size]
    return [slice(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _polarisation_unit(current, dt, slices, tau_s):
    """V1 per unit R1 (R1 = 1 ohm, C1 = tau), state reset to 0 at each segment start."""
    out = np.empty(current.size)
    for sl in slices:
        out[sl] = rc_polarisation_v(current[sl], dt[sl], 1.0, tau_s)
    return out


def _conditioned_soc_pct(soc_pct, current_a, time_s, dt, slices, method):
    """SOC used for Voc: nulls interpolated, then per ``method``; returns (soc, capacity_ah, notes).

    - ``"coulomb"``: SOC(t) = a_seg - 100 * Ah(t) / Q, Ah(t) = sum I dt / 3600 inside each
      segment (zero-order hold, like the RC update), with one intercept per segment
      and one capacity Q for all, least squares against the logged SOC. This
      removes the quantisation steps (0.5 % in the simulator, 0.1 % for BMW) that
      would otherwise show up as voltage steps of slope * step in Voc, and follows
      the current between SOC updates. Falls back to ``"interpolate"`` with a
      warning when the fit gives a non-physical (non-negative) slope.
    - ``"interpolate"``: the logged SOC with nulls filled linearly in time.
    - ``"raw"``: the logged SOC as is (nulls filled linearly).
    """
    notes: list[str] = []
    soc = np.asarray(soc_pct, dtype=float).copy()
    good = np.isfinite(soc)
    if not good.any():
        raise ValueError("soc_pct is null throughout: Voc(SOC) cannot be identified")
    if not good.all():
        soc[~good] = np.interp(time_s[~good], time_s[good], soc[good])
        notes.append(f"{int((~good).sum())} null SOC samples filled by linear interpolation")
    if method in ("interpolate", "raw"):
        return soc, float("nan"), notes
    if method != "coulomb":
        raise ValueError(f"soc_method must be one of {SOC_METHODS}, got {method!r}")

    charge_ah = np.zeros(soc.size)
    for sl in slices:
        step_ah = current_a[sl] * dt[sl] / SECONDS_PER_HOUR
        charge_ah[sl] = np.r_[0.0, np.cumsum(step_ah[:-1])]
    design = np.zeros((soc.size, len(slices) + 1))
    for j, sl in enumerate(slices):
        design[sl, j] = 1.0
    design[:, -1] = charge_ah
    rows = good  # anchor on logged values only, not the interpolated ones
    throughput_ah = float(np.ptp(charge_ah)) if charge_ah.size else 0.0
    if throughput_ah > 0.0:
        coef = np.linalg.lstsq(design[rows], soc[rows], rcond=None)[0]
        slope_pct_per_ah = float(coef[-1])
    else:
        slope_pct_per_ah = float("nan")
    if not np.isfinite(slope_pct_per_ah) or slope_pct_per_ah >= 0.0:
        notes.append(
            "coulomb-counted SOC not usable (SOC does not fall with discharged charge): "
            "logged SOC interpolated instead"
        )
        return soc, float("nan"), notes
    counted = design @ coef
    departure = float(np.max(np.abs(counted[rows] - soc[rows])))
    if departure > 2.0:
        notes.append(
            f"coulomb-counted SOC departs from the logged SOC by up to {departure:.1f} % "
            "(current offset or SOC recalibration)"
        )
    return counted, -100.0 / slope_pct_per_ah, notes


def _voc_degree(soc_range_pct: float, max_degree: int) -> int:
    for upper_pct, degree in VOC_DEGREE_BY_SOC_RANGE_PCT:
        if soc_range_pct < upper_pct:
            return min(degree, max_degree)
    return min(3, max_degree)


def _scaled_basis(soc_frac, degree, centre, half):
    """Columns x^0..x^degree with x = (s - centre) / half in [-1, 1] (conditioning)."""
    x = (soc_frac - centre) / half
    return np.vander(x, degree + 1, increasing=True)


def _to_soc_coefficients(scaled, centre, half):
    """Ascending coefficients in x = (s - centre)/half -> ascending coefficients in s."""
    p = np.polynomial.Polynomial(scaled, domain=[centre - half, centre + half], window=[-1, 1])
    out = p.convert().coef
    return np.pad(out, (0, len(scaled) - out.size))


def _lag1_autocorrelation(residual, slices) -> float:
    num = den = 0.0
    for sl in slices:
        r = residual[sl] - residual[sl].mean()
        num += float(np.dot(r[1:], r[:-1]))
        den += float(np.dot(r, r))
    return num / den if den > 0.0 else 0.0


# --- efficiency -----------------------------------------------------------------------


def battery_efficiency(
    voltage_v,
    current_a,
    ocv_v,
    time_s,
    *,
    r0_ohm: float,
    polarisation_v=None,
    r1_ohm: float = 0.0,
    segment_id=None,
) -> BatteryEfficiency:
    """Discharge, charge and round-trip efficiency of the pack over a trip, seed 004 tables 2-3.

    With energies integrated by zero-order hold (P[k] dt_k, dt_k to the next sample
    in the same segment):

        discharge efficiency = int V I dt / int Voc I dt            over I > 0
        charge efficiency    = int Voc |I| dt / int V |I| dt        over I < 0 (regen)
        round trip           = discharge efficiency * charge efficiency

    and, as seed 004 defines its table value, net efficiency = E_net / (E_net + E_loss)
    with E_net = int V I dt and E_loss = int (Voc - V) I dt. Ohmic loss is
    int R0 I^2 dt; polarisation loss int V1^2 / R1 dt (when ``polarisation_v`` given).

    Parameters
    ----------
    voltage_v : array [V]
        Terminal voltage, measured or modelled.
    current_a : array [A], + discharge
    ocv_v : array [V]
        Open-circuit voltage at each sample.
    time_s : array [s]
    r0_ohm : float [ohm]
    polarisation_v : array [V], optional
        RC branch voltage V1 for the polarisation loss.
    r1_ohm : float [ohm]
    segment_id : array, optional
        No energy is integrated across a change of segment.

    Examples
    --------
    100 A for 1 h at Voc 400 V through 0.1 ohm: V = 390 V, efficiency 390 / 400.

    >>> e = battery_efficiency(np.full(2, 390.0), np.full(2, 100.0), np.full(2, 400.0),
    ...                        np.array([0.0, 3600.0]), r0_ohm=0.1)
    >>> e.discharge_efficiency, round(e.ohmic_loss_kwh, 3)
    (0.975, 1.0)
    """
    v = np.asarray(voltage_v, dtype=float)
    i = np.asarray(current_a, dtype=float)
    voc = np.asarray(ocv_v, dtype=float)
    t = _as_seconds(time_s)
    dt = _steps_s(t, _segment_index(t.size, segment_id, t))
    ok = np.isfinite(v) & np.isfinite(i) & np.isfinite(voc)
    dt = np.where(ok, dt, 0.0)
    v, i, voc = (np.where(ok, x, 0.0) for x in (v, i, voc))
    dis = i > 0.0
    chg = i < 0.0

    def kwh(power_w, mask):
        return float(np.sum(np.where(mask, power_w, 0.0) * dt) / J_PER_KWH)

    dis_term = kwh(v * i, dis)
    dis_ocv = kwh(voc * i, dis)
    chg_term = kwh(-v * i, chg)
    chg_ocv = kwh(-voc * i, chg)
    eff_dis = dis_term / dis_ocv if dis_ocv > 0.0 else float("nan")
    eff_chg = chg_ocv / chg_term if chg_term > 0.0 else float("nan")
    net = dis_term - chg_term
    loss = kwh((voc - v) * i, ok)
    ohmic = kwh(r0_ohm * i * i, ok)
    if polarisation_v is not None and r1_ohm > 0.0:
        v1 = np.where(ok, np.asarray(polarisation_v, dtype=float), 0.0)
        polar = kwh(v1 * v1 / r1_ohm, ok)
    else:
        polar = 0.0
    return BatteryEfficiency(
        discharge_terminal_kwh=dis_term,
        discharge_ocv_kwh=dis_ocv,
        charge_terminal_kwh=chg_term,
        charge_ocv_kwh=chg_ocv,
        discharge_efficiency=eff_dis,
        charge_efficiency=eff_chg,
        round_trip_efficiency=eff_dis * eff_chg,
        net_efficiency=net / (net + loss) if net + loss > 0.0 else float("nan"),
        loss_kwh=loss,
        ohmic_loss_kwh=ohmic,
        polarisation_loss_kwh=polar,
    )


# --- identification -------------------------------------------------------------------


def _solve(design_lin, polar_unit, voltage, n_voc):
    """Bounded least squares V = X_voc c - R0 I - R1 u, R0, R1 >= 0; returns (theta, ssr)."""
    design = np.column_stack([design_lin, -polar_unit])
    lower = np.r_[np.full(n_voc, -np.inf), 0.0, 0.0]
    upper = np.full(n_voc + 2, np.inf)
    result = lsq_linear(design, voltage, bounds=(lower, upper), method="bvls")
    residual = voltage - design @ result.x
    return result.x, float(residual @ residual)


class _TauProfile:
    """The residual sum of squares of :func:`_solve` as a function of tau, cheaply.

    The design is the fixed columns X (Voc basis, -I) plus one column -u_tau that
    changes with tau. With X = Q R factored once, the fit with the extra column
    is a projection: u' = u - Q Q^T u, beta = u'.v' / u'.u', SSR = v'.v' - beta u'.v'
    (v' = v - Q Q^T v), O(n k) per tau instead of a full solve. Where that
    unconstrained solution has R1 = beta >= 0 and R0 >= 0 it is also the
    bounded one (the problem is convex); otherwise :func:`_solve` decides.
    """

    def __init__(self, design_lin: np.ndarray, voltage: np.ndarray, n_voc: int):
        self.design_lin, self.voltage, self.n_voc = design_lin, voltage, n_voc
        self.q, self.r = np.linalg.qr(design_lin)
        self.v_perp = voltage - self.q @ (self.q.T @ voltage)
        self.vv = float(self.v_perp @ self.v_perp)

    def solve(self, polar_unit: np.ndarray) -> tuple[np.ndarray, float]:
        col = -polar_unit
        u_perp = col - self.q @ (self.q.T @ col)
        uu = float(u_perp @ u_perp)
        if uu > 1e-12 * max(float(col @ col), 1e-300):
            uv = float(u_perp @ self.v_perp)
            beta = uv / uu
            if beta >= 0.0:
                theta_x = np.linalg.solve(self.r, self.q.T @ (self.voltage - beta * col))
                if theta_x[self.n_voc] >= 0.0:
                    return np.r_[theta_x, beta], max(self.vv - beta * uv, 0.0)
        return _solve(self.design_lin, polar_unit, self.voltage, self.n_voc)


def identify_battery(
    voltage_v,
    current_a,
    soc_pct,
    time_s,
    segment_id=None,
    *,
    tau_grid_s=DEFAULT_TAU_GRID_S,
    max_voc_degree: int = 3,
    soc_method: str = "coulomb",
) -> BatteryFit:
    """Identify Voc(SOC), R0, R1 and tau of a 1-RC pack from one trip's V, I and SOC.

    Model: V = Voc(SOC) - R0 I - R1 u_tau(I), seed 000 eqs. (13)-(15), where u_tau
    is the RC response per ohm of R1 (:func:`rc_polarisation_v` with R1 = 1).
    For each tau on ``tau_grid_s`` the model is linear in (Voc coefficients, R0,
    R1) and is solved by bounded least squares (``scipy.optimize.lsq_linear``,
    R0, R1 >= 0); the best grid tau is refined by a bounded scalar search between
    its neighbours (seed 000 used a grid search too, sec. III.D).

    Data handling, in order: samples with null V, I or time are dropped (the RC
    update then spans them with the previous current, exact for the ZOH); the
    RC state resets to 0 at the start of each segment (a change of ``segment_id``,
    or time going back), i.e. each trip is assumed to start from a rested pack;
    SOC is conditioned per ``soc_method`` (default ``"coulomb"``: coulomb
    counting inside each segment anchored to the logged SOC by least squares,
    which removes SOC quantisation; see ``_conditioned_soc_pct``). The Voc degree
    follows the SOC range covered (VOC_DEGREE_BY_SOC_RANGE_PCT), capped by
    ``max_voc_degree``.

    Parameters
    ----------
    voltage_v : array [V]
        Pack terminal voltage.
    current_a : array [A]
        Pack current, + discharge.
    soc_pct : array [%]
        Logged SOC, may be quantised and have nulls (NaN).
    time_s : array [s] or datetime64
        Sample times, increasing inside a segment.
    segment_id : array, optional
        Trip / segment label per sample (concatenated trips of one vehicle).
    tau_grid_s : sequence of float [s]
    max_voc_degree : int
    soc_method : {"coulomb", "interpolate", "raw"}

    Returns
    -------
    BatteryFit
        Parameters with standard errors, voltage RMSE / MAE / R^2, efficiency and warnings.

    Raises
    ------
    ValueError
        Too few valid samples, or a current with no variation (R0 not identifiable).
    """
    v_all = np.asarray(voltage_v, dtype=float)
    i_all = np.asarray(current_a, dtype=float)
    s_all = np.asarray(soc_pct, dtype=float)
    t_all = _as_seconds(time_s)
    n_all = v_all.size
    if not (i_all.size == s_all.size == t_all.size == n_all):
        raise ValueError("voltage_v, current_a, soc_pct and time_s must have the same length")
    seg_all = _segment_index(n_all, segment_id, np.nan_to_num(t_all, nan=np.inf))
    warnings: list[str] = []

    ok = np.isfinite(v_all) & np.isfinite(i_all) & np.isfinite(t_all)
    if (~ok).any():
        warnings.append(f"{int((~ok).sum())} samples with null voltage, current or time skipped")
    v, i, t, seg = v_all[ok], i_all[ok], t_all[ok], seg_all[ok]
    _, seg = np.unique(seg, return_inverse=True)  # renumber after dropping
    n = v.size
    if n < 20:
        raise ValueError(f"{n} valid samples: too few to identify a battery model")
    if float(np.std(i)) < 1.0:
        raise ValueError("current barely varies (std < 1 A): R0 cannot be identified")
    slices = _segment_slices(seg)
    dt = _steps_s(t, seg)

    soc, capacity_ah, notes = _conditioned_soc_pct(s_all[ok], i, t, dt, slices, soc_method)
    warnings.extend(notes)
    soc_frac = soc / 100.0
    soc_lo, soc_hi = float(soc.min()), float(soc.max())
    degree = _voc_degree(soc_hi - soc_lo, max_voc_degree)
    if degree < min(3, max_voc_degree):
        shape = {0: "constant", 1: "constant + slope", 2: "quadratic"}[degree]
        warnings.append(
            f"SOC range {soc_hi - soc_lo:.1f} % too narrow to identify the Voc(SOC) shape: "
            f"Voc fitted as {shape}"
        )
    centre = 0.5 * (soc_lo + soc_hi) / 100.0
    half = max(0.5 * (soc_hi - soc_lo) / 100.0, 1e-6)
    n_voc = degree + 1
    design_lin = np.column_stack([_scaled_basis(soc_frac, degree, centre, half), -i])

    profile = _TauProfile(design_lin, v, n_voc)

    def ssr_at(tau_s):
        return profile.solve(_polarisation_unit(i, dt, slices, tau_s))

    grid = np.sort(np.asarray(tau_grid_s, dtype=float))
    grid_ssr = np.array([ssr_at(tau)[1] for tau in grid])
    best = int(np.argmin(grid_ssr))
    tau_best = float(grid[best])
    if grid.size >= 3:
        lo = np.log(grid[max(best - 1, 0)])
        hi = np.log(grid[min(best + 1, grid.size - 1)])
        res = minimize_scalar(
            lambda log_tau: ssr_at(float(np.exp(log_tau)))[1],
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-3},
        )
        if res.fun < grid_ssr[best]:
            tau_best = float(np.exp(res.x))
    theta, ssr = ssr_at(tau_best)
    r0, r1 = float(theta[n_voc]), float(theta[n_voc + 1])
    scaled_voc = theta[:n_voc]
    voc_coeffs = _to_soc_coefficients(scaled_voc, centre, half)

    # fitted values and residuals
    polar_unit = _polarisation_unit(i, dt, slices, tau_best)
    ocv = design_lin[:, :n_voc] @ scaled_voc
    fitted = ocv - r0 * i - r1 * polar_unit
    residual = v - fitted
    rho = _lag1_autocorrelation(residual, slices)

    r1_free = r1 > 1e-6 * max(r0, 1e-3)
    r0_free = r0 > 0.0
    if not r1_free:
        warnings.append("R1 at its bound 0: no RC polarisation detected; tau and C1 undefined")
    elif best in (0, grid.size - 1) and np.isclose(tau_best, grid[best], rtol=0.02):
        warnings.append(f"tau {tau_best:.1f} s at the edge of the grid: may lie outside it")
    if not r0_free:
        warnings.append("R0 at its bound 0")

    # Gauss-Newton covariance over the free parameters (tau included through dV/dtau)
    columns = [design_lin[:, :n_voc]]
    names = ["voc"] * n_voc
    if r0_free:
        columns.append(-i[:, None])
        names.append("r0")
    if r1_free:
        h = 1e-3
        du_dtau = (
            _polarisation_unit(i, dt, slices, tau_best * (1 + h))
            - _polarisation_unit(i, dt, slices, tau_best * (1 - h))
        ) / (2 * h * tau_best)
        columns += [-polar_unit[:, None], -r1 * du_dtau[:, None]]
        names += ["r1", "tau"]
    jac = np.hstack(columns)
    dof = max(n - jac.shape[1], 1)
    inflation = (1 + rho) / (1 - rho) if -1 < rho < 1 else np.inf  # AR(1) effective n
    cov = (ssr / dof) * max(inflation, 1.0) * np.linalg.pinv(jac.T @ jac)
    se = dict.fromkeys(("r0", "r1", "tau"), float("nan"))
    for k, name in enumerate(names):
        if name != "voc":
            se[name] = float(np.sqrt(max(cov[k, k], 0.0)))
    transform = np.column_stack(
        [_to_soc_coefficients(np.eye(n_voc)[j], centre, half) for j in range(n_voc)]
    )
    voc_cov = transform @ cov[:n_voc, :n_voc] @ transform.T
    voc_se = tuple(float(np.sqrt(max(x, 0.0))) for x in np.diag(voc_cov))

    if r1_free:
        c1 = tau_best / r1
        k1, kt = names.index("r1"), names.index("tau")
        grad = np.array([-tau_best / r1**2, 1.0 / r1])
        sub = cov[np.ix_([k1, kt], [k1, kt])]
        c1_se = float(np.sqrt(max(grad @ sub @ grad, 0.0)))
    else:
        r1, c1, c1_se = 0.0, 0.0, float("nan")
    params = BatteryParameters(
        voc_coefficients_v=tuple(float(c) for c in voc_coeffs), r0_ohm=r0, r1_ohm=r1, c1_f=c1
    )

    efficiency = battery_efficiency(
        v, i, ocv, t, r0_ohm=r0, polarisation_v=r1 * polar_unit, r1_ohm=r1, segment_id=seg
    )
    sst = float(np.sum((v - v.mean()) ** 2))
    return BatteryFit(
        parameters=params,
        voc_coefficients_se_v=voc_se,
        r0_se_ohm=se["r0"],
        r1_se_ohm=se["r1"],
        tau_se_s=se["tau"],
        c1_se_f=c1_se,
        rmse_v=float(np.sqrt(ssr / n)),
        mae_v=float(np.mean(np.abs(residual))),
        r_squared=1.0 - ssr / sst if sst > 0.0 else float("nan"),
        n_samples=n,
        n_segments=len(slices),
        voc_degree=degree,
        soc_range_pct=(soc_lo, soc_hi),
        soc_method=soc_method,
        capacity_estimate_ah=capacity_ah,
        residual_lag1_autocorrelation=rho,
        round_trip_efficiency=efficiency.round_trip_efficiency,
        efficiency=efficiency,
        warnings=tuple(warnings),
    )


def predict_terminal_voltage(fit: BatteryFit, soc_pct, current_a, time_s, segment_id=None):
    """Modelled terminal voltage [V] for a trip, with the fit's SOC conditioning.

    The SOC goes through the same ``fit.soc_method`` as in identification, so
    measured and predicted voltage can be plotted against each other. Samples
    with null current or time get NaN; the RC state spans them and resets to 0
    at each segment start.

    Parameters
    ----------
    fit : BatteryFit
    soc_pct : array [%]
    current_a : array [A], + discharge
    time_s : array [s] or datetime64
    segment_id : array, optional

    Returns
    -------
    array [V], one entry per input sample
    """
    i_all = np.asarray(current_a, dtype=float)
    t_all = _as_seconds(time_s)
    s_all = np.asarray(soc_pct, dtype=float)
    seg_all = _segment_index(i_all.size, segment_id, np.nan_to_num(t_all, nan=np.inf))
    out = np.full(i_all.size, np.nan)
    ok = np.isfinite(i_all) & np.isfinite(t_all)
    if not ok.any():
        return out
    i, t = i_all[ok], t_all[ok]
    _, seg = np.unique(seg_all[ok], return_inverse=True)
    slices = _segment_slices(seg)
    dt = _steps_s(t, seg)
    soc, _, _ = _conditioned_soc_pct(s_all[ok], i, t, dt, slices, fit.soc_method)
    p = fit.parameters
    v1 = np.zeros(i.size)
    if p.r1_ohm > 0.0:
        for sl in slices:
            v1[sl] = rc_polarisation_v(i[sl], dt[sl], p.r1_ohm, p.c1_f)
    out[ok] = open_circuit_voltage_v(soc, p.voc_coefficients_v) - p.r0_ohm * i - v1
    return out
