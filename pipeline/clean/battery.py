"""Battery rules: voltage and current outliers, current sign, SOC range and direction.

The contract says + current = discharge. A logger wired the other way shows
it twice: current goes negative when the car accelerates (it should draw) and
positive when it brakes (regen should charge), and SOC falls while the
integrated current says charge. The sign is flipped when the braking and
acceleration evidence agrees; SOC direction breaks a tie.
"""

from __future__ import annotations

import numpy as np

from pipeline.clean.events import CleaningEvent
from pipeline.clean.util import interpolate_nans, rolling_median

VOLTAGE_MIN_V, VOLTAGE_MAX_V = 20.0, 1200.0
CURRENT_MAX_A = 2000.0
VOLTAGE_JUMP_FRACTION = 0.15
"""A pack voltage does not move 15 % away from its neighbours' median within seconds."""


SAG_MIN_CURRENT_STEP_A = 20.0
SAG_MIN_SAMPLES = 20


def _effective_resistance_ohm(du_v: np.ndarray, di_a: np.ndarray, bad: np.ndarray) -> float:
    """The trip's terminal-voltage sag per ampere above its neighbours' current [ohm]: median of
    -du/di over samples whose current steps at least ``SAG_MIN_CURRENT_STEP_A``; 0 with fewer
    than ``SAG_MIN_SAMPLES`` of them. Negative where the logger's current sign is reversed (this
    runs before the sign rule): the signed slope still cancels the sag. A median, so the few
    glitches the rule is for do not set it."""
    use = ~bad & np.isfinite(du_v) & np.isfinite(di_a) & (np.abs(di_a) >= SAG_MIN_CURRENT_STEP_A)
    if use.sum() < SAG_MIN_SAMPLES:
        return 0.0
    r = float(np.median(-du_v[use] / di_a[use]))
    return r if np.isfinite(r) else 0.0


def has_battery_channels(voltage_v: np.ndarray, current_a: np.ndarray) -> bool:
    return bool(np.isfinite(voltage_v).any() and np.isfinite(current_a).any())


def clean_voltage_current(voltage_v, current_a, t_s, period_s) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[CleaningEvent]]:
    """Null and interpolate outliers; returns (voltage, current, repaired mask, events)."""
    u = np.asarray(voltage_v, dtype=float).copy()
    i = np.asarray(current_a, dtype=float).copy()
    events = []
    bad_u = ~np.isfinite(u) | (u < VOLTAGE_MIN_V) | (u > VOLTAGE_MAX_V)
    bad_i = ~np.isfinite(i) | (np.abs(i) > CURRENT_MAX_A)
    half = max(2, int(round(2.5 / period_s)))
    med = rolling_median(np.where(bad_u, np.nan, u), half)
    # A pack's terminal voltage sags with its current (U = Voc - R I, seed 000 eq. (13)): a cold
    # pack at a hard acceleration drops more than 15 % below its neighbours and is no outlier. The
    # departure the current explains, at the trip's own effective resistance, is taken out first.
    du = u - med
    di = i - rolling_median(np.where(bad_i, np.nan, i), half)
    du_left = du + _effective_resistance_ohm(du, di, bad_u | bad_i) * di
    bad_u |= np.abs(du_left) > VOLTAGE_JUMP_FRACTION * np.abs(med)
    n_bad = int((bad_u | bad_i).sum())
    # say which: a value missing from the log (or nulled by the reader as unparseable) is not
    # an outlier, and the detail must not send the reader looking for one
    n_missing = int((~np.isfinite(u) | ~np.isfinite(i)).sum())
    u[bad_u] = np.nan
    i[bad_u | bad_i] = np.nan  # power needs both: a bad voltage makes the current's sample unusable too
    u[bad_i] = np.nan
    u, fu = interpolate_nans(u, t_s)
    i, fi = interpolate_nans(i, t_s)
    repaired = fu | fi
    if n_bad:
        parts = [f"{n_missing} with voltage or current missing"] if n_missing else []
        if n_bad > n_missing:
            parts.append(f"{n_bad - n_missing} with voltage outside {VOLTAGE_MIN_V:g}-{VOLTAGE_MAX_V:g} V or >{VOLTAGE_JUMP_FRACTION:.0%} from its neighbours, or |current| > {CURRENT_MAX_A:g} A")
        events.append(
            CleaningEvent(
                "battery_outlier",
                "repaired",
                n_bad,
                "; ".join(parts) + "; interpolated",
            )
        )
    return u, i, repaired, events


def current_sign_evidence(current_a, speed_mps, accel_mps2, soc_pct, dt_s) -> dict:
    """Correlation of current with traction demand, and SOC direction against charge.

    Returns ``{"traction_corr": r or None, "soc_vs_charge": -1/0/+1}``; a
    negative ``traction_corr`` or ``soc_vs_charge`` says the sign is reversed.
    """
    i = np.asarray(current_a, float)
    v = np.asarray(speed_mps, float)
    a = np.asarray(accel_mps2, float)
    demand = a * v
    use = np.isfinite(i) & (v > 3.0) & (np.abs(a) > 0.3)
    corr = None
    if use.sum() >= 20 and np.std(i[use]) > 0 and np.std(demand[use]) > 0:
        corr = float(np.corrcoef(i[use], demand[use])[0, 1])
    soc = np.asarray(soc_pct, float)
    soc_vs = 0
    good = np.isfinite(soc)
    if good.sum() >= 2:
        d_soc = soc[good][-1] - soc[good][0]
        charge_as = float(np.nansum(i * dt_s)) / 3600.0  # + means discharged
        if abs(d_soc) >= 1.0 and abs(charge_as) > 0.5:
            soc_vs = 1 if (d_soc < 0) == (charge_as > 0) else -1
    return {"traction_corr": corr, "soc_vs_charge": soc_vs}


def check_current_sign(current_a, speed_mps, accel_mps2, soc_pct, dt_s) -> tuple[np.ndarray, list[CleaningEvent]]:
    """Flip the current when the evidence says the logger's sign is reversed."""
    ev = current_sign_evidence(current_a, speed_mps, accel_mps2, soc_pct, dt_s)
    corr, soc_vs = ev["traction_corr"], ev["soc_vs_charge"]
    reversed_ = (corr is not None and corr < -0.2) or (corr is None or abs(corr) <= 0.2) and soc_vs < 0
    if not reversed_:
        return np.asarray(current_a, float), []
    n = int(np.isfinite(current_a).sum())
    corr_txt = "n/a" if corr is None else f"{corr:+.2f}"
    return -np.asarray(current_a, float), [
        CleaningEvent(
            "current_sign_flipped",
            "repaired",
            n,
            f"current correlated {corr_txt} with traction demand (a*v) and SOC moved {'against' if soc_vs < 0 else 'with'} the integrated charge: sign reversed to + = discharge",
        )
    ]


def clean_soc(soc_pct, current_a, dt_s) -> tuple[np.ndarray, list[CleaningEvent]]:
    """Null SOC outside 0-100 %, flag SOC moving against the (sign-checked) current."""
    soc = np.asarray(soc_pct, float).copy()
    events = []
    bad = np.isfinite(soc) & ((soc < 0) | (soc > 100))
    if bad.any():
        soc[bad] = np.nan
        events.append(CleaningEvent("soc_out_of_range", "nulled", int(bad.sum()), "SOC outside 0-100 %"))
    if current_a is not None and np.isfinite(current_a).any():
        ev = current_sign_evidence(current_a, np.full(soc.shape, 0.0), np.zeros(soc.shape), soc, dt_s)
        if ev["soc_vs_charge"] < 0:
            events.append(
                CleaningEvent(
                    "soc_against_current",
                    "flagged",
                    int(np.isfinite(soc).sum()),
                    "SOC moved against the integrated current after the sign check; SOC or current is suspect",
                )
            )
    return soc, events


def clean_temperature(temp_c, t_s) -> tuple[np.ndarray, list[CleaningEvent]]:
    """Null ambient temperatures outside -60..60 degC and interpolate them."""
    x = np.asarray(temp_c, float).copy()
    bad = np.isfinite(x) & ((x < -60) | (x > 60))
    events = []
    if bad.any():
        x[bad] = np.nan
        events.append(CleaningEvent("ambient_temp_out_of_range", "repaired", int(bad.sum()), "ambient temperature outside -60..60 degC; interpolated"))
    if np.isfinite(x).any():
        x, _ = interpolate_nans(x, t_s)
    return x, events
