"""Candidate terms: each catalogue effect as its own physical column of battery power [W].

Every effect of ``../shared/spec/physics_catalogue.md`` (but ``unexplained``,
``battery_resistance`` and ``grade_bias``) is a function from the per-sample
state to one or more columns whose coefficients have a physical meaning and
physical bounds (diagnosis_notes.md: "each catalogue effect as its own
physical term"; "bounded coefficients"). A wheel-side effect passes through
the baseline drivetrain: divided by eta_drive in traction, times eta_regen in
regen. Threshold effects (regen cutoff speed, SOC limit, regen power cap,
heating set-point) are families over a grid, profiled by the selection.

Each term also names the covariate its null scrambles (``null_kind``):
``trip`` permutes a trip-level covariate across trips, ``shift`` circularly
shifts a within-trip covariate inside each trip, so the null column has the
same shape and sign as the real one but no physical alignment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.constants import (
    AIR_DENSITY_BASELINE_KG_M3,
    GAS_CONSTANT_DRY_AIR_J_KGK,
    GRAVITY_MPS2,
    KELVIN_OFFSET,
    STANDARD_PRESSURE_PA,
)

T_REF_K = STANDARD_PRESSURE_PA / (GAS_CONSTANT_DRY_AIR_J_KGK * AIR_DENSITY_BASELINE_KG_M3)
"""Temperature at which dry air at standard pressure has the baseline's 1.20 kg/m^3 (about 21 degC)."""

STANDING_MPS = 0.3
LOW_ADHESION = {"wet": 0.8, "snow": 0.5, "ice": 0.3}
"""Adhesion coefficients mu on low-adhesion roads relative to dry (1.0), seed 003 (0.8 / 0.5 / 0.3)."""
DRIVEN_AXLE_SHARE = 0.55
"""Share of the weight on the driven axle: the adhesion limit is mu x share x m g."""


def rolling_temperature_shape(temp_c):
    """f_r(T) / f_r(20 degC) from seed 001 eq. (8): f_r = 8.53e-7 T^2 - 1.50e-4 T + 0.0135.

    >>> round(float(rolling_temperature_shape(0.0)), 3)
    1.238
    """
    t = np.asarray(temp_c, float)
    f = 8.53e-7 * t * t - 1.50e-4 * t + 0.0135
    f20 = 8.53e-7 * 400 - 1.50e-4 * 20 + 0.0135
    return f / f20


@dataclass
class State:
    """Per-sample quantities the terms are built from (SI), for one fleet."""

    v: np.ndarray  # speed [m/s]
    a: np.ndarray  # acceleration [m/s^2]
    grade_pct: np.ndarray
    temp_c: np.ndarray  # ambient, NaN where unknown
    soc_pct: np.ndarray
    heading_deg: np.ndarray
    surface: np.ndarray  # strings or None
    condition: np.ndarray
    mass_kg: np.ndarray  # per sample, the vehicle's
    cr: np.ndarray
    cda_m2: np.ndarray
    eta_drive: np.ndarray
    eta_regen: np.ndarray
    wheel_w: np.ndarray  # baseline wheel power
    trip: np.ndarray  # trip code per sample, samples in trip order
    altitude_m: np.ndarray | None = None  # smoothed altitude above sea level, NaN where unknown
    aux_from_table: np.ndarray | None = None  # per sample: the vehicle's constant aux power is the table's, not identified
    vehicle: np.ndarray | None = None  # per sample: vehicle_id
    elapsed_s: np.ndarray | None = None  # per sample: time since the trip's start [s]

    @property
    def traction(self) -> np.ndarray:
        return self.wheel_w >= 0.0

    def drivetrain(self, wheel_side_w: np.ndarray) -> np.ndarray:
        """Battery-side power of an extra wheel-side power, through the baseline drivetrain."""
        return np.where(self.traction, wheel_side_w / self.eta_drive, wheel_side_w * self.eta_regen)

    @property
    def regen_battery_w(self) -> np.ndarray:
        """Baseline battery power recovered in braking (<= 0), 0 in traction."""
        return np.where(self.traction, 0.0, self.wheel_w * self.eta_regen)

    @property
    def rolling_w(self) -> np.ndarray:
        alpha = np.arctan(self.grade_pct / 100.0)
        return self.mass_kg * GRAVITY_MPS2 * self.cr * np.cos(alpha) * self.v

    @property
    def grade_w(self) -> np.ndarray:
        alpha = np.arctan(self.grade_pct / 100.0)
        return self.mass_kg * GRAVITY_MPS2 * np.sin(alpha) * self.v

    @property
    def aero_w(self) -> np.ndarray:
        return 0.5 * AIR_DENSITY_BASELINE_KG_M3 * self.cda_m2 * self.v**3


@dataclass(frozen=True)
class Term:
    """One candidate effect: columns from the state, bounds, and what its coefficients mean."""

    effect: str
    columns: Callable[[State, float | None], np.ndarray]  # (n, k) for a threshold value
    names: tuple[str, ...]  # coefficient names
    bounds: tuple[tuple[float, float], ...]
    null_kind: str  # trip | shift
    null_field: str  # the State field the null scrambles
    grid: tuple[float, ...] = ()  # threshold values to profile (empty: none)
    threshold_name: str = ""
    # A second threshold profiled with the first (the threshold is then the pair): the onset
    # of cooling, which no fixed offset from the heating threshold describes on every car.
    grid2: tuple[float, ...] = ()
    threshold2_name: str = ""
    per_trip: bool = False
    active: Callable[[State, float | None], np.ndarray] | None = None  # where it acts (location)
    where: str = ""
    parameters: Callable[[dict, float | None, dict], dict] = field(default=lambda c, th, ctx: dict(c))
    explanation: Callable[[dict], str] = field(default=lambda p: "")
    # Relative 95 % uncertainty of a parameter from an input the term must assume because no
    # log states it, combined in quadrature with the statistical interval.
    assumed_rel_95: dict[str, float] = field(default_factory=dict)
    # A per-trip unknown on a trip never fitted: the mean of the "vehicle"'s fitted trips or of the "fleet"'s.
    unseen_trip_mean: str = "vehicle"
    # The columns the "shift" null scrambles, where they must differ from the term's own: a
    # constant column is the same however it is shifted, so its null would take its gain too.
    null_columns: Callable[[State, float | None], np.ndarray] | None = None
    # A property of each vehicle's own hardware (a bus's heater and motor are not a car's): the
    # selection also tries it fitted per vehicle, and keeps that where it predicts held-out trips better.
    vehicle_specific: bool = False
    # The threshold is a property of each vehicle's hardware (an inverter's regen cap, a motor's
    # cutoff speed): the selection also tries one threshold per vehicle (``with_vehicle_thresholds``).
    vehicle_thresholds: bool = False
    # Set on the per-vehicle-threshold form of a term: the fleet-wide term it was made from.
    fleet_term: Term | None = None


def _col(x):
    return np.asarray(x, float)[:, None]


@dataclass(frozen=True)
class ByVehicle:
    """A threshold per vehicle: ((vehicle_id, value), ...) in the fleet's vehicle order.

    A value of None: the vehicle shows no such limit (its column is zero). ``unfitted``: vehicles
    with no battery trip, which keep the fleet-wide value for their predictions but are not
    reported as measured.
    """

    values: tuple[tuple[str, float | None], ...]
    unfitted: tuple[str, ...] = ()

    def replaced(self, vehicle_id: str, value: float | None) -> ByVehicle:
        return ByVehicle(tuple((v, value if v == vehicle_id else t) for v, t in self.values), self.unfitted)

    def measured(self) -> dict[str, float | None]:
        return {v: t for v, t in self.values if v not in self.unfitted}

    def __str__(self) -> str:
        return ", ".join(f"{v} {'none' if t is None else f'{t:g}'}" for v, t in self.measured().items())


def with_vehicle_thresholds(term: Term) -> Term:
    """The term with one threshold per vehicle (a ``ByVehicle``) and one set of coefficients.

    Its columns are the fleet term's, each vehicle's samples at that vehicle's threshold; its
    parameters are the fleet term's at the median threshold, with ``<threshold>_by_vehicle``.
    """

    def per_vehicle(fn, st: State, th: ByVehicle) -> np.ndarray:
        parts = [fn(st, t) * (st.vehicle == v)[:, None] for v, t in th.values if t is not None]
        return sum(parts) if parts else np.zeros((st.v.size, len(term.names)))

    def columns(st: State, th: ByVehicle) -> np.ndarray:
        return per_vehicle(term.columns, st, th)

    def active(st: State, th: ByVehicle) -> np.ndarray:
        return np.logical_or.reduce([np.zeros(st.v.size, bool)] + [term.active(st, t) & (st.vehicle == v) for v, t in th.values if t is not None])

    def parameters(c: dict, th: ByVehicle, ctx: dict) -> dict:
        found = {v: t for v, t in th.measured().items() if t is not None}
        median = float(np.median(list(found.values()))) if found else float("nan")
        return term.parameters(c, median, ctx) | {
            f"{term.threshold_name}_by_vehicle": found,
            "vehicles_without_limit": [v for v, t in th.measured().items() if t is None],
        }

    def explanation(p: dict) -> str:
        per = ", ".join(f"{v} {t:g}" for v, t in p[f"{term.threshold_name}_by_vehicle"].items())
        none = p.get("vehicles_without_limit") or []
        return term.explanation(p) + (
            f"; the threshold is each vehicle's own ({per}; {term.threshold_name} is their median"
            + (f"; none found on {', '.join(none)}, whose data are as well explained without it" if none else "") + ")"
        )

    null_columns = None if term.null_columns is None else (lambda st, th: per_vehicle(term.null_columns, st, th))
    return replace(
        term, columns=columns, active=active, parameters=parameters, explanation=explanation, null_columns=null_columns,
        vehicle_thresholds=False, fleet_term=term,
    )


def air_density_kg_m3(temp_c, altitude_m):
    """Dry-air density [kg/m^3] at ambient temperature [degC] and altitude [m], seed 001 sec. 2.1.1.

    rho = p / (R_dry T) with the isothermal barometric pressure
    p = p0 exp(-g z / (R_dry T)) at standard sea-level pressure p0. Unknown
    temperature counts as the baseline's reference temperature, unknown
    altitude as sea level.

    >>> round(float(air_density_kg_m3(0.0, 0.0)), 3), round(float(air_density_kg_m3(20.0, 500.0)), 3)
    (1.292, 1.135)
    """
    t = np.asarray(temp_c, float)
    t_k = np.where(np.isfinite(t), t + KELVIN_OFFSET, T_REF_K)
    z = np.nan_to_num(np.asarray(altitude_m, float))
    p = STANDARD_PRESSURE_PA * np.exp(-GRAVITY_MPS2 * z / (GAS_CONSTANT_DRY_AIR_J_KGK * t_k))
    return p / (GAS_CONSTANT_DRY_AIR_J_KGK * t_k)


DENSITY_SCALE_PLAUSIBLE = (0.7, 1.3)
"""The fitted share of p / (R T)'s departure from 1.20 kg/m3 that air itself can give: weather's
pressure (about 1 % sd) and a wrong CdA scale the density as a whole, not its departure."""


def _density_scale_note(scale: float) -> str:
    """The caution for a density scale that air cannot have (an outside trial, the vehicle table
    blank: 1.55 on a fleet whose rolling resistance rose in the cold)."""
    lo, hi = DENSITY_SCALE_PLAUSIBLE
    if lo <= scale <= hi:
        return ""
    return (
        f"; but the fitted density moves {scale:.2f} times as much with temperature and altitude as p / (R T) says, which air cannot do: "
        "the term is likely standing in for another loss that grows in the cold (rolling_temperature, a heater) or with altitude"
    )


def _air_density(st: State, _):
    # the whole departure from rho0, pressure at the road's altitude included: at 500 m the
    # air is 6 % thinner at any temperature, which a temperature-only term would miss
    # (and, with its coefficient bounded at >= 0, could not follow)
    z = st.altitude_m if st.altitude_m is not None else np.zeros(st.v.size)
    return _col(st.drivetrain(st.aero_w * (air_density_kg_m3(st.temp_c, z) / AIR_DENSITY_BASELINE_KG_M3 - 1.0)))


def _rolling_temperature(st: State, _):
    t = np.where(np.isfinite(st.temp_c), st.temp_c, 20.0)
    return _col(st.drivetrain(st.rolling_w * (rolling_temperature_shape(t) - 1.0)))


def _rolling_speed(st: State, _):
    return _col(st.drivetrain(st.rolling_w * st.v * 3.6 / 160.0))


SURFACES_SCALED = ("city_smooth", "rural_smooth", "rural_coarse", "cobblestone")


def _rolling_surface(st: State, _):
    return np.column_stack([st.drivetrain(st.rolling_w * (st.surface == s)) for s in SURFACES_SCALED])


def _inertia(st: State, _):
    return _col(st.drivetrain(st.mass_kg * st.a * st.v))


def _payload(st: State, _):
    """Battery power per kg of payload: acceleration and rolling (seed 001 eqs. (1)-(2)), not grade.

    A payload raises the grade force too, but the grade here comes from GPS altitude, whose
    errors (noise, drift, the smoothing's flattened slopes) sit in the residual in proportion
    to the grade power itself: a per-trip mass fitted on that column took them up. On an
    outside fleet with 3 m of slow altitude drift the payload (0-450 kg a trip) was missed and
    named rotational_inertia and powertrain_loss instead; without the grade part it is found
    (p 1e-9, trip MAPE 4.4 -> 1.5 %), and on our fleets the per-trip estimates follow the
    truth more closely (r 0.94 / 0.88 -> 0.97 / 0.96), the inertia and null cells unchanged.
    (Half the grade part was not enough.) The fleet-wide grade scale of the base model keeps
    the mean share of the hills.
    """
    alpha = np.arctan(st.grade_pct / 100.0)
    per_kg = (st.a + GRAVITY_MPS2 * st.cr * np.cos(alpha)) * st.v
    return _col(st.drivetrain(per_kg))


def _wind(st: State, _):
    h = np.radians(np.nan_to_num(st.heading_deg))
    base = AIR_DENSITY_BASELINE_KG_M3 * st.cda_m2 * st.v**2  # dP / d(headwind) at small wind
    has_heading = np.isfinite(st.heading_deg)
    along = np.where(has_heading, np.cos(h), 1.0)
    across = np.where(has_heading, np.sin(h), 0.0)
    return np.column_stack([st.drivetrain(base * along), st.drivetrain(base * across)])


def _powertrain_loss(st: State, _):
    """Idle, copper and speed losses (seed 001 eqs. (14)-(16)): k0 + k2 F^2 + k1 v, F = P_wheel / v.

    The idle loss k0 is drawn moving or standing. Where the vehicle's constant aux power was
    identified by `fit` it already holds k0 (a constant is a constant), so there the idle
    column is standstill only, the one part of it the identified constant does not take
    for certain. (Standstill-only everywhere put k0 of the moving samples into the speed
    term: k1 came out 1.2-1.9x the truth on the matrix's powertrain fleets.)
    """
    return _powertrain_columns(st, idle_moving=st.aux_from_table if st.aux_from_table is not None else False)


def _powertrain_null_columns(st: State, _):
    """The powertrain columns with the idle loss at standstill only: shifted in time, a constant
    would stay where it was, and the null would explain the idle loss as well as the term."""
    return _powertrain_columns(st, idle_moving=False)


def _powertrain_columns(st: State, idle_moving) -> np.ndarray:
    """[idle, (F / 1 kN)^2 moving, v moving]; the idle column is 1 at standstill and where ``idle_moving``."""
    standing = st.v < STANDING_MPS
    force = np.where(st.v > STANDING_MPS, st.wheel_w / np.maximum(st.v, STANDING_MPS), 0.0)
    return np.column_stack([(standing | idle_moving).astype(float), (force / 1000.0) ** 2 * ~standing, st.v * ~standing])


def _cutoff(st: State, c_kmh):
    return _col(-st.regen_battery_w * (st.v * 3.6 < c_kmh))


def _soc_limit(st: State, s_pct):
    return _col(-st.regen_battery_w * (np.nan_to_num(st.soc_pct, nan=-1.0) > s_pct))


def _power_cap(st: State, cap_kw):
    return _col(np.clip(-st.regen_battery_w - cap_kw * 1000.0, 0.0, None))


HEATER_WARMUP_S = 300.0
"""Time constant [s] of a cabin heater's start-up draw above its steady draw. A cold cabin (its air,
seats and trim at ambient) is heated at full power until it nears the set point: the BMW i3's
logged heater draws about twice its steady power in the first 5 minutes of its cold trips (TripB37
at -3 degC: 4.5 kW, then 2.9, 2.3, 2.3 kW per 5 minutes; TripB38 and TripB11 alike), decaying with
120-260 s; two outside generators used 300 and 600 s. One fixed constant: what a trip's energy
sees is the extra draw's integral, which the fitted amplitude carries."""


def _aux(st: State, thresholds):
    """Heating below, cooling above their onsets [K of ambient], and the heater's start-up extra.

    The start-up column is the heating column times exp(-t / ``HEATER_WARMUP_S``): the
    extra draw grows with how far the cabin starts below its set point (the ambient below
    the onset), as the steady draw does.
    """
    t_heat_c, t_cool_c = thresholds
    t = np.where(np.isfinite(st.temp_c), st.temp_c, 20.0)
    heating = np.clip(t_heat_c - t, 0.0, None)
    elapsed = np.nan_to_num(st.elapsed_s, nan=np.inf) if st.elapsed_s is not None else np.full(t.size, np.inf)
    return np.column_stack([heating, np.clip(t - t_cool_c, 0.0, None), heating * np.exp(-np.maximum(elapsed, 0.0) / HEATER_WARMUP_S)])


def _cr_ratio_0c(scale: float) -> float:
    """Cr at 0 degC over Cr at 20 degC for the fitted scale of the seed 001 eq. (8) shape."""
    return 1.0 + scale * (rolling_temperature_shape(0.0) - 1.0)


def _watts(x) -> str:
    """A load for a sentence: ``1234 W``, or ``unknown`` where no data supports it (null)."""
    return "unknown" if x is None else f"{x:.0f} W"


def _aux_w(c: dict, th, temp_c: float) -> float:
    """The climate load of the ``auxiliary_load`` term at one temperature [W], above the constant load."""
    return c["heating_w_per_k"] * max(th[0] - temp_c, 0.0) + c["cooling_w_per_k"] * max(temp_c - th[1], 0.0)


def _slip(st: State, _):
    mu = np.array([LOW_ADHESION.get(c, 0.0) if isinstance(c, str) else 0.0 for c in st.condition])
    low = mu > 0
    force = np.where(st.traction & (st.v > STANDING_MPS), st.wheel_w / np.maximum(st.v, STANDING_MPS), 0.0)
    usage = np.clip(np.where(low, force / (np.where(low, mu, 1.0) * DRIVEN_AXLE_SHARE * st.mass_kg * GRAVITY_MPS2), 0.0), 0.0, 0.95)
    # slip grows without bound as the force nears the adhesion limit: s ~ -ln(1 - u); the
    # excess over dry adhesion at the same force is what the baseline leaves out
    usage_dry = np.clip(force / (DRIVEN_AXLE_SHARE * st.mass_kg * GRAVITY_MPS2), 0.0, 0.95)
    slip = -np.log1p(-usage) + np.log1p(-usage_dry)
    return _col(np.where(low, slip * st.wheel_w.clip(min=0) / st.eta_drive, 0.0))


def _braking_below(st, c):
    return (~st.traction) & (st.v * 3.6 < c)


TERMS: tuple[Term, ...] = (
    Term(
        "regen_low_speed_cutoff", _cutoff, ("share_lost",), ((0.5, 1.2),), "shift", "v",
        grid=tuple(float(x) / 2 for x in range(8, 51)), threshold_name="cutoff_speed_kmh",
        active=_braking_below, vehicle_thresholds=True,
        parameters=lambda c, th, ctx: {"cutoff_speed_kmh": th, "share_of_regen_lost": c["share_lost"]},
        explanation=lambda p: f"braking below {p['cutoff_speed_kmh']:.1f} km/h returns no energy; the baseline assumed recovery down to standstill"
        + (
            f" (only {100 * p['share_of_regen_lost']:.0f} % of the recovery predicted below it is missing: cutoff and share trade off,"
            " and a lower cutoff losing all of it may fit about as well)"
            if p["share_of_regen_lost"] < 0.75 else ""
        ),
    ),
    Term(
        # loses at least half the recovery above its threshold, as the cutoff below its own: a limit is
        # a limit (an outside wind fleet took 5 % of the regeneration above 94.5 % SOC as one, its
        # threshold's interval spanning 79.5-95.5 %); a true fade over a few % of SOC fits a share near 1
        "regen_soc_limit", _soc_limit, ("share_lost",), ((0.5, 1.2),), "trip", "soc_pct",
        grid=tuple(float(x) / 2 for x in range(160, 197)), threshold_name="soc_threshold_pct",
        active=lambda st, s: (~st.traction) & (np.nan_to_num(st.soc_pct, nan=-1.0) > s),
        parameters=lambda c, th, ctx: {"soc_threshold_pct": th, "share_of_regen_lost": c["share_lost"]},
        explanation=lambda p: (
            f"regeneration is limited above {p['soc_threshold_pct']:g} % SOC ({100 * p['share_of_regen_lost']:.0f} % of it lost); the baseline recovered at any charge"
            if not p["share_of_regen_lost"] >= 1.005  # as printed: 100 % or less
            else f"regeneration stops above {p['soc_threshold_pct']:g} % SOC; the baseline recovered at any charge (the fitted share lost, "
            f"{p['share_of_regen_lost']:.2f}, is more than all of it: the baseline's predicted recovery there is that much short of what was lost)"
        ),
    ),
    Term(
        "regen_power_limit", _power_cap, ("share_lost",), ((0.5, 1.2),), "shift", "columns",
        grid=tuple(float(x) for x in (*range(5, 61, 2), 65, 70, 80, 90, 100)), threshold_name="max_regen_power_kw",
        active=lambda st, cap: -st.regen_battery_w > cap * 1000.0, vehicle_thresholds=True,
        parameters=lambda c, th, ctx: {"max_regen_power_kw": th, "share_of_regen_lost": c["share_lost"]},
        explanation=lambda p: f"regenerative braking is capped at {p['max_regen_power_kw']:.0f} kW at the battery; the baseline recovered hard braking in full"
        + (
            f" ({100 * p['share_of_regen_lost']:.0f} % of the recovery predicted above the cap is missing: more than all of it, because the"
            " filtered speed flattens the braking peaks the cap clips, so the baseline's predicted excess is short of the real one)"
            if p["share_of_regen_lost"] > 1.02 else ""
        ),
    ),
    Term(
        # (slopes up to 1 kW/K: a midibus heating a 20 K difference draws 10-20 kW)
        "auxiliary_load", _aux, ("heating_w_per_k", "cooling_w_per_k", "warmup_w_per_k"), ((0.0, 1000.0), (0.0, 1000.0), (0.0, 2000.0)), "trip", "temp_c",
        grid=tuple(float(x) / 2 for x in range(24, 49)), threshold_name="heating_below_c",
        grid2=tuple(float(x) / 2 for x in range(32, 73)), threshold2_name="cooling_above_c",
        active=lambda st, th: np.isfinite(st.temp_c) & ((st.temp_c < th[0]) | (st.temp_c > th[1])),
        parameters=lambda c, th, ctx: {
            # the climate load itself, on top of the constant auxiliary power the baseline has
            "aux_power_w_at_0c": _aux_w(c, th, 0.0),
            "aux_power_w_at_20c": _aux_w(c, th, 20.0),
            "aux_power_w_at_30c": _aux_w(c, th, 30.0),
            "heating_w_per_k": c["heating_w_per_k"], "cooling_w_per_k": c["cooling_w_per_k"],
            "heating_below_c": th[0], "cooling_above_c": th[1],
            # the heater's extra draw at a trip's start at 0 degC, above its steady draw, decaying
            # with warmup_time_constant_s
            "warmup_w_per_k": c["warmup_w_per_k"], "warmup_extra_w_at_0c": c["warmup_w_per_k"] * max(th[0], 0.0),
            "warmup_time_constant_s": HEATER_WARMUP_S,
            "constant_aux_power_w": ctx.get("aux_w", float("nan")),
            "constant_aux_power_w_by_vehicle": ctx.get("aux_w_by_vehicle", {}),
        },
        vehicle_specific=True,
        explanation=lambda p: f"cabin heating and cooling draw power that depends on the ambient temperature ({_watts(p['aux_power_w_at_0c'])} at 0 degC, {_watts(p['aux_power_w_at_20c'])} at 20 degC above the constant load), also when standing"
        + (f"; a cold cabin draws {_watts(p['warmup_extra_w_at_0c'])} more at a trip's start (at 0 degC), fading over about {HEATER_WARMUP_S / 60:.0f} minutes" if (p.get("warmup_extra_w_at_0c") or 0.0) >= 50.0 else "")
        + "; the baseline had a constant auxiliary load",
    ),
    Term(
        "air_density", _air_density, ("scale",), ((0.0, 3.0),), "trip", "temp_c",
        active=lambda st, _: st.v > 15.0,
        parameters=lambda c, th, ctx: {
            "density_scale": c["scale"], "at_altitude_m": ctx["altitude_m"],
            **{f"rho_kg_m3_at_{t}c": AIR_DENSITY_BASELINE_KG_M3 + c["scale"] * (float(air_density_kg_m3(t, ctx["altitude_m"])) - AIR_DENSITY_BASELINE_KG_M3) for t in (0, 20)},
        },
        explanation=lambda p: f"air density follows temperature and altitude (rho = p / (R T): {p['rho_kg_m3_at_0c']:.3f} kg/m3 at 0 degC, {p['rho_kg_m3_at_20c']:.3f} at 20 degC, at the fleet's median altitude {p['at_altitude_m']:.0f} m, standard sea-level pressure assumed); the baseline used 1.20 kg/m3 everywhere"
        + _density_scale_note(p["density_scale"]),
        # Sea-level pressure is not logged: weather moves it by about 1 % (sd), which scales the
        # density as a whole and so looks exactly like an error in the vehicle table's CdA; the
        # data cannot fix it, so the density intervals carry it (2 %, 95 %).
        assumed_rel_95={"rho_kg_m3_at_0c": 0.02, "rho_kg_m3_at_20c": 0.02},
    ),
    Term(
        "rolling_temperature", _rolling_temperature, ("scale",), ((0.0, 4.0),), "trip", "temp_c",
        # where Cr is off its 20 degC value by more than 5 %: below 15 degC and above 25 degC (the
        # warm side too: an outside fleet's 27-30 degC trips, 1.4-2.1 % better with the term, were
        # left out of its significance test, which then missed a cold Cr ratio of 1.32 at p 0.077)
        active=lambda st, _: (st.v > 0.5) & (np.abs(rolling_temperature_shape(np.nan_to_num(st.temp_c, nan=20.0)) - 1.0) > 0.05),
        # one shape for the fleet on each vehicle's own Cr (cr_at_0c / _20c: at the fleet's mean Cr)
        parameters=lambda c, th, ctx: {
            "cr_at_0c": ctx["cr"] * _cr_ratio_0c(c["scale"]), "cr_at_20c": ctx["cr"], "shape_scale": c["scale"],
            "cr_ratio_0c_to_20c": _cr_ratio_0c(c["scale"]),
            "cr_at_0c_by_vehicle": {v: cr * _cr_ratio_0c(c["scale"]) for v, cr in ctx.get("cr_by_vehicle", {}).items()},
        },
        explanation=lambda p: f"rolling resistance rises in the cold (Cr {p['cr_at_0c']:.4f} at 0 degC vs {p['cr_at_20c']:.4f} at 20 degC, seed 001 eq. (8)); the baseline kept Cr constant",
    ),
    Term(
        # it acts wherever the vehicle rolls; its p is taken over the trips with some driving above
        # 30 km/h, where the speed part is a fifth of the rolling power or more (a gate at 20 m/s,
        # 72 km/h, left a city bus and a delivery van no trip to test: p = 1 at a 3.8 % gain)
        "rolling_speed", _rolling_speed, ("scale",), ((0.0, 3.0),), "shift", "v",
        active=lambda st, _: st.v > 30.0 / 3.6,
        parameters=lambda c, th, ctx: {"speed_coefficient_per_kmh": c["scale"] / 160.0},
        explanation=lambda p: f"rolling resistance grows with speed, Cr (1 + {p['speed_coefficient_per_kmh']:.5f} v[km/h]) (seed 000 eq. (3)); the baseline kept it constant",
    ),
    Term(
        "rolling_surface", _rolling_surface, tuple(f"extra_{s}" for s in SURFACES_SCALED), tuple((0.0, 1.5) for _ in SURFACES_SCALED), "shift", "surface",
        active=lambda st, _: np.isin(st.surface.astype(str), SURFACES_SCALED),
        parameters=lambda c, th, ctx: {f"factor_{s}": 1.0 + c[f"extra_{s}"] for s in SURFACES_SCALED} | {"factor_highway": 1.0},
        explanation=lambda p: "rolling resistance depends on the road surface (" + ", ".join(f"{k[7:]} x{v:.2f}" for k, v in p.items() if k.startswith("factor_") and k != "factor_highway" and v is not None) + "); the baseline used one Cr everywhere",
    ),
    Term(
        "rotational_inertia", _inertia, ("extra",), ((0.0, 0.3),), "shift", "a",
        active=lambda st, _: np.abs(st.a) > 0.5,
        parameters=lambda c, th, ctx: {"mass_factor": 1.0 + c["extra"]},
        explanation=lambda p: f"rotating parts add inertia: effective mass {p['mass_factor']:.3f} x m in acceleration only (seed 001 eq. (2)); the baseline used m",
    ),
    Term(
        # copper loss in wheel force^2: seed 001 eq. (15) has 4.2e-3 W/(N m)^2 of wheel torque in
        # all, about 460 W/kN^2 at a 0.33 m wheel; the bound leaves room above that (at 200 an
        # outside fleet's 126-194 W/kN^2 car, van and SUV ran into it)
        "powertrain_loss", _powertrain_loss, ("idle_w", "copper_w_per_kn2", "speed_w_per_mps"), ((0.0, 3000.0), (0.0, 1000.0), (0.0, 200.0)), "shift", "columns",
        active=lambda st, _: np.ones(st.v.size, bool),
        null_columns=_powertrain_null_columns,
        parameters=lambda c, th, ctx: dict(c),
        vehicle_specific=True,
        explanation=lambda p: f"powertrain losses depend on torque and speed, with an idle loss of {max(p['idle_w'], 0.0):.0f} W (seed 001 eqs. (14)-(16)); the baseline had one constant efficiency",
    ),
    Term(
        "wheel_slip", _slip, ("slip_coefficient",), ((0.0, 0.5),), "trip", "condition",
        active=lambda st, _: np.isin(st.condition.astype(str), list(LOW_ADHESION)) & st.traction,
        parameters=lambda c, th, ctx: {"slip_coefficient": c["slip_coefficient"]},
        explanation=lambda p: "strong accelerations on wet, snowy or icy roads lose power to tyre slip (seed 003); the baseline assumed full adhesion",
    ),
    Term(
        "payload_mass", _payload, ("payload_kg",), ((0.0, 2000.0),), "trip", "trip", per_trip=True,
        active=lambda st, _: st.v > 0.5,
        explanation=lambda p: "trips carry payload the log does not state: the mass-proportional terms (rolling, acceleration; and grade, which the term leaves to the baseline because GPS grade errors would bias it) are larger than the curb mass gives",
    ),
    Term(
        # A trip's mean wind near the ground rarely passes 10 m/s in either component (a fresh
        # breeze at 10 m height is 8-11 m/s, and it is weaker at a car's height): per-trip "winds"
        # of 15-19 m/s, all one way, are a road-load error the term would otherwise take (BMW i3).
        "wind", _wind, ("wind_along_north_ms", "wind_along_east_ms"), ((-10.0, 10.0), (-10.0, 10.0)), "trip", "trip", per_trip=True,
        active=lambda st, _: st.v > 8.0,
        # a prevailing wind belongs to the region and season, not the vehicle, and a vehicle's few
        # trips give a noisy mean of it
        unseen_trip_mean="fleet",
        explanation=lambda p: (
            "wind not in the log changes the aerodynamic drag per trip, with a sign that follows the heading against the wind; "
            "the per-trip headwinds come without intervals: a trip's headwind also takes the road-load error the whole trip shares, "
            "which no within-trip variance sees (intervals built that way held the true wind on only 76-82 % of trips)"
        ),
    ),
)

TERM_BY_EFFECT = {t.effect: t for t in TERMS}

CONFUSABLE = (
    frozenset({"air_density", "rolling_temperature"}),
    frozenset({"payload_mass", "rotational_inertia"}),
    frozenset({"auxiliary_load", "rolling_temperature"}),
)
