#!/usr/bin/env python3
# ruff: noqa: E702, B007, F841, B905, E731, B023, UP031  (kept as its author wrote it: style exemptions, not rewrites)
"""Independent EV trip-log generator (the eighth outside generator, trial 8), written from shared/spec only.

Written by a separate session from ``../shared/spec/*.md`` alone, without reading ``pipeline/``,
and kept as it was written (only this docstring, imports sorted; in the repository so that
``tests/outside/test_eighth_generator.py`` can run its fleets): a 13.2 t city bus at 1 Hz with a
4.5 kW base load, a 2.6 t delivery van at 2 Hz (all trips in one CSV.gz), a 1.55 t compact car
at 5 Hz on hills to 9 %; speed rounded to 1 km/h, SOC to 0.5 %, GPS dropouts, bad rows.

Usage: eighth_fleet.py OUT_ROOT [--seed N] [--only FLEET] [--as-name NAME]
Writes OUT_ROOT/fleets/<fleet>/ (input contract) and OUT_ROOT/keys/<fleet>.json.
Kinematics (speed/route/weather/payload draws) are identical in every fleet;
only the power physics differs by the concealed effect set.
"""
import argparse
import gzip
import json
import math
import os
import shutil
from datetime import UTC, datetime, timedelta

import numpy as np
import pandas as pd

G = 9.81
RHO0 = 1.20
R_DRY = 287.05
DT = 0.1  # internal physics step (10 Hz)
GUST_SD = float(os.environ.get('GEN8_GUST_SD', '0.2'))  # relative gust sd (variant runs only)
WIND_SCALE = float(os.environ.get('GEN8_WIND_SCALE', '1.0'))

VEHICLES = {
    "BUS1": dict(model="12 m city bus BEV", curb_mass_kg=13200.0, frontal_area_m2=8.3,
                 drag_coefficient=0.65, rolling_resistance_coefficient=0.0075,
                 wheel_radius_m=0.48, gear_ratio=14.0, battery_capacity_kwh=350.0,
                 battery_nominal_voltage_v=650.0, drivetrain_efficiency=0.85,
                 regen_efficiency=0.65, auxiliary_power_w=4500.0,
                 rate_hz=1, p_max_kw=250.0, a_max=1.1, b_comf=1.1, kind="bus",
                 n_trips=8, speed_q=1.0, cur_noise=3.0),
    "VAN1": dict(model="3.5 t class delivery van BEV", curb_mass_kg=2600.0, frontal_area_m2=4.2,
                 drag_coefficient=0.38, rolling_resistance_coefficient=0.0095,
                 wheel_radius_m=0.36, gear_ratio=10.5, battery_capacity_kwh=68.0,
                 battery_nominal_voltage_v=360.0, drivetrain_efficiency=0.87,
                 regen_efficiency=0.62, auxiliary_power_w=450.0,
                 rate_hz=2, p_max_kw=100.0, a_max=1.6, b_comf=1.6, kind="van",
                 n_trips=9, speed_q=1.0, cur_noise=1.5),
    "CAR1": dict(model="compact hatchback BEV", curb_mass_kg=1550.0, frontal_area_m2=2.25,
                 drag_coefficient=0.29, rolling_resistance_coefficient=0.0085,
                 wheel_radius_m=0.31, gear_ratio=9.0, battery_capacity_kwh=58.0,
                 battery_nominal_voltage_v=400.0, drivetrain_efficiency=0.89,
                 regen_efficiency=0.66, auxiliary_power_w=280.0,
                 rate_hz=5, p_max_kw=110.0, a_max=2.2, b_comf=1.8, kind="car",
                 n_trips=9, speed_q=0.1, cur_noise=1.0),
}
TABLE_COLS = ["vehicle_id", "model", "curb_mass_kg", "frontal_area_m2", "drag_coefficient",
              "rolling_resistance_coefficient", "wheel_radius_m", "gear_ratio",
              "battery_capacity_kwh", "battery_nominal_voltage_v", "drivetrain_efficiency",
              "regen_efficiency", "auxiliary_power_w"]

# Concealed-effect truth parameters (realistic sizes), per vehicle.
EFFECT_PARAMS = {
    "auxiliary_load": {  # extra HVAC power: heat below t_heat, cool above t_cool; per-trip +-8 %
        "BUS1": dict(heat_w_per_k=750.0, t_heat_c=16.0, cool_w_per_k=550.0, t_cool_c=22.0),
        "VAN1": dict(heat_w_per_k=110.0, t_heat_c=16.0, cool_w_per_k=70.0, t_cool_c=22.0),
        "CAR1": dict(heat_w_per_k=130.0, t_heat_c=17.0, cool_w_per_k=80.0, t_cool_c=22.0),
        "per_trip_sd": 0.08},
    "regen_power_limit": {"BUS1": dict(max_regen_power_kw=90.0),
                          "VAN1": dict(max_regen_power_kw=28.0),
                          "CAR1": dict(max_regen_power_kw=25.0),
                          "note": "cap on battery-side recovered power"},
    "regen_low_speed_cutoff": {"BUS1": dict(cutoff_speed_kmh=12.0),
                               "VAN1": dict(cutoff_speed_kmh=9.0),
                               "CAR1": dict(cutoff_speed_kmh=10.0)},
    "regen_soc_limit": {"BUS1": dict(soc_threshold_pct=88.0),
                        "VAN1": dict(soc_threshold_pct=92.0),
                        "CAR1": dict(soc_threshold_pct=90.0),
                        "note": "regen fully off while true SOC above threshold"},
    "rolling_temperature": {"formula": "Cr(T)=Cr_nom*fr(T)/fr(20), fr=8.53e-7T^2-1.50e-4T+0.0135 (001 eq.8)"},
    "air_density": {"formula": "rho=p/(R_dry*T), p=p_weather*exp(-alt/8434)"},
    "payload_mass": {"range_kg": {"BUS1": [300, 4200], "VAN1": [0, 900], "CAR1": [0, 320]}},
    "rotational_inertia": {"BUS1": dict(mass_factor=1.04), "VAN1": dict(mass_factor=1.06),
                           "CAR1": dict(mass_factor=1.05)},
    "wind": {"note": "per-trip wind speed 1.5-7 m/s, random direction, +-20 % gusts; "
                     "headwind = W cos(heading - from_dir)"},
    "powertrain_loss": {  # P_loss = idle + k_v v + k_T F_wheel^2, always on
        "BUS1": dict(idle_w=900.0, speed_w_per_mps=60.0, copper_w_per_kn2=4.0),
        "VAN1": dict(idle_w=350.0, speed_w_per_mps=30.0, copper_w_per_kn2=25.0),
        "CAR1": dict(idle_w=250.0, speed_w_per_mps=20.0, copper_w_per_kn2=50.0)},
    "rolling_speed": {"formula": "Cr_eff = Cr_nom*(1 + v_kmh/160)"},
    "rolling_surface": {"factors": {"highway": 1.00, "city_smooth": 1.05, "rural_smooth": 1.15,
                                    "rural_coarse": 1.35, "cobblestone": 1.40}},
}
SURF_F = EFFECT_PARAMS["rolling_surface"]["factors"]

FLEETS = {
    "null": [],
    "aux": ["auxiliary_load"],
    "regencap": ["regen_power_limit"],
    "cutoff": ["regen_low_speed_cutoff"],
    "soclim": ["regen_soc_limit"],
    "rolltemp": ["rolling_temperature"],
    "airdens": ["air_density"],
    "payload": ["payload_mass"],
    "inertia": ["rotational_inertia"],
    "wind": ["wind"],
    "ptloss": ["powertrain_loss"],
    "rollspeed": ["rolling_speed"],
    "rollsurf": ["rolling_surface"],
    "aux_payload": ["auxiliary_load", "payload_mass"],
    "wind_regencap": ["wind", "regen_power_limit"],
}


def fr_temp(t):
    return 8.53e-7 * t * t - 1.50e-4 * t + 0.0135


# ---------------------------------------------------------------- routes
def smooth(x, n):
    if n <= 1:
        return x
    k = np.hanning(n)
    k /= k.sum()
    pad = np.pad(x, (n, n), mode="edge")
    return np.convolve(pad, k, mode="same")[n:-n]


def make_route(rng, kind, idx):
    """Distance-indexed route at 1 m: speed limit, surface, grade, heading, stops."""
    if kind == "bus":
        L = int(rng.uniform(6500, 10500))
        segs = []
        s = 0
        while s < L:
            ln = int(rng.uniform(300, 1200))
            lim = rng.choice([30, 40, 50, 50, 60])
            surf = rng.choice(["city_smooth"] * 5 + ["cobblestone", "rural_smooth", "highway"])
            if surf == "cobblestone":
                lim = 30
            segs.append((s, min(L, s + ln), lim, surf))
            s += ln
        stop_gap = (280, 520)
        dwell = (12, 40)
        gmax = 0.035
        base_alt = 40.0
        lat0, lon0 = 51.44 + 0.01 * idx, 5.47
    elif kind == "van":
        L = int(rng.uniform(5500, 9000))
        segs = []
        s = 0
        while s < L:
            ln = int(rng.uniform(250, 900))
            lim = rng.choice([30, 50, 50, 50, 70])
            surf = rng.choice(["city_smooth"] * 4 + ["rural_smooth", "rural_coarse", "cobblestone"])
            if surf == "cobblestone":
                lim = 30
            segs.append((s, min(L, s + ln), lim, surf))
            s += ln
        stop_gap = (220, 480)
        dwell = (25, 110)
        gmax = 0.04
        base_alt = 120.0
        lat0, lon0 = 50.85 + 0.01 * idx, 4.35
    else:  # car: mixed, hills up to ~9 %
        L = int(rng.uniform(15000, 26000))
        segs = []
        s = 0
        while s < L:
            typ = rng.choice(["urban", "rural", "rural", "highway"])
            if typ == "urban":
                ln, lim = rng.uniform(800, 2000), rng.choice([30, 50, 50])
                surf = rng.choice(["city_smooth", "city_smooth", "cobblestone"])
                if surf == "cobblestone":
                    lim = 30
            elif typ == "rural":
                ln, lim = rng.uniform(1500, 4000), rng.choice([70, 80, 90])
                surf = rng.choice(["rural_smooth", "rural_smooth", "rural_coarse"])
            else:
                ln, lim, surf = rng.uniform(3000, 6000), rng.choice([100, 120]), "highway"
            segs.append((s, min(L, int(s + ln)), lim, surf, typ))
            s += int(ln)
        stop_gap = None
        dwell = (5, 30)
        gmax = 0.09
        base_alt = 480.0
        lat0, lon0 = 47.27 + 0.01 * idx, 11.40
    n = L + 1
    lim = np.zeros(n)
    surf = np.empty(n, dtype=object)
    typ_arr = np.empty(n, dtype=object)
    for sg in segs:
        a, b = sg[0], sg[1]
        lim[a:b + 1] = sg[2]
        surf[a:b + 1] = sg[3]
        typ_arr[a:b + 1] = sg[4] if len(sg) > 4 else "urban"
    # grade: piecewise random hills (constant-ish grades over 150-900 m) smoothed
    grade = np.zeros(n)
    s = 0
    while s < n:
        ln = int(rng.uniform(150, 900))
        if kind == "car":
            t = typ_arr[min(s, n - 1)]
            gm = gmax if t == "rural" else (0.05 if t == "urban" else 0.04)
        else:
            gm = gmax
        grade[s:s + ln] = rng.uniform(-gm, gm)
        s += ln
    grade = smooth(grade, 120)
    # heading: random turns
    hdg = np.zeros(n)
    h = rng.uniform(0, 360)
    s = 0
    while s < n:
        ln = int(rng.uniform(150, 700) if kind != "car" else rng.uniform(300, 2500))
        hdg[s:s + ln] = h
        h = (h + rng.choice([-90, 90, -30, 30, -60, 60, 0])) % 360
        s += ln
    hdg = np.degrees(np.unwrap(np.radians(hdg)))
    hdg = smooth(hdg, 25) % 360
    # stops
    stops = []
    if stop_gap:
        s = rng.uniform(*stop_gap)
        while s < L - 100:
            stops.append((float(s), float(rng.uniform(*dwell)), "stop"))
            s += rng.uniform(*stop_gap)
    else:  # car: junctions in urban parts only
        s = 400.0
        while s < L - 200:
            if typ_arr[int(s)] == "urban":
                stops.append((float(s), float(rng.uniform(*dwell)), "light"))
                s += rng.uniform(350, 800)
            else:
                s += 300
    return dict(L=L, lim=lim, surf=surf, grade=grade, hdg=hdg, stops=stops, base_alt=base_alt,
                lat0=lat0, lon0=lon0, kind=kind)


def reverse_route(r):
    L = r["L"]
    rr = dict(r)
    rr["lim"] = r["lim"][::-1].copy()
    rr["surf"] = r["surf"][::-1].copy()
    rr["grade"] = -r["grade"][::-1].copy()
    rr["hdg"] = (r["hdg"][::-1] + 180.0) % 360
    rr["stops"] = sorted([(L - s, d, k) for s, d, k in r["stops"]])
    alt_fwd = r["base_alt"] + np.concatenate([[0], np.cumsum(r["grade"][:-1])])
    rr["base_alt"] = float(alt_fwd[-1])
    # start point = end of forward route
    x, y = route_xy(r)
    rr["lat0"], rr["lon0"] = xy_to_latlon(r, x[-1], y[-1])
    return rr


def route_xy(r):
    h = np.radians(r["hdg"])
    x = np.concatenate([[0], np.cumsum(np.sin(h[:-1]))])
    y = np.concatenate([[0], np.cumsum(np.cos(h[:-1]))])
    return x, y


def xy_to_latlon(r, x, y):
    lat = r["lat0"] + y / 111_195.0
    lon = r["lon0"] + x / (111_195.0 * math.cos(math.radians(r["lat0"])))
    return lat, lon


# ---------------------------------------------------------------- driver
def drive(rng, r, veh, aggr, extra_stops):
    """Integrate speed at 10 Hz along route r. Returns arrays t, s, v."""
    L = r["L"]
    lim = r["lim"] / 3.6
    a_max0 = veh["a_max"] * aggr
    b_c = veh["b_comf"] * aggr
    stops = sorted(r["stops"] + extra_stops)
    si = 0
    s, v, a_prev = 0.0, 0.0, 0.0
    ou = 0.0
    tau_ou = 25.0
    T, S, V = [0.0], [0.0], [0.0]
    t = 0.0
    dwell_left = rng.uniform(5, 20)  # initial standstill
    mass = veh["curb_mass_kg"]
    while s < L - 0.5 and t < 3 * 3600:
        if dwell_left > 0:
            dwell_left -= DT
            a = 0.0
            v = 0.0
        else:
            ou += -ou / tau_ou * DT + 0.035 * math.sqrt(2 * DT / tau_ou) * rng.standard_normal()
            i = min(int(s), L)
            vt = lim[i] * (0.93 + 0.06 * aggr) * (1 + ou)
            # look ahead for lower limits within 400 m
            j2 = min(L, i + 400)
            ahead = lim[i:j2 + 1]
            d = np.arange(len(ahead))
            v_allow = np.sqrt(ahead ** 2 + 2 * 0.8 * b_c * d)
            vt = min(vt, float(v_allow.min()))
            # next stop
            a_stop = None
            if si < len(stops):
                ds = stops[si][0] - s
                if ds < 0.4:
                    if v < 0.6:
                        v = 0.0
                        dwell_left = stops[si][1]
                        si += 1
                        a_prev = 0.0
                        T.append(t + DT); S.append(s); V.append(0.0)
                        t += DT
                        continue
                    ds = 0.4
                need = v * v / (2 * max(ds - 0.3, 0.1))
                if need > 0.75 * b_c:
                    a_stop = -min(need, 3.5)
            a_cmd = float(np.clip(0.6 * (vt - v), -b_c, a_max0))
            # power limit
            if v > 1:
                a_cmd = min(a_cmd, veh["p_max_kw"] * 1000 * 0.85 / (mass * v) - G * r["grade"][i])
            a = a_prev + (a_cmd - a_prev) * min(1.0, DT / 0.9)
            if a_stop is not None:
                a = min(a, a_stop)
            if v < 0.3 and a_stop is not None and si < len(stops) and stops[si][0] - s < 3:
                # creep to stop
                a = -v / DT
        v_new = max(0.0, v + a * DT)
        s += 0.5 * (v + v_new) * DT
        v = v_new
        a_prev = a if dwell_left <= 0 else 0.0
        t += DT
        T.append(t); S.append(s); V.append(v)
    # final stop
    while V[-1] > 0:
        v = max(0.0, V[-1] - 1.5 * DT)
        t += DT
        T.append(t); S.append(S[-1] + 0.5 * (V[-1] + v) * DT); V.append(v)
    for _ in range(int(rng.uniform(5, 15) / DT)):
        t += DT
        T.append(t); S.append(S[-1]); V.append(0.0)
    return np.array(T), np.array(S), np.array(V)


# ---------------------------------------------------------------- trips (latent draws)
def build_trips(seed):
    rng = np.random.default_rng(seed)
    trips = []
    base_date = datetime(2026, 1, 5, tzinfo=UTC)
    for vi, (vid, veh) in enumerate(VEHICLES.items()):
        routes = [make_route(rng, veh["kind"], k) for k in range(2)]
        n = veh["n_trips"]
        temps = np.linspace(-7, 32, n)
        rng.shuffle(temps)
        for k in range(n):
            ri = k % 2
            rev = (k // 2) % 2 == 1
            r = routes[ri] if not rev else reverse_route(routes[ri])
            aggr = rng.uniform(0.8, 1.25)
            # extra traffic stops (lights / congestion) for bus & van
            extra = []
            if veh["kind"] != "car":
                for _ in range(int(rng.integers(3, 9))):
                    extra.append((float(rng.uniform(100, r["L"] - 150)), float(rng.uniform(5, 35)), "traffic"))
            else:
                for _ in range(int(rng.integers(0, 3))):
                    extra.append((float(rng.uniform(200, r["L"] - 300)), float(rng.uniform(3, 20)), "traffic"))
            t, s, v = drive(rng, r, veh, aggr, extra)
            day = int((temps[k] + 7) / 39 * 180) + int(rng.integers(0, 10))
            start = base_date + timedelta(days=day, hours=float(rng.uniform(6.5, 18)))
            soc0 = float(rng.uniform(95.5, 100.0)) if rng.random() < 0.45 else float(rng.uniform(35, 88))
            trip = dict(
                vehicle_id=vid, trip_id=f"{vid}-T{k+1:02d}", route=r, route_idx=ri, reversed=rev,
                t=t, s=s, v=v, start=start, temp_c=float(temps[k] + rng.normal(0, 1.0)),
                p_weather=float(rng.normal(101325, 900)),
                wind_speed=float(rng.uniform(1.5, 7.0)), wind_from=float(rng.uniform(0, 360)),
                gust_seed=int(rng.integers(1 << 30)),
                payload=float(rng.uniform(*EFFECT_PARAMS["payload_mass"]["range_kg"][vid])),
                aux_trip_factor=float(1 + rng.normal(0, EFFECT_PARAMS["auxiliary_load"]["per_trip_sd"])),
                soc0=soc0, aggr=aggr,
                condition=str(rng.choice(["dry", "dry", "dry", "wet"])) if temps[k] > 1 else str(rng.choice(["dry", "wet", "snow"])),
                no_pack=(k in (3, 7)),
                gps_dropout=(rng.random() < 0.4),
                noise_seed=int(rng.integers(1 << 30)),
            )
            trips.append(trip)
    return trips


# ---------------------------------------------------------------- physics
def physics(trip, effects):
    vid = trip["vehicle_id"]
    veh = VEHICLES[vid]
    r = trip["route"]
    t, s, v = trip["t"], trip["s"], trip["v"]
    n = len(t)
    a = np.gradient(v, t)
    idx = np.clip(s.astype(int), 0, r["L"])
    grade = r["grade"][idx]
    alpha = np.arctan(grade)
    hdg = r["hdg"][idx]
    surf = r["surf"][idx]
    alt = r["base_alt"] + np.concatenate([[0], np.cumsum(r["grade"][:-1])])[idx]
    T = trip["temp_c"] + 0.4 * np.sin(t / 900.0)  # slow drift along trip
    m = veh["curb_mass_kg"]
    Cr = veh["rolling_resistance_coefficient"]
    CdA = veh["frontal_area_m2"] * veh["drag_coefficient"]
    eta_d, eta_r = veh["drivetrain_efficiency"], veh["regen_efficiency"]
    p_aux = veh["auxiliary_power_w"]

    def wheel_power(eff):
        mm = m + (trip["payload"] if "payload_mass" in eff else 0.0)
        cr = np.full(n, Cr)
        if "rolling_temperature" in eff:
            cr = cr * fr_temp(T) / fr_temp(20.0)
        if "rolling_speed" in eff:
            cr = cr * (1 + v * 3.6 / 160.0)
        if "rolling_surface" in eff:
            cr = cr * np.array([SURF_F[x] for x in surf])
        rho = np.full(n, RHO0)
        if "air_density" in eff:
            p = trip["p_weather"] * np.exp(-alt / 8434.0)
            rho = p / (R_DRY * (T + 273.15))
        vair = v.copy()
        head = np.zeros(n)
        if "wind" in eff:
            g = np.random.default_rng(trip["gust_seed"])
            gust = np.zeros(n)
            x = 0.0
            for i in range(0, n, 10):
                x += -x / 8.0 * 1.0 + GUST_SD * math.sqrt(2 / 8.0) * g.standard_normal()
                gust[i:i + 10] = x
            W = WIND_SCALE * trip["wind_speed"] * (1 + gust)
            head = W * np.cos(np.radians(hdg - trip["wind_from"]))
            vair = v + head
        m_in = mm * (EFFECT_PARAMS["rotational_inertia"][vid]["mass_factor"] if "rotational_inertia" in eff else 1.0)
        F = (mm * G * cr * np.cos(alpha) + 0.5 * rho * CdA * vair * np.abs(vair)
             + mm * G * np.sin(alpha) + m_in * a)
        F = np.where(v > 0.05, F, np.minimum(F, 0) * 0)  # standing: no wheel power
        return F, F * v, head

    F, Pw, head = wheel_power(effects)
    _, Pw_base, _ = wheel_power([])
    aux = np.full(n, p_aux)
    if "auxiliary_load" in effects:
        q = EFFECT_PARAMS["auxiliary_load"][vid]
        extra = q["heat_w_per_k"] * np.maximum(0, q["t_heat_c"] - T) + q["cool_w_per_k"] * np.maximum(0, T - q["t_cool_c"])
        aux = aux + extra * trip["aux_trip_factor"]
    Pb_drive = np.where(Pw >= 0, Pw / eta_d, 0.0)
    regen = np.where(Pw < 0, Pw * eta_r, 0.0)  # <= 0
    # SOC must be integrated sequentially for the soc limit
    cap_j = veh["battery_capacity_kwh"] * 3.6e6
    if "regen_power_limit" in effects:
        regen = np.maximum(regen, -1000 * EFFECT_PARAMS["regen_power_limit"][vid]["max_regen_power_kw"])
    if "regen_low_speed_cutoff" in effects:
        regen = np.where(v * 3.6 < EFFECT_PARAMS["regen_low_speed_cutoff"][vid]["cutoff_speed_kmh"], 0.0, regen)
    loss = np.zeros(n)
    if "powertrain_loss" in effects:
        q = EFFECT_PARAMS["powertrain_loss"][vid]
        loss = q["idle_w"] + q["speed_w_per_mps"] * v + q["copper_w_per_kn2"] * (F / 1000.0) ** 2 * (v > 0.05)
    P_other = Pb_drive + aux + loss
    dt = np.diff(t, append=t[-1] + DT)
    soc = np.empty(n)
    if "regen_soc_limit" in effects:
        thr = EFFECT_PARAMS["regen_soc_limit"][vid]["soc_threshold_pct"]
        e = 0.0
        for i in range(n):
            soc[i] = trip["soc0"] - e / cap_j * 100
            if soc[i] > thr:
                regen[i] = 0.0
            e += (P_other[i] + regen[i]) * dt[i]
        P = P_other + regen
    else:
        P = P_other + regen
        e = np.concatenate([[0], np.cumsum(P[:-1] * dt[:-1])])
        soc = trip["soc0"] - e / cap_j * 100
    Pb_base = np.where(Pw_base >= 0, Pw_base / eta_d, Pw_base * eta_r) + p_aux
    return dict(P=P, P_base=Pb_base, soc=soc, T=T, alt=alt, hdg=hdg, surf=surf, grade=grade,
                a=a, head=head)


# ---------------------------------------------------------------- logging
def log_trip(trip, ph):
    vid = trip["vehicle_id"]
    veh = VEHICLES[vid]
    rng = np.random.default_rng(trip["noise_seed"])
    k = int(round(1 / (veh["rate_hz"] * DT)))
    sel = np.arange(0, len(trip["t"]), k)
    t = trip["t"][sel]
    n = len(sel)
    r = trip["route"]
    x, y = route_xy(r)
    idx = np.clip(trip["s"][sel].astype(int), 0, r["L"])
    # interpolate position along route distance
    sd = trip["s"][sel]
    xs = np.interp(sd, np.arange(r["L"] + 1), x)
    ys = np.interp(sd, np.arange(r["L"] + 1), y)
    lat, lon = xy_to_latlon(r, xs + rng.normal(0, 1.5, n), ys + rng.normal(0, 1.5, n))
    alt_true = ph["alt"][sel]
    if veh["kind"] == "car":  # barometric: small noise, 0.1 m steps
        alt = np.round(alt_true + rng.normal(0, 0.4, n) + 0.5 * np.sin(t / 700), 1)
    elif veh["kind"] == "van":  # GPS white noise, 1 m steps
        alt = np.round(alt_true + rng.normal(0, 2.0, n))
    else:  # GPS, white + slow wander
        ou = np.zeros(n)
        for i in range(1, n):
            ou[i] = ou[i - 1] * math.exp(-1 / 20.0) + 1.2 * math.sqrt(1 - math.exp(-2 / 20.0)) * rng.standard_normal()
        alt = np.round(alt_true + rng.normal(0, 1.2, n) + ou, 1)
    spd = trip["v"][sel] * 3.6 + rng.normal(0, 0.25, n) * (trip["v"][sel] > 0)
    spd = np.maximum(0, np.round(spd / veh["speed_q"]) * veh["speed_q"])
    soc = np.round(ph["soc"][sel] * 2) / 2  # 0.5 %
    vnom = veh["battery_nominal_voltage_v"]
    voc = vnom * (0.90 + 0.0018 * ph["soc"][sel])  # no IR sag (battery_resistance not concealed)
    volt = np.round(voc + rng.normal(0, 0.3, n), 1)
    cur = np.round(ph["P"][sel] / volt + rng.normal(0, veh["cur_noise"], n), 1)
    temp = np.round(ph["T"][sel] + rng.normal(0, 0.15, n), 1)
    ts = [trip["start"] + timedelta(seconds=float(tt) + float(j)) for tt, j in zip(t, rng.normal(0, 0.008, n))]
    df = pd.DataFrame({
        "vehicle_id": vid, "trip_id": trip["trip_id"],
        "timestamp": ts, "speed_kmh": spd, "latitude_deg": np.round(lat, 7), "longitude_deg": np.round(lon, 7),
        "altitude_m": alt, "battery_voltage_v": volt, "battery_current_a": cur, "soc_pct": soc,
        "ambient_temp_c": temp, "road_surface": ph["surf"][sel], "road_condition": trip["condition"],
    })
    if veh["kind"] == "car":
        pw = ph["P"][sel]
        df["throttle_pct"] = np.round(np.clip(pw / (veh["p_max_kw"] * 10), 0, 100), 0)
        df["brake_pct"] = np.round(np.clip(-pw / 600.0, 0, 100) * (pw < -2000), 0)
    defects = []
    if trip["no_pack"]:
        df["battery_voltage_v"] = np.nan
        df["battery_current_a"] = np.nan
        defects.append("no_pack_channels")
    if trip["gps_dropout"]:
        mv = np.where(trip["v"][sel] > 5)[0]
        i0 = int(mv[len(mv) // 2])
        nd = int(rng.uniform(15, 40) * veh["rate_hz"])
        df.loc[i0:i0 + nd - 1, ["latitude_deg", "longitude_deg", "altitude_m"]] = np.nan
        defects.append(f"gps_dropout rows {i0}-{i0+nd-1}")
    # duplicated timestamp row
    j = int(n * 0.3)
    df = pd.concat([df.iloc[:j + 1], df.iloc[j:j + 1], df.iloc[j + 1:]], ignore_index=True)
    defects.append(f"duplicate row at {j}")
    if veh["kind"] == "car":
        j = int(n * 0.6)
        df.loc[j, "speed_kmh"] = 655.35
        defects.append(f"speed spike 655.35 at row {j}")
    return df, defects, sel


def iso(ts):
    return ts.strftime("%Y-%m-%dT%H:%M:%S.") + f"{ts.microsecond // 1000:03d}Z"


def write_csv_with_bad_rows(df, path, bad, gz=False):
    d = df.copy()
    d["timestamp"] = [iso(x) for x in d["timestamp"]]
    lines = d.to_csv(index=False, lineterminator="\n", float_format="%.7g").splitlines()
    nf = len(lines[0].split(","))
    out = [lines[0]]
    for i, ln in enumerate(lines[1:]):
        out.append(ln)
        if bad and i in bad:
            kind = bad[i]
            f = ln.split(",")
            if kind == "short":
                out.append(",".join(f[:5]))
            elif kind == "err":
                f[3] = "ERR"
                out.append(",".join(f))
            elif kind == "extra":
                out.append(",".join(f + ["999"]))
    txt = "\n".join(out) + "\n"
    if gz:
        with gzip.open(path, "wt", encoding="utf-8") as fh:
            fh.write(txt)
    else:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(txt)
    return nf


def elevation_gain(alt, min_step=0.0):
    d = np.diff(alt)
    return float(d[d > 0].sum())


def write_fleet(root, name, effects, trips):
    fdir = os.path.join(root, "fleets", name)
    if os.path.exists(fdir):
        shutil.rmtree(fdir)
    os.makedirs(os.path.join(fdir, "bus"))
    os.makedirs(os.path.join(fdir, "van"))
    os.makedirs(os.path.join(fdir, "car"))
    vt = pd.DataFrame([{c: (vid if c == "vehicle_id" else VEHICLES[vid][c]) for c in TABLE_COLS} for vid in VEHICLES])
    vt.to_csv(os.path.join(fdir, "vehicles.csv"), index=False)
    key = {"fleet": name, "concealed": effects,
           "effect_params": {e: EFFECT_PARAMS[e] for e in effects},
           "vehicles": {vid: {c: VEHICLES[vid][c] for c in TABLE_COLS[1:]} | {"rate_hz": VEHICLES[vid]["rate_hz"]} for vid in VEHICLES},
           "trips": {}}
    if "rolling_temperature" in effects:
        key["effect_params"]["rolling_temperature"]["by_vehicle"] = {
            vid: dict(cr_at_0c=VEHICLES[vid]["rolling_resistance_coefficient"] * fr_temp(0) / fr_temp(20),
                      cr_at_20c=VEHICLES[vid]["rolling_resistance_coefficient"]) for vid in VEHICLES}
    if "auxiliary_load" in effects:
        bv = {}
        for vid in VEHICLES:
            q = EFFECT_PARAMS["auxiliary_load"][vid]
            base = VEHICLES[vid]["auxiliary_power_w"]
            f = lambda T: q["heat_w_per_k"] * max(0, q["t_heat_c"] - T) + q["cool_w_per_k"] * max(0, T - q["t_cool_c"])
            bv[vid] = dict(aux_power_w_at_0c_total=base + f(0), aux_power_w_at_20c_total=base + f(20),
                           extra_w_at_0c=f(0), extra_w_at_20c=f(20), extra_w_at_30c=f(30))
        key["effect_params"]["auxiliary_load"]["by_vehicle"] = bv
    van_frames = []
    bus_bad = {1: {150: "short"}, 4: {400: "err"}}
    for ti, trip in enumerate(trips):
        ph = physics(trip, effects)
        df, defects, sel = log_trip(trip, ph)
        vid = trip["vehicle_id"]
        t = trip["t"]
        dtt = np.diff(t)
        P = ph["P"]
        e_true = float(np.sum(0.5 * (P[1:] + P[:-1]) * dtt) / 3.6e6)
        e_base = float(np.sum(0.5 * (ph["P_base"][1:] + ph["P_base"][:-1]) * dtt) / 3.6e6)
        ts_l = t[sel]
        Pl = P[sel]
        e_logged = float(np.sum(0.5 * (Pl[1:] + Pl[:-1]) * np.diff(ts_l)) / 3.6e6)
        moving = trip["v"] > 0.5
        tk = f"{vid}/{trip['trip_id']}"
        info = dict(distance_km=float(trip["s"][-1] / 1000), duration_min=float(t[-1] / 60),
                    elev_gain_m=elevation_gain(trip["route"]["base_alt"] + np.concatenate([[0], np.cumsum(trip["route"]["grade"][:-1])])[: int(trip["s"][-1]) + 1]),
                    energy_true_kwh=e_true, energy_true_logged_samples_kwh=e_logged,
                    energy_baseline_true_inputs_kwh=e_base,
                    effect_share_pct=100 * (e_true - e_base) / e_base if e_base else None,
                    ambient_c=trip["temp_c"], soc0=trip["soc0"], soc_end=float(ph["soc"][-1]),
                    no_pack=trip["no_pack"], route=trip["route_idx"], reversed=trip["reversed"],
                    road_condition=trip["condition"], defects=defects, n_rows=int(len(df)),
                    max_abs_grade_pct=float(100 * np.abs(ph["grade"]).max()))
        if "payload_mass" in effects:
            info["payload_kg"] = trip["payload"]
        if "wind" in effects:
            info["wind_speed_ms"] = trip["wind_speed"]
            info["wind_from_deg"] = trip["wind_from"]
            info["mean_headwind_ms_time_moving"] = float(ph["head"][moving].mean())
            info["mean_headwind_ms_distance"] = float(np.sum(ph["head"] * trip["v"]) / np.sum(trip["v"]))
        if "auxiliary_load" in effects:
            info["aux_trip_factor"] = trip["aux_trip_factor"]
        key["trips"][tk] = info
        if vid == "BUS1":
            write_csv_with_bad_rows(df, os.path.join(fdir, "bus", f"{trip['trip_id']}.csv"), bus_bad.get(len([k for k in key['trips'] if k.startswith('BUS1')]) - 1))
        elif vid == "VAN1":
            van_frames.append(df)
        else:
            d = df.copy()
            d["timestamp"] = pd.to_datetime(d["timestamp"], utc=True)
            d.to_parquet(os.path.join(fdir, "car", f"{trip['trip_id']}.parquet"), index=False)
    vdf = pd.concat(van_frames, ignore_index=True)
    write_csv_with_bad_rows(vdf, os.path.join(fdir, "van", "van1_all_trips.csv.gz"), {5000: "extra", 9000: "short"}, gz=True)
    key["file_defects"] = {"bus/BUS1-T02.csv": "one short row (5 fields) after data row 150",
                           "bus/BUS1-T05.csv": "one row with speed 'ERR' after data row 400",
                           "van/van1_all_trips.csv.gz": "one row with an extra field after data row 5000, one short row after 9000"}
    kdir = os.path.join(root, "keys")
    os.makedirs(kdir, exist_ok=True)
    with open(os.path.join(kdir, f"{name}.json"), "w") as fh:
        json.dump(key, fh, indent=1, default=str)
    return key


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=8)
    ap.add_argument("--only", default="")
    ap.add_argument("--as-name", default="", help="write the (single) --only fleet under this name")
    a = ap.parse_args()
    trips = build_trips(a.seed)
    names = a.only.split(",") if a.only else list(FLEETS)
    for nm in names:
        k = write_fleet(a.out, a.as_name or nm, FLEETS[nm], trips)
        sh = [v["effect_share_pct"] for v in k["trips"].values()]
        print(nm, FLEETS[nm], "effect share %% min/median/max: %.2f %.2f %.2f" % (min(sh), np.median(sh), max(sh)), flush=True)


if __name__ == "__main__":
    main()
