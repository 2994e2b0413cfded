"""Independent EV-fleet generator for evaluating evpipe (the sixth outside generator, trial F).

Written by a separate session from shared/spec/{trip_log_format,physics_catalogue,diagnosis_report}.md
only, and kept as it was written (renamed and linted only; in the repository so that
``tests/outside/test_sixth_generator.py`` can run its fleets): a 3.5 t van, a 12 t bus, a 500 kg
quadricycle and a 2.1 t sedan, hills up to 8 %, GPS altitude noise that wanders (OU, 12 s, 2-4 m).
Physics is simulated at 10 Hz on true speed/grade, then logged at the fleet's sampling rate with
sensor noise.  The answer key goes to $GEN_OUT/<NAME>.truth.json (outside the fleet folder).

usage: GEN_OUT=DIR python sixth_fleet.py [FLEET_NAME ...]   (default: all fleets)
"""
from __future__ import annotations

import json
import math
import os
import sys
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import polars as pl

OUT = Path(os.environ.get("GEN_OUT", "/tmp/trialF/fleets"))
DUMP = {}
G = 9.81
RHO0 = 1.20
R_DRY = 287.05
DT = 0.1  # internal simulation step, s

# --------------------------------------------------------------------------
# vehicle models (table values = baseline parameters)
VEHICLE_MODELS = {
    "van": dict(model="eCargo 3.5t delivery van", curb_mass_kg=3500.0, frontal_area_m2=4.3,
                drag_coefficient=0.37, rolling_resistance_coefficient=0.0095, wheel_radius_m=0.36,
                gear_ratio=10.5, battery_capacity_kwh=90.0, battery_nominal_voltage_v=400.0,
                drivetrain_efficiency=0.88, regen_efficiency=0.68, auxiliary_power_w=650.0,
                p_max_kw=150.0, a_cap=2.0, v_cap_kmh=100.0),
    "bus": dict(model="CityE 12m bus", curb_mass_kg=12000.0, frontal_area_m2=8.2,
                drag_coefficient=0.65, rolling_resistance_coefficient=0.0080, wheel_radius_m=0.50,
                gear_ratio=15.0, battery_capacity_kwh=350.0, battery_nominal_voltage_v=650.0,
                drivetrain_efficiency=0.86, regen_efficiency=0.65, auxiliary_power_w=3200.0,
                p_max_kw=250.0, a_cap=1.1, v_cap_kmh=75.0),
    "quad": dict(model="MicroQ L7e quadricycle", curb_mass_kg=500.0, frontal_area_m2=1.9,
                 drag_coefficient=0.45, rolling_resistance_coefficient=0.0120, wheel_radius_m=0.28,
                 gear_ratio=8.0, battery_capacity_kwh=8.0, battery_nominal_voltage_v=96.0,
                 drivetrain_efficiency=0.82, regen_efficiency=0.55, auxiliary_power_w=150.0,
                 p_max_kw=15.0, a_cap=1.6, v_cap_kmh=80.0),
    "sedan": dict(model="Volta GT sport sedan 2.1t", curb_mass_kg=2100.0, frontal_area_m2=2.35,
                  drag_coefficient=0.23, rolling_resistance_coefficient=0.0085, wheel_radius_m=0.35,
                  gear_ratio=9.0, battery_capacity_kwh=85.0, battery_nominal_voltage_v=800.0,
                  drivetrain_efficiency=0.91, regen_efficiency=0.72, auxiliary_power_w=400.0,
                  p_max_kw=350.0, a_cap=3.5, v_cap_kmh=140.0),
}
TABLE_COLS = ["model", "curb_mass_kg", "frontal_area_m2", "drag_coefficient",
              "rolling_resistance_coefficient", "wheel_radius_m", "gear_ratio",
              "battery_capacity_kwh", "battery_nominal_voltage_v", "drivetrain_efficiency",
              "regen_efficiency", "auxiliary_power_w"]

SURF_FACTOR = {"highway": 1.00, "city_smooth": 1.05, "rural_smooth": 1.15,
               "rural_coarse": 1.35, "cobblestone": 1.40}
SURF_SPEED = {"highway": 115.0, "city_smooth": 50.0, "rural_smooth": 80.0,
              "rural_coarse": 60.0, "cobblestone": 30.0}
SURF_MIX = {  # which surfaces each vehicle drives on, with weights
    "van": {"city_smooth": 4, "rural_smooth": 2, "highway": 2, "rural_coarse": 1, "cobblestone": 0.5},
    "bus": {"city_smooth": 6, "cobblestone": 1, "rural_smooth": 1.5, "rural_coarse": 0.5},
    "quad": {"city_smooth": 4, "rural_coarse": 2, "cobblestone": 1.5, "rural_smooth": 1.5},
    "sedan": {"highway": 3, "rural_smooth": 2, "city_smooth": 3, "rural_coarse": 0.5, "cobblestone": 0.3},
}

# --------------------------------------------------------------------------
# fleets: name -> definition
FLEETS = {
    "F01_null": dict(vehicles=["van", "sedan", "quad", "bus"], hz=2.0, effects={}, fmt="csv_per_trip"),
    "F02_air_density": dict(vehicles=["sedan", "sedan", "van"], hz=1.0, fmt="csv_per_vehicle",
                            effects={"air_density": {}}, alt_base=(0, 1800)),
    "F03_rolling_temperature": dict(vehicles=["van", "van", "van"], hz=1.0, fmt="parquet_per_trip",
                                    effects={"rolling_temperature": {"k_per_K": 0.011}}),
    "F04_rolling_surface": dict(vehicles=["quad", "quad", "van", "van"], hz=2.0, fmt="csvgz_per_trip",
                                effects={"rolling_surface": {}}),
    "F05_rotational_inertia": dict(vehicles=["bus", "van", "van"], hz=1.0, fmt="csv_per_trip",
                                   effects={"rotational_inertia": {"mass_factor": 1.07}}),
    "F06_payload_mass": dict(vehicles=["van", "van", "van", "van"], hz=0.5, fmt="csv_per_trip",
                             effects={"payload_mass": {"range_kg": [0, 1100]}}),
    "F07_regen_low_speed_cutoff": dict(vehicles=["bus", "bus", "bus"], hz=1.0, fmt="csv_per_vehicle",
                                       effects={"regen_low_speed_cutoff": {"cutoff_speed_kmh": 12.0}}),
    "F08_regen_soc_limit": dict(vehicles=["sedan", "sedan", "sedan"], hz=2.0, fmt="parquet_per_trip",
                                effects={"regen_soc_limit": {"soc_threshold_pct": 90.0}}, soc0=(80, 100)),
    "F09_regen_power_limit": dict(vehicles=["van", "van", "van"], hz=1.0, fmt="csv_per_trip",
                                  effects={"regen_power_limit": {"max_regen_power_kw": 35.0}}),
    "F10_auxiliary_load": dict(vehicles=["bus", "bus", "bus"], hz=0.5, fmt="csv_per_trip",
                               effects={"auxiliary_load": {"heat_w_per_k": 380.0, "heat_below_c": 18.0,
                                                           "cool_w_per_k": 250.0, "cool_above_c": 24.0}}),
    "F11_wind": dict(vehicles=["sedan", "sedan", "van"], hz=1.0, fmt="csv_per_trip",
                     effects={"wind": {"speed_range_ms": [1.0, 9.0]}}),
    "F12_aux+rolltemp": dict(vehicles=["van", "van", "van"], hz=1.0, fmt="csv_per_trip",
                             effects={"auxiliary_load": {"heat_w_per_k": 220.0, "heat_below_c": 18.0,
                                                         "cool_w_per_k": 120.0, "cool_above_c": 24.0},
                                      "rolling_temperature": {"k_per_K": 0.010}}),
    "F13_payload+inertia": dict(vehicles=["bus", "bus", "bus"], hz=2.0, fmt="csv_per_vehicle",
                                effects={"payload_mass": {"range_kg": [300, 5500]},
                                         "rotational_inertia": {"mass_factor": 1.05}}),
    "F14_regencap+airdens": dict(vehicles=["sedan", "sedan", "sedan"], hz=1.0, fmt="parquet_per_trip",
                                 effects={"regen_power_limit": {"max_regen_power_kw": 55.0},
                                          "air_density": {}}, alt_base=(0, 1500)),
    "F15_wind+cutoff": dict(vehicles=["quad", "quad", "quad", "quad"], hz=1.0, fmt="csv_per_trip",
                            effects={"wind": {"speed_range_ms": [1.0, 8.0]},
                                     "regen_low_speed_cutoff": {"cutoff_speed_kmh": 9.0}}),
    "F16_cutoff_2hz": dict(vehicles=["van", "van", "sedan"], hz=2.0, fmt="csv_per_trip",
                           effects={"regen_low_speed_cutoff": {"cutoff_speed_kmh": 13.0}}),
    "F17_rolling_speed": dict(vehicles=["van", "sedan", "sedan"], hz=1.0, fmt="csv_per_trip",
                              effects={"rolling_speed": {"v0_kmh": 140.0}}),
    "F18_powertrain_loss": dict(vehicles=["sedan", "sedan", "van"], hz=2.0, fmt="parquet_per_trip",
                                effects={"powertrain_loss": {"idle_w": 300.0, "w_per_ms": 25.0, "w_per_n2": 2.0e-4}}),
    "F19_rolltemp_lowalt": dict(vehicles=["van", "van", "van"], hz=1.0, fmt="csv_per_trip", alt_sd=0.8,
                                effects={"rolling_temperature": {"k_per_K": 0.011}}),
}


# --------------------------------------------------------------------------
def ou(n, dt, tau, sd, rng):
    """Ornstein-Uhlenbeck series (stationary, std sd, correlation time tau)."""
    a = math.exp(-dt / tau)
    b = sd * math.sqrt(1 - a * a)
    x = np.empty(n)
    x[0] = rng.normal(0, sd)
    e = rng.normal(0, b, n)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def build_route(vkind, length_m, rng, alt_base):
    """1 m grid: surface, speed limit, stops, heading, altitude, grade."""
    n = int(length_m) + 1
    s = np.arange(n, dtype=float)
    mix = SURF_MIX[vkind]
    names = list(mix)
    w = np.array([mix[k] for k in names], float)
    w /= w.sum()
    surf = np.empty(n, dtype=object)
    vlim = np.empty(n)
    pos = 0
    seg_list = []
    while pos < n:
        name = names[rng.choice(len(names), p=w)]
        L = int(rng.uniform(600, 4000) if name in ("highway", "rural_smooth") else rng.uniform(300, 2000))
        end = min(n, pos + L)
        surf[pos:end] = name
        vlim[pos:end] = SURF_SPEED[name]
        seg_list.append((pos, end, name))
        pos = end
    vcap = VEHICLE_MODELS[vkind]["v_cap_kmh"]
    vlim = np.minimum(vlim, vcap) / 3.6
    # stops: traffic lights / bus stops / junctions
    stops = []  # (position, dwell s)
    turn_pts = []
    for (a, b, name) in seg_list:
        if name in ("city_smooth", "cobblestone"):
            spacing = 350 if vkind == "bus" else 500
            p = a + rng.uniform(100, spacing)
            while p < b - 30:
                r = rng.random()
                if vkind == "bus" and r < 0.55:
                    stops.append((int(p), rng.uniform(12, 40)))
                elif r < 0.40:
                    stops.append((int(p), rng.uniform(4, 45)))
                elif r < 0.75:
                    turn_pts.append(int(p))
                p += rng.uniform(0.6, 1.4) * spacing
        elif name in ("rural_smooth", "rural_coarse"):
            p = a + rng.uniform(300, 2500)
            while p < b - 30:
                if rng.random() < 0.3:
                    stops.append((int(p), rng.uniform(3, 20)))
                else:
                    turn_pts.append(int(p))
                p += rng.uniform(800, 3000)
    # heading: smooth random walk + 90 deg turns at junctions
    curv = ou(n, 1.0, 150.0, 1.0 / 400.0, rng)  # rad/m
    for tp in turn_pts:
        ang = rng.choice([-1, 1]) * math.pi / 2
        curv[tp:tp + 20] += ang / 20.0
        vlim[max(0, tp - 15):tp + 25] = np.minimum(vlim[max(0, tp - 15):tp + 25], rng.uniform(15, 25) / 3.6)
    hdg0 = rng.uniform(0, 2 * math.pi)
    hdg = hdg0 + np.cumsum(curv)
    # curvature speed limit (lateral 2.5 m/s^2), ignoring the junction spikes
    kap = np.abs(np.convolve(curv, np.ones(30) / 30, mode="same"))
    vlim = np.minimum(vlim, np.sqrt(2.5 / np.maximum(kap, 1e-6)))
    # altitude: grade as OU in distance, hilly level per trip
    hill = rng.uniform(0.015, 0.045)
    grade = ou(n, 1.0, rng.uniform(250, 700), hill, rng)
    grade += 0.5 * hill * np.sin(2 * math.pi * s / rng.uniform(3000, 9000) + rng.uniform(0, 6.3))
    grade = np.clip(grade, -0.08, 0.08)
    alt = rng.uniform(*alt_base) + np.cumsum(grade)
    return dict(s=s, surf=surf, vlim=vlim, stops=sorted(stops), hdg=hdg, alt=alt, grade=grade)


def allowed_speed(vlim, b_plan):
    """Backward pass: max speed from which b_plan still reaches every limit."""
    va = vlim.copy()
    for i in range(len(va) - 2, -1, -1):
        va[i] = min(va[i], math.sqrt(va[i + 1] ** 2 + 2 * b_plan * 1.0))
    return va


def drive(route, veh, driver, duration_s, rng):
    """Time-domain driver at 10 Hz. Returns t, v, a, s arrays (stops included)."""
    vlim = route["vlim"] * driver["speed_factor"]
    vallow = allowed_speed(vlim, driver["b_plan"])
    n_max = int(duration_s / DT)
    fluct = ou(n_max, DT, 25.0, driver["fluct_sd"], rng)
    stops = list(route["stops"])
    si = 0
    m = veh["curb_mass_kg"]
    pmax = veh["p_max_kw"] * 1000
    a_drv = min(driver["a_max"], veh["a_cap"])
    b_max = driver["b_max"]
    jmax = driver["jerk"]
    tau = driver["tau"]
    v = 0.0
    a = 0.0
    s = 0.0
    dwell = rng.uniform(5, 20)  # initial standstill
    L = len(vlim) - 1
    V = np.zeros(n_max)
    A = np.zeros(n_max)
    S = np.zeros(n_max)
    for k in range(n_max):
        if dwell > 0:
            dwell -= DT
            a_new = 0.0
            v = 0.0
        else:
            i = min(int(s), L)
            vref = min(vlim[i] * (1 + fluct[k]), vallow[min(i + 3 + int(v * tau * 0.7), L)])
            braking = False
            if si < len(stops):
                d = stops[si][0] - s
                if d < -1.0:
                    si += 1
                elif (d < 3.0 and v < 0.15) or d < 0.3:
                    v = 0.0
                    a = 0.0
                    dwell = stops[si][1]
                    si += 1
                    V[k] = 0.0
                    A[k] = 0.0
                    S[k] = s
                    continue
                elif d < v * v / (2 * driver["b_plan"]) + v * 1.0 + 2.0:
                    braking = True
                    need = -v * v / (2 * max(d - 1.0, 0.4))
                    a_cmd = max(-b_max * 1.3, min(need, (max(0.8, vref) - v) / tau))
                    if v < 1.0:
                        a_cmd = min(-0.4, a_cmd)
                    a_new = max(a - 2 * jmax * DT, min(a + 2 * jmax * DT, a_cmd))
            if not braking:
                a_cmd = (vref - v) / tau
                a_up = min(a_drv, pmax * 0.9 / (m * max(v, 1.0)))
                a_cmd = max(-b_max, min(a_up, a_cmd))
                a_new = max(a - jmax * DT, min(a + jmax * DT, a_cmd))
        v = max(0.0, v + a_new * DT)
        if v == 0.0 and a_new < 0:
            a_new = 0.0
        a = a_new
        s += v * DT
        V[k] = v
        A[k] = a
        S[k] = s
        if s >= L - 5:
            n_max = k + 1
            break
    t = np.arange(n_max) * DT
    V = V[:n_max]
    S = S[:n_max]
    A = np.gradient(V, DT)  # consistent with v series
    return t, V, A, S


def fr_temp_factor(T, k):
    """Cr(T)/Cr(20C): exponential rise in the cold (own model, shape ~001 eq.8)."""
    return np.exp(k * (20.0 - T))


def physics(veh, effects, tr, rng_trip):
    """True battery power at 10 Hz. tr: dict with v, a, grade, hdg, surf, T, p_pa, soc0, payload, wind."""
    v, a, grade, T = tr["v"], tr["a"], tr["grade"], tr["T"]
    alpha = np.arctan(grade)
    m_table = veh["curb_mass_kg"]
    m = m_table + tr["payload"]
    cr = np.full_like(v, veh["rolling_resistance_coefficient"])
    if "rolling_temperature" in effects:
        cr = cr * fr_temp_factor(T, effects["rolling_temperature"]["k_per_K"])
    if "rolling_speed" in effects:
        cr = cr * (1 + v * 3.6 / effects["rolling_speed"]["v0_kmh"])
    if "rolling_surface" in effects:
        cr = cr * np.array([SURF_FACTOR[x] for x in tr["surf"]])
    rho = np.full_like(v, RHO0)
    if "air_density" in effects:
        rho = tr["p_pa"] / (R_DRY * (T + 273.15))
    cda = veh["frontal_area_m2"] * veh["drag_coefficient"]
    w_head = tr["w_head"]  # + = headwind
    va = v + w_head
    f_aero = 0.5 * rho * cda * va * np.abs(va)
    mf = effects.get("rotational_inertia", {}).get("mass_factor", 1.0)
    f = m * G * cr * np.cos(alpha) + f_aero + m * G * np.sin(alpha) + mf * m * a
    # at standstill nothing rolls: no resisting force transmitted
    f = np.where(v > 0.01, f, 0.0)
    pw = f * v
    ed, er = veh["drivetrain_efficiency"], veh["regen_efficiency"]
    pb_trac = np.where(pw >= 0, pw / ed, pw * er)
    regen = pw < 0
    if "regen_low_speed_cutoff" in effects:
        vc = effects["regen_low_speed_cutoff"]["cutoff_speed_kmh"] / 3.6
        pb_trac = np.where(regen & (v < vc), 0.0, pb_trac)
    if "regen_power_limit" in effects:
        cap = effects["regen_power_limit"]["max_regen_power_kw"] * 1000
        pb_trac = np.where(regen, np.maximum(pb_trac, -cap), pb_trac)
    if "powertrain_loss" in effects:
        pl_ = effects["powertrain_loss"]
        pb_trac = pb_trac + pl_["idle_w"] + pl_["w_per_ms"] * v + pl_["w_per_n2"] * f ** 2
    aux = np.full_like(v, veh["auxiliary_power_w"])
    if "auxiliary_load" in effects:
        e = effects["auxiliary_load"]
        aux = aux + e["heat_w_per_k"] * np.maximum(0, e["heat_below_c"] - T) \
                  + e["cool_w_per_k"] * np.maximum(0, T - e["cool_above_c"])
    # SOC: integrate; soc limit needs SOC along the way -> sequential
    cap_j = veh["battery_capacity_kwh"] * 3.6e6
    soc_lim = effects.get("regen_soc_limit", {}).get("soc_threshold_pct")
    if soc_lim is None:
        pb = pb_trac + aux
        soc = tr["soc0"] - np.concatenate([[0], np.cumsum(pb[:-1] * DT)]) / cap_j * 100
    else:
        pb = np.empty_like(v)
        soc = np.empty_like(v)
        x = tr["soc0"]
        for i in range(len(v)):
            p = pb_trac[i]
            if p < 0 and x > soc_lim:
                p = 0.0
            p += aux[i]
            pb[i] = p
            soc[i] = x
            x = min(100.0, x - p * DT / cap_j * 100)
    return pb, soc, aux


def ocv(soc, vnom):
    x = np.clip(soc, 0, 100) / 100
    return vnom * (0.86 + 0.22 * x - 0.10 * (1 - x) ** 6 + 0.03 * x ** 8)


def make_trip(fleet_def, vid, vkind, trip_no, rng, start_time, noise, trip_no_global):
    veh = VEHICLE_MODELS[vkind]
    effects = fleet_def["effects"]
    duration = rng.uniform(15, 40) * 60
    # long enough route; truncate on duration
    vmean = {"bus": 6.0, "quad": 9.0, "van": 12.0, "sedan": 16.0}[vkind]
    route = build_route(vkind, duration * vmean * 1.6 + 2000, rng, fleet_def.get("alt_base", (20, 700)))
    aggress = rng.uniform(0, 1)
    mode = "eco" if aggress < 0.33 else ("comfort" if aggress < 0.7 else "sport")
    driver = dict(speed_factor=rng.uniform(0.88, 1.08) + 0.05 * aggress,
                  a_max=0.7 + 2.3 * aggress, b_max=1.2 + 2.3 * aggress,
                  b_plan=0.7 + 1.2 * aggress, jerk=0.8 + 2.5 * aggress,
                  tau=rng.uniform(1.2, 3.5) - 0.8 * aggress, fluct_sd=0.03 + 0.05 * rng.random())
    t, v, a, s = drive(route, veh, driver, duration, rng)
    si = np.clip(s.astype(int), 0, len(route["s"]) - 1)
    grade = route["grade"][si]
    alt_true = route["alt"][si]
    hdg = route["hdg"][si]
    surf = route["surf"][si]
    T0 = rng.uniform(-10, 30)
    T = T0 + np.linspace(0, rng.uniform(-1.5, 1.5), len(t)) + ou(len(t), DT, 120, 0.15, rng)
    # barometric pressure: weather variation + altitude
    p_sea = rng.uniform(99000, 103000)
    p_pa = p_sea * np.exp(-alt_true / 8434.0)
    payload = 0.0
    if "payload_mass" in effects:
        lo, hi = effects["payload_mass"]["range_kg"]
        payload = float(rng.uniform(lo, hi))
    w_head = np.zeros_like(v)
    wind_speed = wind_from = 0.0
    if "wind" in effects:
        lo, hi = effects["wind"]["speed_range_ms"]
        wind_speed = float(rng.uniform(lo, hi))
        wind_from = float(rng.uniform(0, 2 * math.pi))
        gust = 1 + ou(len(t), DT, 20, 0.12, rng)
        # heading = direction of travel (rad from north, clockwise); wind blowing FROM wind_from
        w_head = wind_speed * gust * np.cos(hdg - wind_from)
    soc0 = float(rng.uniform(*fleet_def.get("soc0", (35, 98))))
    tr = dict(v=v, a=a, grade=grade, hdg=hdg, surf=surf, T=T, p_pa=p_pa, soc0=soc0,
              payload=payload, w_head=w_head)
    pb, soc, aux = physics(veh, effects, tr, rng)
    pb0, _, _ = physics(veh, {}, dict(tr, payload=0.0, w_head=np.zeros_like(v)), rng)
    # ---------------- logging ----------------
    hz = fleet_def["hz"]
    dt_log = 1.0 / hz
    n_log = int(t[-1] / dt_log)
    tl = np.arange(n_log) * dt_log + rng.uniform(-0.04, 0.04, n_log) * dt_log
    tl[0] = 0.0
    tl = np.clip(tl, 0, t[-1])
    idx = np.clip(np.round(tl / DT).astype(int), 0, len(t) - 1)
    keep = np.ones(n_log, bool)
    # dropped rows (logger gaps)
    for _ in range(rng.integers(0, 3)):
        g0 = rng.integers(10, n_log - 20)
        keep[g0:g0 + rng.integers(2, int(8 * hz) + 3)] = False
    idx = idx[keep]
    tl = tl[keep]
    n = len(idx)
    v_l = v[idx]
    speed = v_l * 3.6 + rng.normal(0, noise["speed_sd"], n)
    speed = np.maximum(0, np.round(speed / noise["speed_q"]) * noise["speed_q"])
    speed[v_l < 0.05] = 0.0
    speed = speed.astype(object)
    if rng.random() < 0.25:  # speed sensor dropouts
        for _ in range(rng.integers(1, 4)):
            j = rng.integers(5, n - 5)
            for jj in range(j, j + rng.integers(1, 3)):
                speed[jj] = None
    if rng.random() < 0.08:  # impossible spike
        j = rng.integers(5, n - 5)
        speed[j] = 255.0
    # GPS position
    x = np.cumsum(v * np.sin(hdg) * DT)
    y = np.cumsum(v * np.cos(hdg) * DT)
    lat0, lon0 = noise["lat0"] + rng.uniform(-0.2, 0.2), noise["lon0"] + rng.uniform(-0.2, 0.2)
    lat = lat0 + (y[idx] + rng.normal(0, 2.5, n)) / 111_320.0
    lon = lon0 + (x[idx] + rng.normal(0, 2.5, n)) / (111_320.0 * math.cos(math.radians(lat0)))
    alt_noise = ou(len(t), DT, 12.0, noise["alt_sd"], rng)[idx] + rng.normal(0, 0.5, n)
    alt = np.round((alt_true[idx] + alt_noise) * 10) / 10
    lat = lat.astype(object)
    lon = lon.astype(object)
    alt = alt.astype(object)
    if rng.random() < 0.3:  # GPS dropout (tunnel / urban canyon)
        j = rng.integers(10, n - int(70 * hz) - 10)
        L = rng.integers(int(10 * hz), int(60 * hz))
        for jj in range(j, j + L):
            lat[jj] = lon[jj] = alt[jj] = None
    # battery
    has_batt = not noise["no_batt"][trip_no_global]
    V_true = ocv(soc[idx], veh["battery_nominal_voltage_v"])
    I_true = pb[idx] / V_true
    volt = np.round(V_true + rng.normal(0, 0.002 * veh["battery_nominal_voltage_v"], n), 1)
    curr = np.round(I_true + rng.normal(0, 0.6 + 0.004 * np.abs(I_true)), 2)
    soc_l = np.round(soc[idx] / noise["soc_q"]) * noise["soc_q"]
    Tl = np.round(T[idx] * 2) / 2
    # pedals from true wheel power
    thr = np.clip(100 * np.maximum(pb[idx] - aux[idx], 0) / (veh["p_max_kw"] * 1000) * 1.6, 0, 100)
    thr = np.where(a[idx] > -0.05, np.maximum(thr, np.where(v_l > 0.3, 4.0, 0.0)), 0.0)
    brk = np.clip(np.where(a[idx] < -0.25, -a[idx] / 6.0 * 100, 0.0), 0, 100)
    thr = np.round(thr + rng.normal(0, 0.3, n).clip(0), 1)
    brk = np.round(brk, 1)
    glitches = 0
    if rng.random() < 0.35:  # pedal glitches: both pressed / spikes
        for _ in range(rng.integers(1, 4)):
            j = rng.integers(5, n - 30)
            L = int(rng.integers(2, int(10 * hz) + 3))
            brk[j:j + L] = np.maximum(brk[j:j + L], rng.uniform(20, 60))
            thr[j:j + L] = np.maximum(thr[j:j + L], rng.uniform(20, 60))
            glitches += 1
        j = rng.integers(5, n - 5)
        thr[j] = 100.0
    cond = []
    T0r = float(np.mean(T))
    if T0r < -2:
        cond_p = {"dry": 0.4, "snow": 0.4, "ice": 0.2}
    elif T0r < 4:
        cond_p = {"dry": 0.5, "wet": 0.4, "snow": 0.1}
    else:
        cond_p = {"dry": 0.75, "wet": 0.25}
    trip_cond = rng.choice(list(cond_p), p=list(cond_p.values()))
    cond = np.full(n, trip_cond, dtype=object)
    trip_id = f"T{trip_no:03d}"
    ts = [start_time + timedelta(seconds=float(x)) for x in tl]
    df = pl.DataFrame({
        "vehicle_id": [vid] * n,
        "trip_id": [trip_id] * n,
        "timestamp": pl.Series(ts, dtype=pl.Datetime("ms", "UTC")),
        "speed_kmh": pl.Series(list(speed), dtype=pl.Float64),
        "latitude_deg": pl.Series(list(lat), dtype=pl.Float64),
        "longitude_deg": pl.Series(list(lon), dtype=pl.Float64),
        "altitude_m": pl.Series(list(alt), dtype=pl.Float64),
        "battery_voltage_v": pl.Series(volt if has_batt else [None] * n, dtype=pl.Float64),
        "battery_current_a": pl.Series(curr if has_batt else [None] * n, dtype=pl.Float64),
        "soc_pct": soc_l,
        "ambient_temp_c": Tl,
        "throttle_pct": thr,
        "brake_pct": brk,
        "road_surface": pl.Series(list(surf[idx]), dtype=pl.Utf8),
        "road_condition": pl.Series(list(cond), dtype=pl.Utf8),
        "drive_mode": [mode] * n,
    })
    if os.environ.get("GEN_DUMP"):
        DUMP[f"{vid}/{trip_id}"] = dict(t=t, v=v, a=a, grade=grade, pb=pb, pb0=pb0, tl=tl, idx=idx, alt=alt_true)
    # truth
    pb_l = pb[idx]
    moving = v > 1.0
    truth = dict(
        trip=f"{vid}/{trip_id}", vehicle_kind=vkind, has_battery=bool(has_batt),
        duration_min=round(float(t[-1]) / 60, 2), distance_km=round(float(s[-1]) / 1000, 3),
        n_rows=int(n), ambient_mean_c=round(T0r, 2), soc0=round(soc0, 2),
        soc_end=round(float(soc[-1]), 2),
        max_abs_grade_pct=round(float(np.max(np.abs(grade))) * 100, 2),
        energy_kwh_true_10hz=round(float(np.sum(pb) * DT / 3.6e6), 4),
        energy_kwh_baseline_physics_10hz=round(float(np.sum(pb0) * DT / 3.6e6), 4),
        effect_share_pct=round(float((np.sum(pb) - np.sum(pb0)) / np.sum(pb0) * 100), 2),
        energy_kwh_true_logged_samples=round(float(np.trapezoid(pb_l, tl) / 3.6e6), 4),
        driver_aggressiveness=round(aggress, 3), drive_mode=mode, road_condition=str(trip_cond),
        pedal_glitch_episodes=glitches,
        share_time_stopped=round(float(np.mean(v < 0.05)), 3),
    )
    if "payload_mass" in effects:
        truth["payload_kg"] = round(payload, 1)
    if "wind" in effects:
        truth["wind_speed_ms"] = round(wind_speed, 2)
        truth["wind_from_deg"] = round(math.degrees(wind_from), 1)
        truth["headwind_ms_time_mean_moving"] = round(float(np.mean(w_head[moving])), 3)
        truth["headwind_ms_distance_mean"] = round(float(np.sum(w_head * v) / np.sum(v)), 3)
    if "air_density" in effects:
        rho = p_pa / (R_DRY * (T + 273.15))
        truth["rho_mean"] = round(float(np.mean(rho)), 4)
    return df, truth, t[-1]


def write_fleet(name, seed):
    fd = FLEETS[name]
    rng = np.random.default_rng(seed)
    fdir = OUT / name
    if fdir.exists():
        import shutil
        shutil.rmtree(fdir)
    fdir.mkdir(parents=True)
    noise = dict(speed_sd=rng.uniform(0.3, 0.8), speed_q=float(rng.choice([0.1, 0.5, 1.0])),
                 alt_sd=fd.get("alt_sd", rng.uniform(2.0, 4.0)), soc_q=float(rng.choice([0.5, 1.0])),
                 lat0=rng.uniform(45, 52), lon0=rng.uniform(5, 15))
    vehicles = []
    counters = {}
    for k in fd["vehicles"]:
        counters[k] = counters.get(k, 0) + 1
        vehicles.append((f"{k.upper()}-{seed % 100:02d}{counters[k]:02d}", k))
    rows = []
    for vid, k in vehicles:
        row = {"vehicle_id": vid}
        row.update({c: VEHICLE_MODELS[k][c] for c in TABLE_COLS})
        rows.append(row)
    pl.DataFrame(rows).write_csv(fdir / "vehicles.csv")
    n_trips = int(rng.integers(30, 41))
    nb = np.zeros(n_trips, bool)
    nb[rng.choice(n_trips, size=int(round(n_trips / 4.5)), replace=False)] = True
    noise["no_batt"] = nb
    per_vehicle_frames = {vid: [] for vid, _ in vehicles}
    truths = []
    clock = {vid: datetime(2025, 11, 3, 6, 0, tzinfo=UTC) + timedelta(minutes=int(rng.integers(0, 600)))
             for vid, _ in vehicles}
    trip_no = {vid: 0 for vid, _ in vehicles}
    for i in range(n_trips):
        vid, k = vehicles[i % len(vehicles)]
        trip_no[vid] += 1
        df, tru, dur = make_trip(fd, vid, k, trip_no[vid], rng, clock[vid], noise, i)
        clock[vid] += timedelta(seconds=dur + rng.uniform(1800, 40000))
        truths.append(tru)
        fmt = fd["fmt"]
        if fmt == "csv_per_vehicle":
            per_vehicle_frames[vid].append(df)
        else:
            sub = fdir / "logs" / vid
            sub.mkdir(parents=True, exist_ok=True)
            base = sub / f"{vid}_{tru['trip'].split('/')[1]}"
            if fmt == "csv_per_trip":
                write_csv(df, base.with_suffix(".csv"))
            elif fmt == "csvgz_per_trip":
                import gzip
                with gzip.open(str(base) + ".csv.gz", "wt", encoding="utf-8") as fh:
                    fh.write(to_csv_text(df))
            elif fmt == "parquet_per_trip":
                df.write_parquet(base.with_suffix(".parquet"))
    if fd["fmt"] == "csv_per_vehicle":
        for vid, frames in per_vehicle_frames.items():
            if frames:
                write_csv(pl.concat(frames), fdir / f"{vid}_all_trips.csv")
    key = dict(
        fleet=name, seed=seed, fleet_dir=str(fdir), sampling_hz=fd["hz"], file_format=fd["fmt"],
        effects=sorted(fd["effects"]), effect_parameters=expected_params(fd, truths),
        effect_definitions=fd["effects"], noise={k: v for k, v in noise.items() if k != "no_batt"},
        vehicles={vid: k for vid, k in vehicles},
        vehicle_table={k: {c: VEHICLE_MODELS[k][c] for c in TABLE_COLS} for k in set(fd["vehicles"])},
        n_trips=n_trips, n_trips_without_battery=sum(not t["has_battery"] for t in truths),
        trips=truths,
        notes=("baseline rho0=1.20; wind not in any column; payload not in any column; "
               "battery power = V*I exactly (no internal resistance); SOC from terminal energy"),
    )
    (OUT / f"{name}.truth.json").write_text(json.dumps(key, indent=1))
    print(name, n_trips, "trips", key["n_trips_without_battery"], "without battery")


def expected_params(fd, truths):
    out = {}
    e = fd["effects"]
    kinds = sorted(set(fd["vehicles"]))
    if "regen_low_speed_cutoff" in e:
        out["regen_low_speed_cutoff"] = {"cutoff_speed_kmh": e["regen_low_speed_cutoff"]["cutoff_speed_kmh"]}
    if "regen_soc_limit" in e:
        out["regen_soc_limit"] = {"soc_threshold_pct": e["regen_soc_limit"]["soc_threshold_pct"]}
    if "regen_power_limit" in e:
        cap = e["regen_power_limit"]["max_regen_power_kw"]
        out["regen_power_limit"] = {"max_regen_power_kw": cap, "_note": "cap on battery-side regen power",
                                    "_wheel_side_equivalent_kw": {k: round(cap / VEHICLE_MODELS[k]["regen_efficiency"], 1) for k in kinds}}
    if "rotational_inertia" in e:
        out["rotational_inertia"] = {"mass_factor": e["rotational_inertia"]["mass_factor"]}
    if "payload_mass" in e:
        out["payload_mass"] = {"payload_kg_by_trip": {t["trip"]: t["payload_kg"] for t in truths}}
    if "wind" in e:
        out["wind"] = {"headwind_ms_by_trip": {t["trip"]: t["headwind_ms_time_mean_moving"] for t in truths},
                       "_note": "time mean over moving samples (v>1 m/s); distance-weighted in trips[]"}
    if "auxiliary_load" in e:
        a = e["auxiliary_load"]
        out["auxiliary_load"] = {}
        for k in kinds:
            p0 = VEHICLE_MODELS[k]["auxiliary_power_w"]
            out["auxiliary_load"][k] = {"aux_power_w_at_0c": p0 + a["heat_w_per_k"] * a["heat_below_c"],
                                        "aux_power_w_at_20c": p0, "aux_power_w_at_30c": p0 + a["cool_w_per_k"] * (30 - a["cool_above_c"]),
                                        "extra_over_table_at_0c_w": a["heat_w_per_k"] * a["heat_below_c"]}
        if len(kinds) == 1:
            out["auxiliary_load"].update(out["auxiliary_load"][kinds[0]])
    if "rolling_temperature" in e:
        kk = e["rolling_temperature"]["k_per_K"]
        out["rolling_temperature"] = {"form": f"Cr(T)=Cr_table*exp({kk}*(20-T))",
                                      "ratio_0c_to_20c": round(math.exp(20 * kk), 4)}
        for k in kinds:
            c = VEHICLE_MODELS[k]["rolling_resistance_coefficient"]
            out["rolling_temperature"][k] = {"cr_at_0c": round(c * math.exp(20 * kk), 6), "cr_at_20c": c,
                                             "cr_at_-10c": round(c * math.exp(30 * kk), 6)}
        if len(kinds) == 1:
            out["rolling_temperature"].update(out["rolling_temperature"][kinds[0]])
    if "air_density" in e:
        out["air_density"] = {"form": "rho = p/(287.05 T); p = p_sea(99-103 kPa) exp(-alt/8434)",
                              "rho_mean_by_trip": {t["trip"]: t["rho_mean"] for t in truths}}
    if "rolling_surface" in e:
        out["rolling_surface"] = {"factors": SURF_FACTOR}
    return out


def to_csv_text(df):
    return df.with_columns(pl.col("timestamp").dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ")).write_csv()


def write_csv(df, path):
    Path(path).write_text(to_csv_text(df))


if __name__ == "__main__":
    names = sys.argv[1:] or list(FLEETS)
    for nm in names:
        write_fleet(nm, seed=1000 + list(FLEETS).index(nm) * 7 + 3)
