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


UNUSABLE_SHARE = 0.2
"""Out of range on more than this share of a trip's samples, a battery channel is in other units
(or broken), not glitching: interpolating between the few good samples would invent the rest."""


def battery_channels_unusable(voltage_v: np.ndarray, current_a: np.ndarray) -> CleaningEvent | None:
    """The event that drops a trip's battery channels when one is mostly out of range; None when usable.

    An outside trial logged one trip's current in mA: 65 % of its samples beyond 2000 A were
    "repaired" by interpolation, the trip kept 143 kWh measured on a 37 kWh pack, and `fit`'s
    held-out maximum error went to 99 %. Such a trip is kept as one logged without battery data
    (every model predicts it, none is fitted on it), and the detail says what the units look like.
    """
    u, i = np.asarray(voltage_v, float), np.asarray(current_a, float)
    both = np.isfinite(u) & np.isfinite(i)
    n = int(both.sum())
    if n == 0:
        return None
    reasons = []
    out_i = np.abs(i[both]) > CURRENT_MAX_A
    if out_i.mean() > UNUSABLE_SHARE:
        med = float(np.median(np.abs(i[both])))
        hint = f"; in mA? divided by 1000 the median |I| would be {med / 1000:.1f} A" if med / 1000 <= CURRENT_MAX_A else ""
        reasons.append(f"|current| above {CURRENT_MAX_A:g} A on {out_i.mean():.0%} of the samples (median |I| {med:.0f} A{hint})")
    out_u = (u[both] < VOLTAGE_MIN_V) | (u[both] > VOLTAGE_MAX_V)
    if out_u.mean() > UNUSABLE_SHARE:
        med = float(np.median(u[both]))
        hint = "; in mV?" if med > VOLTAGE_MAX_V and VOLTAGE_MIN_V <= med / 1000 <= VOLTAGE_MAX_V else "; a cell's voltage, not the pack's?" if 0 < med < VOLTAGE_MIN_V else ""
        reasons.append(f"voltage outside {VOLTAGE_MIN_V:g}-{VOLTAGE_MAX_V:g} V on {out_u.mean():.0%} of the samples (median {med:.4g} V{hint})")
    if not reasons:
        return None
    return CleaningEvent(
        "battery_units_implausible", "nulled", n,
        "; ".join(reasons) + ": battery voltage and current dropped (too many to repair), the trip kept as one logged without them",
    )


STUCK_CURRENT_SPAN_A = 0.5
"""A pack current whose range over a driven trip is below this is stuck, not measured: driving
moves it by tens to hundreds of amperes within seconds."""
MOVING_MPS = 2.0


def current_stuck(current_a: np.ndarray, speed_mps: np.ndarray) -> CleaningEvent | None:
    """The event that drops a trip's battery channels when the current never moves while the car does.

    An outside trial logged a trip's current as 0 A throughout: the trip was stored with
    0.000 kWh measured over several km (its SOC fell 1 %), no rule spoke, and `fit` trained on
    it, its physics_residual MAPE went from 0.3 % to 44 % on the other trips. Such a trip is kept
    as one logged without battery data.
    """
    i = np.asarray(current_a, float)
    good = np.isfinite(i)
    moving = np.asarray(speed_mps, float) > MOVING_MPS
    if good.sum() < 10 or (moving & good).sum() < 10:
        return None
    span = float(np.ptp(i[good]))
    if span >= STUCK_CURRENT_SPAN_A:
        return None
    return CleaningEvent(
        "battery_current_stuck", "nulled", int(good.sum()),
        f"battery current within {span:.3g} A ({float(np.median(i[good])):.3g} A) over the whole trip while the vehicle drove "
        f"{int((moving & good).sum())} samples above {MOVING_MPS * 3.6:.0f} km/h: a stuck or unwired sensor; battery voltage and current dropped, "
        "the trip kept as one logged without them",
    )


SOC_FRACTION_SHARE = 0.98
"""Share of a trip's SOC samples within 0-1 that makes the trip's SOC a fraction."""


def soc_as_percent(soc_pct: np.ndarray) -> tuple[np.ndarray, list[CleaningEvent]]:
    """SOC logged as a fraction (0-1 over the whole trip) scaled to percent, with an event.

    The contract's SOC is in percent; a whole trip at or below 1 % is a fraction (a car that low
    stops within minutes), and read as percent it sends every SOC band, the SOC-limit test and
    the battery model's Voc(SOC) to the empty end.
    """
    soc = np.asarray(soc_pct, float)
    good = np.isfinite(soc)
    if good.sum() < 10:
        return soc, []
    within = (soc[good] >= 0.0) & (soc[good] <= 1.0)
    # nearly every sample, not every one: a single glitch (0.545, 55.0, 0.545) kept a trial's trip at
    # 0.5 % SOC; scaled with the rest, the glitch is out of range and nulled by clean_soc
    if within.mean() < SOC_FRACTION_SHARE:
        return soc, []
    lo, hi = np.quantile(soc[good][within], [0.0, 1.0])
    return soc * 100.0, [
        CleaningEvent("soc_fraction_scaled", "repaired", int(good.sum()), f"SOC between {lo:.3g} and {hi:.3g} on {100 * within.mean():.0f} % of the trip: a fraction, scaled to percent")
    ]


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


AMBIENT_MEDIAN_MAX_C = 50.0
"""A trip's median ambient temperature above this is no air temperature in degC (the hottest
ever recorded is 56.7): a sensor in degF (from 50 degF = 10 degC on) or not an ambient sensor."""


def clean_temperature(temp_c, t_s) -> tuple[np.ndarray, list[CleaningEvent]]:
    """Null ambient temperatures outside -60..60 degC and interpolate them; a trip in another unit nulled whole.

    A trial's trip logged in degF was partly "repaired" sample by sample (the values above 60
    interpolated from the other degF values, the trip stored at 58.7 degC), or reported
    "interpolated" where nothing was left to interpolate from.
    """
    x = np.asarray(temp_c, float).copy()
    finite = np.isfinite(x)
    if x.size and not finite.any():
        # said, not silently passed: a trial's heater fleet logged without it was diagnosed
        # "nothing is missing" (the diagnosis now lists what it cannot test, too)
        return x, [
            CleaningEvent(
                "ambient_temp_missing", "flagged", int(x.size),
                "no ambient temperature on the whole trip: what depends on it (cabin heating and cooling, rolling resistance in the cold, air density) cannot be modelled for it",
            )
        ]  # fmt: skip
    if finite.sum() >= 10 and (median := float(np.median(x[finite]))) > AMBIENT_MEDIAN_MAX_C:
        hint = f" (in degF? ({median:.0f} - 32) / 1.8 = {(median - 32) / 1.8:.0f} degC)" if median < 140 else ""
        return np.full_like(x, np.nan), [
            CleaningEvent(
                "ambient_temp_implausible", "nulled", int(finite.sum()),
                f"median ambient temperature {median:.1f} over the trip: not degC{hint}; the trip's temperature left unknown",
            )
        ]  # fmt: skip
    bad = finite & ((x < -60) | (x > 60))
    events = []
    if bad.any():
        x[bad] = np.nan
        left = np.isfinite(x).any()
        events.append(
            CleaningEvent(
                "ambient_temp_out_of_range", "repaired" if left else "nulled", int(bad.sum()),
                "ambient temperature outside -60..60 degC; " + ("interpolated" if left else "no value left to interpolate from"),
            )
        )  # fmt: skip
    if np.isfinite(x).any():
        x, _ = interpolate_nans(x, t_s)
    return x, events
