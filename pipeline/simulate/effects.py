"""Concealed effects: physics the baseline leaves out, one ``Effect`` per catalogue id.

    effects = make_effects(("wind", "auxiliary_load"), rng)
    forward_power(vehicle, samples, effects)

Each entry of ``physics_catalogue.md`` that the simulator can conceal is here as
a pure physics function (SI, units in the names, the seed equation in the
docstring) and an effect object that books the difference between that
physics and the baseline as extra named power terms (forward.py). No logged
column states a concealed quantity: wind, payload, heater power and regen
limits stay in the truth; effects that would leak through a logged channel
name it in ``hides_columns`` (the fleet writes it null).

Effects that change the same baseline quantity are chained so that any
combination is exact, not a first-order sum:

- **road-load modifiers** (wind, air density, the three rolling-resistance
  effects, rotational inertia, payload) each change one field of a
  :class:`RoadLoadState` (mass, inertia factor, Cr, air density, headwind);
  an effect's wheel term is P(state with it) - P(state before it), the states
  built in registry order, so the terms add up to P(all) - P(baseline);
- **wheel slip** is computed on the traction force after every modifier;
- **regeneration limits** (low-speed cutoff, SOC limit, power cap) each
  reduce the recovered power left by the ones before them.

Parameters are drawn by :func:`make_effect` from a seeded generator within
ranges from the seeds; per-trip values (wind, payload, heater spread) come
from a generator keyed by the effect's ``trip_seed`` and the trip key
``vehicle_id/trip_id``, so they do not depend on the order trips are run in.

References (``../shared/seeds``): 000 Singapore EV study, 001 Wang et al.
(TU/e Lupo EL), 003 Le Thanh Nhan et al. (road adhesion), 004 Dhand & Pullen.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.constants import (
    AIR_DENSITY_BASELINE_KG_M3,
    GAS_CONSTANT_DRY_AIR_J_KGK,
    GRAVITY_MPS2,
    KELVIN_OFFSET,
    KMH_PER_MPS,
    STANDARD_PRESSURE_PA,
)
from pipeline.models.road_load import grade_angle_rad
from pipeline.schema import ROAD_SURFACES
from pipeline.simulate.forward import SampleInputs
from pipeline.simulate.vehicles import VehicleParams

MOVING_SPEED_MPS = 0.5  # "moving" for per-trip means (headwind) and torque (below: standstill)
STANDSTILL_SPEED_MPS = 0.05  # below this the brakes hold the car: no motor torque

# ---------------------------------------------------------------------------------------
# physics: pure functions in SI
# ---------------------------------------------------------------------------------------


def headwind_mps(heading_deg, wind_speed_mps, wind_from_deg):
    """Headwind component along the vehicle's course [m/s] (+ against the vehicle).

    h = W cos(heading - wind_from), with ``wind_from_deg`` the meteorological
    direction the wind blows from (0 = from the north, clockwise) and
    ``heading_deg`` the course (0 = north). Seed 001 eq. (4) writes the wind
    "in the vehicle driving direction" W_001 = -h.

    >>> float(headwind_mps(90.0, 5.0, 90.0))  # driving east into an east wind
    5.0
    """
    relative = np.deg2rad(np.asarray(heading_deg, dtype=float) - wind_from_deg)
    return wind_speed_mps * np.cos(relative)


def aerodynamic_drag_force_on_air_speed_n(
    speed_mps, headwind_mps_, drag_area_m2, air_density_kg_m3=AIR_DENSITY_BASELINE_KG_M3
):
    """Drag on the air speed [N]: F = 0.5 rho CdA (v + h) |v + h|, seed 001 eq. (4).

    With h the headwind component (so v - W of seed 001 with W = -h); the sign
    term makes a tailwind stronger than the vehicle push it.

    >>> round(float(aerodynamic_drag_force_on_air_speed_n(20.0, 5.0, 0.6)), 1)  # .5*1.2*.6*625
    225.0
    """
    air_speed = np.asarray(speed_mps, dtype=float) + headwind_mps_
    return 0.5 * air_density_kg_m3 * drag_area_m2 * air_speed * np.abs(air_speed)


def barometric_pressure_pa(altitude_m, ambient_temp_c, sea_level_pressure_pa=STANDARD_PRESSURE_PA):
    """Air pressure at altitude [Pa], isothermal barometric formula.

    p = p0 exp(-g z / (R_dry T)), T in kelvin (scale height about 8.3 km at 10 degC).

    >>> round(float(barometric_pressure_pa(500.0, 10.0)))
    95391
    """
    t_k = np.asarray(ambient_temp_c, dtype=float) + KELVIN_OFFSET
    return sea_level_pressure_pa * np.exp(
        -GRAVITY_MPS2 * np.asarray(altitude_m, dtype=float) / (GAS_CONSTANT_DRY_AIR_J_KGK * t_k)
    )


def air_density_kg_m3(ambient_temp_c, pressure_pa=STANDARD_PRESSURE_PA):
    """Dry-air density [kg/m3]: rho = p / (R_dry T), seed 001 sec. 2.1.1 (Fig. 2).

    Humidity is left out (minor, seed 001 sec. 2.1.1 after Picard et al. 2008).

    >>> round(float(air_density_kg_m3(20.0)), 4)  # 101325 / (287.05 * 293.15)
    1.2041
    """
    t_k = np.asarray(ambient_temp_c, dtype=float) + KELVIN_OFFSET
    return np.asarray(pressure_pa, dtype=float) / (GAS_CONSTANT_DRY_AIR_J_KGK * t_k)


def rolling_coefficient_eq8(ambient_temp_c):
    """Rolling coefficient of the Lupo EL on highway vs temperature [-], seed 001 eq. (8).

    f_r = 8.53e-7 T^2 - 1.50e-4 T + 0.0135, T in degC (fit to Table 2, -10 to 30 degC).

    >>> round(float(rolling_coefficient_eq8(20.0)), 6)  # 0.0135 - 0.003 + 0.000341
    0.010841
    """
    t = np.asarray(ambient_temp_c, dtype=float)
    return 8.53e-7 * t * t - 1.50e-4 * t + 0.0135


def rolling_temperature_factor(ambient_temp_c, slope_scale=1.0, reference_temp_c=20.0):
    """Cr(T) / Cr(T_ref) [-]: seed 001 eq. (8) relative to ``reference_temp_c``.

    factor = 1 + s (f_r(T) / f_r(T_ref) - 1); s = 1 is eq. (8) itself (+24.5 %
    at 0 degC against 20 degC), s scales the slope (seed 001: its fleet is
    steeper than Michelin's, Fig. 4).

    >>> round(float(rolling_temperature_factor(0.0)), 4)  # 0.0135 / 0.010841
    1.2452
    """
    ratio = rolling_coefficient_eq8(ambient_temp_c) / rolling_coefficient_eq8(reference_temp_c)
    return 1.0 + slope_scale * (ratio - 1.0)


def rolling_speed_factor(speed_mps, coefficient_per_kmh=1.0 / 160.0):
    """Cr(v) / Cr(0) [-] = 1 + c v_kmh, seed 000 eq. (3) (f = 0.01 (1 + v / 160)).

    >>> round(float(rolling_speed_factor(80.0 / 3.6)), 3)
    1.5
    """
    return 1.0 + coefficient_per_kmh * KMH_PER_MPS * np.asarray(speed_mps, dtype=float)


# seed 001 sec. 2.1.2: Cr relative to highway, estimated from its Table 2
SURFACE_ROLLING_FACTORS_001 = {
    "highway": 1.00,
    "city_smooth": 1.05,
    "rural_smooth": 1.15,
    "rural_coarse": 1.35,
    "cobblestone": 1.40,  # "Belgium block"
}


def rolling_surface_factor(road_surface, factors: Mapping[str, float]):
    """Cr(surface) / Cr(highway) [-], seed 001 sec. 2.1.2; ``road_surface`` strings.

    >>> rolling_surface_factor(np.array(["highway", "cobblestone"]), SURFACE_ROLLING_FACTORS_001)
    array([1. , 1.4])
    """
    surface = np.asarray(road_surface)
    out = np.ones(surface.shape, dtype=float)
    for name, factor in factors.items():
        out[surface == name] = factor
    return out


def powertrain_extra_loss_w(speed_mps, wheel_torque_nm, idle_w, speed_w_per_mps, torque_w_per_nm2):
    """Speed- and torque-dependent powertrain loss [W] on top of a constant efficiency.

    P = k0 + k1 v + k2 T_w^2: the idle loss k0 (friction and flux, present at
    standstill, 170 W in seed 001 eq. (14)), its growth with speed (the linear
    term of eq. (14)) and the copper loss in the wheel torque (the T_w^2 terms
    of eqs. (15)-(16); seed 003 eq. (7): efficiency falls at low load).

    >>> float(powertrain_extra_loss_w(10.0, 100.0, 200.0, 20.0, 1e-3))  # 200 + 200 + 10
    410.0
    """
    v = np.asarray(speed_mps, dtype=float)
    torque = np.asarray(wheel_torque_nm, dtype=float)
    return idle_w + speed_w_per_mps * v + torque_w_per_nm2 * torque * torque


def hvac_power_w(
    ambient_temp_c, heating_w_per_k, heating_setpoint_c, cooling_w_per_k, cooling_threshold_c
):
    """Cabin heating and cooling power drawn from the pack [W].

    P = a_heat max(0, T_set - T) + a_cool max(0, T - T_cool): a heat-loss
    conductance times the temperature deficit, the air conditioning alike
    (seed 001 sec. 2.4: auxiliary 210 W without heating; seed 000 sec. IV.B:
    857 W with air conditioning in Singapore).

    >>> float(hvac_power_w(0.0, 150.0, 16.0, 100.0, 24.0))  # 150 * 16
    2400.0
    """
    t = np.asarray(ambient_temp_c, dtype=float)
    return heating_w_per_k * np.maximum(heating_setpoint_c - t, 0.0) + cooling_w_per_k * np.maximum(
        t - cooling_threshold_c, 0.0
    )


# seed 003: adhesion coefficients of its simulations, high / medium / low grip
ADHESION_COEFFICIENT = {"dry": 1.0, "wet": 0.8, "snow": 0.5, "ice": 0.3}


def slip_ratio(utilisation, slip_scale):
    """Tyre slip ratio [-] at an adhesion utilisation u = F_x / (mu F_z) in [0, 1).

    Inverse of the exponential traction curve mu_x(s) = mu (1 - exp(-s / s0))
    (a Burckhardt-type curve, the shape of seed 003 Fig. 8 below its peak):
    s = -s0 ln(1 - u).

    >>> round(float(slip_ratio(0.5, 0.03)), 4)  # 0.03 ln 2
    0.0208
    """
    u = np.clip(np.asarray(utilisation, dtype=float), 0.0, 0.999)
    return -slip_scale * np.log1p(-u)


def slip_loss_power_w(traction_force_n, speed_mps, normal_load_n, mu, slip_scale, max_utilisation):
    """Power lost in tyre slip while driving [W], seed 003 (tire submodel).

    P = F_x (v_wheel - v) = F_x v s / (1 - s), the wheel turning faster than the
    car moves; s from :func:`slip_ratio` at u = F_x / (mu F_z), u capped at
    ``max_utilisation`` (traction control holds the slip near the curve's
    peak). Zero for braking and for F_x <= 0.

    >>> round(float(slip_loss_power_w(2000.0, 10.0, 10000.0, 0.3, 0.03, 0.95)), 1)  # u = 2/3
    681.6
    """
    force = np.maximum(np.asarray(traction_force_n, dtype=float), 0.0)
    u = np.minimum(force / (mu * np.asarray(normal_load_n, dtype=float)), max_utilisation)
    s = slip_ratio(u, slip_scale)
    return force * np.asarray(speed_mps, dtype=float) * s / (1.0 - s)


# ---------------------------------------------------------------------------------------
# road load as a state that effects modify
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RoadLoadState:
    """Road-load quantities of one trip; the baseline is curb mass, Cr, rho0, no wind."""

    mass_kg: float
    inertia_mass_factor: float
    rolling_coefficient: np.ndarray | float
    air_density_kg_m3: np.ndarray | float
    headwind_mps: np.ndarray | float


def baseline_road_load_state(vehicle: VehicleParams, samples: SampleInputs) -> RoadLoadState:
    """The state the baseline assumes (physics_catalogue.md)."""
    return RoadLoadState(
        mass_kg=samples.mass_kg,
        inertia_mass_factor=1.0,
        rolling_coefficient=vehicle.rolling_resistance_coefficient,
        air_density_kg_m3=AIR_DENSITY_BASELINE_KG_M3,
        headwind_mps=0.0,
    )


def road_load_force_n(vehicle: VehicleParams, samples: SampleInputs, state: RoadLoadState):
    """Wheel force [N] of a road-load state, seed 001 eq. (6) with m_eff = f m.

    F = m g Cr cos(alpha) + 0.5 rho CdA (v + h)|v + h| + m g sin(alpha) + f m a.
    """
    alpha = grade_angle_rad(samples.grade_pct)
    m = state.mass_kg
    return (
        m * GRAVITY_MPS2 * state.rolling_coefficient * np.cos(alpha)
        + aerodynamic_drag_force_on_air_speed_n(
            samples.speed_mps, state.headwind_mps, vehicle.drag_area_m2, state.air_density_kg_m3
        )
        + m * GRAVITY_MPS2 * np.sin(alpha)
        + state.inertia_mass_factor * m * samples.accel_mps2
    )


def road_load_power_w(vehicle: VehicleParams, samples: SampleInputs, state: RoadLoadState):
    """Wheel power [W] = road-load force * speed."""
    return road_load_force_n(vehicle, samples, state) * samples.speed_mps


def _trip_rng(trip_seed: int, trip_key: str) -> np.random.Generator:
    """Generator of one trip's values of an effect, independent of trip order."""
    return np.random.default_rng([trip_seed, zlib.crc32(trip_key.encode())])


TripSamples = Sequence[tuple[VehicleParams, SampleInputs]]  # what the answer key reads


def _fleet_vehicles(trips: TripSamples) -> dict[str, VehicleParams]:
    return {v.vehicle_id: v for v, _ in trips}


# ---------------------------------------------------------------------------------------
# effects
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ConcealedEffect:
    """Base of the concealed effects; see the module docstring for the chaining.

    ``upstream`` holds the effects of the same chain concealed before this one
    (set by :func:`link_effects`).
    """

    name: str = ""
    requires_soc: bool = False
    hides_columns: tuple[str, ...] = ()
    upstream: tuple[ConcealedEffect, ...] = ()
    reference: str = ""

    def wheel_terms_w(self, vehicle, samples):
        return {}

    def battery_terms_w(self, vehicle, samples, wheel_power_w, battery_power_w):
        return {}

    def parameters(self, trips: TripSamples) -> dict:
        """The answer key: parameter names as in diagnosis_report.md."""
        raise NotImplementedError

    def description(self) -> str:
        raise NotImplementedError


@dataclass(frozen=True, kw_only=True)
class RoadLoadEffect(ConcealedEffect):
    """An effect that changes one road-load quantity; its term is the change in P_wheel."""

    def modify(self, vehicle: VehicleParams, samples: SampleInputs, state: RoadLoadState):
        raise NotImplementedError

    def state_before(self, vehicle: VehicleParams, samples: SampleInputs) -> RoadLoadState:
        state = baseline_road_load_state(vehicle, samples)
        for effect in self.upstream:
            state = effect.modify(vehicle, samples, state)
        return state

    def wheel_terms_w(self, vehicle, samples):
        before = self.state_before(vehicle, samples)
        after = self.modify(vehicle, samples, before)
        return {
            "road_load": road_load_power_w(vehicle, samples, after)
            - road_load_power_w(vehicle, samples, before)
        }


@dataclass(frozen=True, kw_only=True)
class Wind(RoadLoadEffect):
    """Per-trip wind of speed U(0, max) and uniform direction, not logged (seed 001 eq. (4))."""

    trip_seed: int
    max_wind_speed_mps: float = 8.0

    def trip_wind(self, trip_key: str) -> tuple[float, float]:
        """(wind speed [m/s], direction it blows from [deg]) of one trip."""
        rng = _trip_rng(self.trip_seed, trip_key)
        return round(rng.uniform(0.0, self.max_wind_speed_mps), 3), round(
            rng.uniform(0.0, 360.0), 2
        )

    def modify(self, vehicle, samples, state):
        speed, from_deg = self.trip_wind(samples.trip_key)
        h = headwind_mps(samples.heading_deg, speed, from_deg)
        return dataclasses.replace(state, headwind_mps=state.headwind_mps + h)

    def parameters(self, trips):
        headwind, speed, direction = {}, {}, {}
        for _, s in trips:
            w, d = self.trip_wind(s.trip_key)
            moving = s.speed_mps > MOVING_SPEED_MPS
            h = headwind_mps(s.heading_deg[moving], w, d)
            headwind[s.trip_key] = round(float(np.mean(h)), 6) if h.size else 0.0
            speed[s.trip_key], direction[s.trip_key] = w, d
        return {
            "headwind_ms_by_trip": headwind,
            "wind_speed_ms_by_trip": speed,
            "wind_from_deg_by_trip": direction,
            "headwind_definition": "mean over samples with true speed > 0.5 m/s of "
            "W cos(true_heading_deg - wind_from_deg); + against the vehicle",
        }

    def description(self):
        return (
            "per-trip wind (0-8 m/s, any direction) not logged: drag on the air speed "
            "v + W cos(heading - wind_from), seed 001 eq. (4)"
        )


@dataclass(frozen=True, kw_only=True)
class AirDensity(RoadLoadEffect):
    """rho from temperature and pressure (at altitude) instead of rho0 = 1.20."""

    sea_level_pressure_pa: float

    def density_kg_m3(self, samples: SampleInputs):
        altitude = samples.altitude_m if samples.altitude_m is not None else 0.0
        pressure = barometric_pressure_pa(
            altitude, samples.ambient_temp_c, self.sea_level_pressure_pa
        )
        return air_density_kg_m3(samples.ambient_temp_c, pressure)

    def modify(self, vehicle, samples, state):
        return dataclasses.replace(state, air_density_kg_m3=self.density_kg_m3(samples))

    def parameters(self, trips):
        at_500_m = {
            f"air_density_kg_m3_at_{t}c_500m": round(
                float(
                    air_density_kg_m3(
                        t, barometric_pressure_pa(500.0, t, self.sea_level_pressure_pa)
                    )
                ),
                5,
            )
            for t in (0, 20)
        }
        return {
            "formula": "rho = p / (R_dry T), p = p0 exp(-g z / (R_dry T)), T = ambient + 273.15 K,"
            " z = true altitude",
            "reference": "seed 001 sec. 2.1.1 (Fig. 2); dry air, R_dry = 287.05 J/(kg K)",
            "sea_level_pressure_pa": self.sea_level_pressure_pa,
            "gas_constant_j_kgk": GAS_CONSTANT_DRY_AIR_J_KGK,
            **at_500_m,
            "mean_air_density_kg_m3_by_trip": {
                s.trip_key: round(float(np.mean(self.density_kg_m3(s))), 5) for _, s in trips
            },
        }

    def description(self):
        return (
            "air density from ambient temperature and barometric pressure at the road's "
            "altitude, rho = p / (R_dry T), instead of the constant 1.20 kg/m3"
        )


@dataclass(frozen=True, kw_only=True)
class RollingTemperature(RoadLoadEffect):
    """Cr scaled by seed 001 eq. (8) relative to 20 degC, slope scaled by ``slope_scale``."""

    slope_scale: float

    def factor(self, ambient_temp_c):
        return rolling_temperature_factor(ambient_temp_c, self.slope_scale)

    def modify(self, vehicle, samples, state):
        factor = self.factor(samples.ambient_temp_c)
        return dataclasses.replace(state, rolling_coefficient=state.rolling_coefficient * factor)

    def parameters(self, trips):
        vehicles = _fleet_vehicles(trips)
        cr = np.array([v.rolling_resistance_coefficient for v in vehicles.values()])
        f0, f20 = float(self.factor(0.0)), float(self.factor(20.0))
        return {
            "cr_at_0c": round(float(np.mean(cr)) * f0, 8),
            "cr_at_20c": round(float(np.mean(cr)) * f20, 8),
            "cr_at_0c_by_vehicle": {
                k: round(v.rolling_resistance_coefficient * f0, 6) for k, v in vehicles.items()
            },
            "cr_at_20c_by_vehicle": {
                k: round(v.rolling_resistance_coefficient * f20, 6) for k, v in vehicles.items()
            },
            "cr_factor_at_0c": round(f0, 5),
            "cr_factor_at_minus10c": round(float(self.factor(-10.0)), 5),
            "cr_factor_at_30c": round(float(self.factor(30.0)), 5),
            "slope_scale": self.slope_scale,
            "formula": "Cr(T) = Cr_vehicle (1 + s (f(T) / f(20) - 1)), "
            "f(T) = 8.53e-7 T^2 - 1.50e-4 T + 0.0135 (seed 001 eq. (8)), T = true ambient degC",
        }

    def description(self):
        return (
            "rolling resistance rises in the cold after seed 001 eq. (8); the vehicle's Cr "
            "holds at 20 degC"
        )


@dataclass(frozen=True, kw_only=True)
class RollingSpeed(RoadLoadEffect):
    """Cr grows with speed, Cr (1 + c v_kmh), seed 000 eq. (3)."""

    coefficient_per_kmh: float

    def modify(self, vehicle, samples, state):
        factor = rolling_speed_factor(samples.speed_mps, self.coefficient_per_kmh)
        return dataclasses.replace(state, rolling_coefficient=state.rolling_coefficient * factor)

    def parameters(self, trips):
        return {
            "speed_coefficient_per_kmh": self.coefficient_per_kmh,
            "reference_speed_kmh": round(1.0 / self.coefficient_per_kmh, 3),
            "formula": "Cr(v) = Cr_vehicle (1 + c v_kmh) (seed 000 eq. (3): c = 1/160)",
        }

    def description(self):
        return "rolling resistance grows linearly with speed, Cr (1 + c v_kmh), seed 000 eq. (3)"


@dataclass(frozen=True, kw_only=True)
class RollingSurface(RoadLoadEffect):
    """Cr scaled by the (logged) road surface, seed 001 sec. 2.1.2."""

    factors: Mapping[str, float]

    def modify(self, vehicle, samples, state):
        factor = rolling_surface_factor(samples.road_surface, self.factors)
        return dataclasses.replace(state, rolling_coefficient=state.rolling_coefficient * factor)

    def parameters(self, trips):
        return {
            "surface_factors": dict(self.factors),
            "formula": "Cr = Cr_vehicle * factor[road_surface]; the vehicle's Cr is the highway value",
        }

    def description(self):
        return "rolling resistance scaled by road surface (seed 001 sec. 2.1.2), highway = 1"


@dataclass(frozen=True, kw_only=True)
class RotationalInertia(RoadLoadEffect):
    """Effective mass m_eff = f m in the inertia term only, seed 001 eq. (2)."""

    mass_factor: float

    def modify(self, vehicle, samples, state):
        factor = state.inertia_mass_factor * self.mass_factor
        return dataclasses.replace(state, inertia_mass_factor=factor)

    def parameters(self, trips):
        return {"mass_factor": self.mass_factor}

    def description(self):
        return (
            "wheel and motor inertia: effective mass m_eff = mass_factor * m in m a only, "
            "seed 001 eq. (2)"
        )


@dataclass(frozen=True, kw_only=True)
class PayloadMass(RoadLoadEffect):
    """Per-trip passengers and cargo U(0, max) kg in every mass term (seed 001 Table 1)."""

    trip_seed: int
    max_payload_kg: float = 600.0

    def payload_kg(self, trip_key: str) -> float:
        return round(_trip_rng(self.trip_seed, trip_key).uniform(0.0, self.max_payload_kg), 1)

    def modify(self, vehicle, samples, state):
        return dataclasses.replace(state, mass_kg=state.mass_kg + self.payload_kg(samples.trip_key))

    def parameters(self, trips):
        return {
            "payload_kg_by_trip": {s.trip_key: self.payload_kg(s.trip_key) for _, s in trips},
            "max_payload_kg": self.max_payload_kg,
        }

    def description(self):
        return (
            "unlogged payload (0-600 kg per trip) in rolling, grade and inertia: mass = curb + "
            "payload"
        )


@dataclass(frozen=True, kw_only=True)
class WheelSlip(ConcealedEffect):
    """Slip loss on wet, snow and ice above the dry-road slip (seed 003)."""

    slip_scale: float
    driven_axle_load_share: float
    max_utilisation: float
    adhesion: Mapping[str, float] = field(default_factory=lambda: dict(ADHESION_COEFFICIENT))

    def loss_w(self, vehicle, samples, condition: str):
        state = baseline_road_load_state(vehicle, samples)
        for effect in self.upstream:
            state = effect.modify(vehicle, samples, state)
        force = road_load_force_n(vehicle, samples, state)
        force = np.where(samples.speed_mps > STANDSTILL_SPEED_MPS, force, 0.0)
        normal = self.driven_axle_load_share * state.mass_kg * GRAVITY_MPS2
        return slip_loss_power_w(
            force,
            samples.speed_mps,
            normal * np.cos(grade_angle_rad(samples.grade_pct)),
            self.adhesion[condition],
            self.slip_scale,
            self.max_utilisation,
        )

    def wheel_terms_w(self, vehicle, samples):
        if samples.road_condition == "dry":
            return {"slip": np.zeros_like(samples.speed_mps, dtype=float)}
        extra = self.loss_w(vehicle, samples, samples.road_condition) - self.loss_w(
            vehicle, samples, "dry"
        )
        return {"slip": extra}

    def parameters(self, trips):
        return {
            "adhesion_coefficient_by_condition": dict(self.adhesion),
            "slip_scale": self.slip_scale,
            "driven_axle_load_share": self.driven_axle_load_share,
            "max_utilisation": self.max_utilisation,
            "formula": "P = F v s/(1-s) - same on dry; s = -s0 ln(1 - u), "
            "u = min(F / (mu share m g cos alpha), u_max), F = traction force > 0",
        }

    def description(self):
        return (
            "tyre slip loss when the traction force nears the adhesion limit on wet, snow and "
            "ice (mu 0.8 / 0.5 / 0.3, seed 003), counted above the dry-road slip"
        )


@dataclass(frozen=True, kw_only=True)
class PowertrainLoss(ConcealedEffect):
    """Idle, speed and torque-squared losses on top of the constant efficiency (battery side)."""

    idle_w: float
    speed_w_per_mps: float
    torque_w_per_nm2: float
    # (vehicle_id, factor) pairs: a vehicle's losses are its factor times the above (a bus's
    # motor is not a car's); vehicles not named have factor 1. The registry draws none.
    scale_by_vehicle: tuple[tuple[str, float], ...] = ()

    def battery_terms_w(self, vehicle, samples, wheel_power_w, battery_power_w):
        v = samples.speed_mps
        moving = v > STANDSTILL_SPEED_MPS
        force = np.where(moving, wheel_power_w / np.maximum(v, STANDSTILL_SPEED_MPS), 0.0)
        torque = force * vehicle.wheel_radius_m
        loss = powertrain_extra_loss_w(
            v, torque, self.idle_w, self.speed_w_per_mps, self.torque_w_per_nm2
        )
        return {"loss": dict(self.scale_by_vehicle).get(vehicle.vehicle_id, 1.0) * loss}

    def parameters(self, trips):
        return {
            "idle_loss_w": self.idle_w,
            "speed_loss_w_per_mps": self.speed_w_per_mps,
            "torque_loss_w_per_nm2": self.torque_w_per_nm2,
            "scale_by_vehicle": dict(self.scale_by_vehicle),
            "formula": "P_loss = k0 + k1 v + k2 T_wheel^2, T_wheel = (P_wheel / v) r_wheel "
            "(0 at standstill), traction and regen alike, on top of eta_drive / eta_regen",
        }

    def description(self):
        return (
            "powertrain loss beyond a constant efficiency: idle loss also at standstill, a term "
            "in speed and one in wheel torque squared (seed 001 eqs. (14)-(16))"
        )


@dataclass(frozen=True, kw_only=True)
class RegenEffect(ConcealedEffect):
    """A limit on the recovered battery power; chained through ``upstream``."""

    def limit_w(self, vehicle, samples, recovered_w):
        """Recovered power [W, >= 0] left after this limit."""
        raise NotImplementedError

    def battery_terms_w(self, vehicle, samples, wheel_power_w, battery_power_w):
        recovered = -np.minimum(wheel_power_w, 0.0) * vehicle.regen_efficiency
        for effect in self.upstream:
            recovered = effect.limit_w(vehicle, samples, recovered)
        return {"regen": recovered - self.limit_w(vehicle, samples, recovered)}


@dataclass(frozen=True, kw_only=True)
class RegenLowSpeedCutoff(RegenEffect):
    """No regeneration below ``cutoff_speed_kmh`` (seed 004: 10 km/h)."""

    cutoff_speed_kmh: float

    def limit_w(self, vehicle, samples, recovered_w):
        return np.where(samples.speed_mps * KMH_PER_MPS < self.cutoff_speed_kmh, 0.0, recovered_w)

    def parameters(self, trips):
        return {"cutoff_speed_kmh": self.cutoff_speed_kmh}

    def description(self):
        return (
            "no regeneration below the cutoff speed (seed 004): braking there returns nothing, "
            "the battery sees the auxiliary load only"
        )


@dataclass(frozen=True, kw_only=True)
class RegenSocLimit(RegenEffect):
    """No regeneration while SOC is above ``soc_threshold_pct`` (seed 004: 90 %)."""

    soc_threshold_pct: float
    requires_soc: bool = True

    def limit_w(self, vehicle, samples, recovered_w):
        if samples.soc_frac is None:  # first pass, before the SOC trace is known
            return recovered_w
        return np.where(100.0 * samples.soc_frac > self.soc_threshold_pct, 0.0, recovered_w)

    def parameters(self, trips):
        return {
            "soc_threshold_pct": self.soc_threshold_pct,
            "soc_definition": "SOC of a first pack pass with full regeneration; "
            "true_soc_pct (second pass) differs from it by less than the regen not recovered",
        }

    def description(self):
        return "regeneration off while the pack SOC is above the threshold (seed 004)"


@dataclass(frozen=True, kw_only=True)
class RegenPowerLimit(RegenEffect):
    """Recovered battery power capped at ``max_regen_power_kw`` (seed 001 Fig. 13(b))."""

    max_regen_power_kw: float
    # (vehicle_id, kW) pairs: a vehicle's own cap (an inverter sized for a bus is not a car's);
    # vehicles not named have max_regen_power_kw. The registry draws none.
    cap_kw_by_vehicle: tuple[tuple[str, float], ...] = ()

    def cap_kw(self, vehicle_id: str) -> float:
        return dict(self.cap_kw_by_vehicle).get(vehicle_id, self.max_regen_power_kw)

    def limit_w(self, vehicle, samples, recovered_w):
        return np.minimum(recovered_w, 1000.0 * self.cap_kw(vehicle.vehicle_id))

    def parameters(self, trips):
        return {"max_regen_power_kw": self.max_regen_power_kw, "cap_kw_by_vehicle": dict(self.cap_kw_by_vehicle)}

    def description(self):
        return (
            "recovered battery power capped by motor and inverter (seed 001 Fig. 13(b)); the "
            "friction brakes take the rest"
        )


@dataclass(frozen=True, kw_only=True)
class AuxiliaryLoad(ConcealedEffect):
    """Cabin heating and cooling vs ambient temperature, with a per-trip spread (battery side)."""

    heating_w_per_k: float
    heating_setpoint_c: float
    cooling_w_per_k: float
    cooling_threshold_c: float
    trip_seed: int
    trip_spread_sd: float = 0.15
    hides_columns: tuple[str, ...] = ("aux_power_w",)
    # (vehicle_id, factor) pairs: a vehicle's curve is its factor times the above (a bus heats
    # a larger cabin); vehicles not named have factor 1. The registry draws none.
    scale_by_vehicle: tuple[tuple[str, float], ...] = ()

    def trip_scale(self, trip_key: str) -> float:
        """Multiplier of the curve for one trip (lognormal, median 1)."""
        return round(
            float(np.exp(_trip_rng(self.trip_seed, trip_key).normal(0.0, self.trip_spread_sd))), 4
        )

    def curve_w(self, ambient_temp_c):
        return hvac_power_w(
            ambient_temp_c,
            self.heating_w_per_k,
            self.heating_setpoint_c,
            self.cooling_w_per_k,
            self.cooling_threshold_c,
        )

    def battery_terms_w(self, vehicle, samples, wheel_power_w, battery_power_w):
        scale = self.trip_scale(samples.trip_key) * dict(self.scale_by_vehicle).get(vehicle.vehicle_id, 1.0)
        return {"hvac": scale * self.curve_w(samples.ambient_temp_c)}

    def parameters(self, trips):
        return {
            "aux_power_w_at_0c": round(float(self.curve_w(0.0)), 6),
            "aux_power_w_at_20c": round(float(self.curve_w(20.0)), 6),
            "aux_power_w_at_30c": round(float(self.curve_w(30.0)), 6),
            "heating_w_per_k": self.heating_w_per_k,
            "heating_setpoint_c": self.heating_setpoint_c,
            "cooling_w_per_k": self.cooling_w_per_k,
            "cooling_threshold_c": self.cooling_threshold_c,
            "trip_spread_sd": self.trip_spread_sd,
            "scale_by_vehicle": dict(self.scale_by_vehicle),
            "trip_scale_by_trip": {s.trip_key: self.trip_scale(s.trip_key) for _, s in trips},
            "formula": "P_hvac = scale_trip (a_heat max(0, T_set - T) + a_cool max(0, T - T_cool)),"
            " T = true ambient degC; on top of the vehicle's constant auxiliary_power_w",
        }

    def description(self):
        return (
            "cabin heating and cooling power depending on ambient temperature, also at "
            "standstill, spread per trip; aux_power_w is not logged"
        )


# ---------------------------------------------------------------------------------------
# registry: parameter ranges
# ---------------------------------------------------------------------------------------


def _wind(rng):
    return Wind(name="wind", trip_seed=int(rng.integers(2**63)), reference="001 eq. (4)")


def _air_density(rng):
    # sea-level pressure of the fleet's weather, 1000-1030 hPa
    return AirDensity(
        name="air_density",
        sea_level_pressure_pa=round(rng.uniform(100_000.0, 103_000.0), 0),
        reference="001 sec. 2.1.1",
    )


def _rolling_temperature(rng):
    # s = 1 is eq. (8): +24.5 % at 0 degC; 0.7-1.3 spans Michelin's flatter curve to steeper
    return RollingTemperature(
        name="rolling_temperature",
        slope_scale=round(rng.uniform(0.7, 1.3), 3),
        reference="001 eq. (8), Table 2",
    )


def _rolling_speed(rng):
    # reference speed 130-200 km/h around seed 000's 160 km/h
    return RollingSpeed(
        name="rolling_speed",
        coefficient_per_kmh=1.0 / round(rng.uniform(130.0, 200.0), 1),
        reference="000 eq. (3)",
    )


def _rolling_surface(rng):
    # seed 001's factors with their excess over highway scaled by 0.8-1.2
    scale = round(rng.uniform(0.8, 1.2), 3)
    factors = {k: round(1.0 + scale * (f - 1.0), 5) for k, f in SURFACE_ROLLING_FACTORS_001.items()}
    assert set(factors) == set(ROAD_SURFACES)
    return RollingSurface(name="rolling_surface", factors=factors, reference="001 sec. 2.1.2")


def _rotational_inertia(rng):
    return RotationalInertia(
        name="rotational_inertia",
        mass_factor=round(rng.uniform(1.03, 1.10), 4),
        reference="001 eq. (2), 003 eq. (2)",
    )


def _payload_mass(rng):
    return PayloadMass(
        name="payload_mass", trip_seed=int(rng.integers(2**63)), reference="001 Table 1"
    )


def _wheel_slip(rng):
    return WheelSlip(
        name="wheel_slip",
        slip_scale=round(rng.uniform(0.02, 0.05), 4),  # slip 1.4-3.5 % at half the adhesion
        driven_axle_load_share=round(rng.uniform(0.5, 0.6), 3),  # one driven axle
        max_utilisation=round(rng.uniform(0.9, 0.97), 3),  # traction control
        reference="003",
    )


def _powertrain_loss(rng):
    return PowertrainLoss(
        name="powertrain_loss",
        idle_w=round(rng.uniform(100.0, 400.0), 1),  # 001 eq. (14): 170 W at standstill
        speed_w_per_mps=round(rng.uniform(10.0, 40.0), 2),  # 200-800 W at 72 km/h
        torque_w_per_nm2=round(rng.uniform(0.5e-3, 1.5e-3), 6),  # 001 eq. (15): 4.2e-3 in total
        reference="001 eqs. (14)-(16), 003 eq. (7)",
    )


def _regen_low_speed_cutoff(rng):
    return RegenLowSpeedCutoff(
        name="regen_low_speed_cutoff",
        cutoff_speed_kmh=round(rng.uniform(8.0, 14.0), 2),
        reference="004",
    )


def _regen_soc_limit(rng):
    return RegenSocLimit(
        name="regen_soc_limit", soc_threshold_pct=round(rng.uniform(88.0, 95.0), 2), reference="004"
    )


def _regen_power_limit(rng):
    # below the 60-120 kW hard braking of the sedans, SUVs and vans asks for
    return RegenPowerLimit(
        name="regen_power_limit",
        max_regen_power_kw=round(rng.uniform(20.0, 60.0), 2),
        reference="001 Fig. 13(b)",
    )


def _auxiliary_load(rng):
    return AuxiliaryLoad(
        name="auxiliary_load",
        heating_w_per_k=round(
            rng.uniform(100.0, 200.0), 1
        ),  # 1.6-3.6 kW at 0 degC (BMW i3 1.2-3.4)
        heating_setpoint_c=round(rng.uniform(16.0, 18.0), 2),
        cooling_w_per_k=round(rng.uniform(60.0, 150.0), 1),  # 0.4-1.2 kW at 30 degC (000: 857 W)
        cooling_threshold_c=round(rng.uniform(22.0, 24.0), 2),
        trip_seed=int(rng.integers(2**63)),
        reference="001 sec. 2.4, 000 sec. IV.B",
    )


# Registry order is the chain order: road-load modifiers, slip on their traction force,
# then battery-side terms (losses, the regen limits in turn, the cabin load).
EFFECTS: dict[str, Callable[[np.random.Generator], ConcealedEffect]] = {
    "wind": _wind,
    "air_density": _air_density,
    "rolling_temperature": _rolling_temperature,
    "rolling_speed": _rolling_speed,
    "rolling_surface": _rolling_surface,
    "rotational_inertia": _rotational_inertia,
    "payload_mass": _payload_mass,
    "wheel_slip": _wheel_slip,
    "powertrain_loss": _powertrain_loss,
    "regen_low_speed_cutoff": _regen_low_speed_cutoff,
    "regen_soc_limit": _regen_soc_limit,
    "regen_power_limit": _regen_power_limit,
    "auxiliary_load": _auxiliary_load,
}
EFFECT_IDS: tuple[str, ...] = tuple(EFFECTS)
NOT_SIMULATED = ("battery_resistance", "grade_bias", "unexplained")  # catalogue ids left out


def validate_effect_names(names: Sequence[str]) -> tuple[str, ...]:
    """The names in registry order; ValueError for unknown, unsupported or repeated ids."""
    names = tuple(names)
    unknown = [n for n in names if n not in EFFECTS]
    if unknown:
        hint = (
            f" ({', '.join(n for n in unknown if n in NOT_SIMULATED)} not simulated)"
            if any(n in NOT_SIMULATED for n in unknown)
            else ""
        )
        raise ValueError(
            f"unknown concealed effect(s) {unknown}{hint}; valid ids: {', '.join(EFFECT_IDS)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"concealed effects repeated: {list(names)}")
    return tuple(n for n in EFFECT_IDS if n in names)


def make_effect(name: str, rng: np.random.Generator) -> ConcealedEffect:
    """One effect with its parameters drawn from ``rng`` (unlinked: upstream empty)."""
    validate_effect_names((name,))
    return EFFECTS[name](rng)


def link_effects(effects: Sequence[ConcealedEffect]) -> tuple[ConcealedEffect, ...]:
    """Effects in registry order, each given the effects of its chain before it."""
    ordered = sorted(effects, key=lambda e: EFFECT_IDS.index(e.name))
    road_load = [e for e in ordered if isinstance(e, RoadLoadEffect)]
    regen = [e for e in ordered if isinstance(e, RegenEffect)]
    out = []
    for e in ordered:
        if isinstance(e, RoadLoadEffect):
            upstream = tuple(road_load[: road_load.index(e)])
        elif isinstance(e, WheelSlip):
            upstream = tuple(road_load)
        elif isinstance(e, RegenEffect):
            upstream = tuple(regen[: regen.index(e)])
        else:
            upstream = ()
        out.append(dataclasses.replace(e, upstream=upstream))
    return tuple(out)


def make_effects(names: Sequence[str], rng: np.random.Generator) -> tuple[ConcealedEffect, ...]:
    """Linked effects for ``names``; each id draws from its own child of ``rng``.

    One child generator per registry id (whether concealed or not), so an
    effect's parameters for a seed are the same alone and in combination.
    """
    names = validate_effect_names(names)
    children = rng.spawn(len(EFFECT_IDS))
    return link_effects([EFFECTS[n](children[EFFECT_IDS.index(n)]) for n in names])


def answer_key(effects: Sequence[ConcealedEffect], trips: TripSamples, seed: int) -> dict:
    """Content of ``concealed.json``: each effect's id, parameters and description."""
    return {
        "effects": [
            {
                "effect": e.name,
                "parameters": e.parameters(trips),
                "description": e.description(),
                "reference": e.reference,
            }
            for e in effects
            if isinstance(e, ConcealedEffect)
        ],
        "seed": seed,
    }
