#!/usr/bin/env python3
# ruff: noqa: E401, E702, E741, F401, F841, I001, W291  (kept as its author wrote it: style exemptions, not rewrites)
"""Independent EV trip-log generator (the ninth outside generator, trial 9), written from shared/spec only.

Written by a separate session from ``../shared/spec/*.md`` alone, without reading ``pipeline/``,
and kept as it was written (only this docstring and the ruff exemptions added; in the repository
so that ``tests/outside/test_ninth_generator.py`` can run its fleets).
gen9: independent EV fleet trip-log simulator (written from the spec only).

Fleet: ride-hailing taxi (long idles, short hops, night shifts over midnight),
small city car (2 Hz, baro altitude), delivery van (local-time offset
timestamps, parquet per vehicle-day), 90 km/h-limited heavy motorway truck
(csv.gz per trip, 1 % SOC steps, logging gaps, GPS tunnel dropouts).

usage: gen9.py OUTDIR KEYJSON --effects e1,e2 [--seed N]
"""
import argparse, json, math, os, gzip
import numpy as np
import pandas as pd

G = 9.81
RHO0 = 1.20
R_DRY = 287.05
DT = 0.2  # internal simulation step, s

VEH = [
    dict(vehicle_id="TX-07", model="ride-hail sedan", curb_mass_kg=1780.0, frontal_area_m2=2.30,
         drag_coefficient=0.27, rolling_resistance_coefficient=0.0090, wheel_radius_m=0.334,
         gear_ratio=9.0, battery_capacity_kwh=64.0, battery_nominal_voltage_v=356.0,
         drivetrain_efficiency=0.87, regen_efficiency=0.68, auxiliary_power_w=550.0,
         duty="taxi", hz=1.0, jitter=0.25, fmt="csv_day", alt="gps", soc_q=0.1, ts="Z",
         i_offset=0.15, p_rated=150e3, a_acc=1.8, a_dec=2.2, payload=(80, 380)),
    dict(vehicle_id="CITY-2", model="small city car", curb_mass_kg=1160.0, frontal_area_m2=2.05,
         drag_coefficient=0.31, rolling_resistance_coefficient=0.0100, wheel_radius_m=0.300,
         gear_ratio=9.3, battery_capacity_kwh=37.0, battery_nominal_voltage_v=330.0,
         drivetrain_efficiency=0.85, regen_efficiency=0.65, auxiliary_power_w=350.0,
         duty="city", hz=2.0, jitter=0.03, fmt="csvgz_trip", alt="baro", soc_q=0.4, ts="Z",
         i_offset=-0.10, p_rated=80e3, a_acc=1.5, a_dec=1.8, payload=(0, 250)),
    dict(vehicle_id="VAN-31", model="delivery van 3.5t", curb_mass_kg=2650.0, frontal_area_m2=4.60,
         drag_coefficient=0.35, rolling_resistance_coefficient=0.0095, wheel_radius_m=0.355,
         gear_ratio=10.2, battery_capacity_kwh=75.0, battery_nominal_voltage_v=400.0,
         drivetrain_efficiency=0.86, regen_efficiency=0.62, auxiliary_power_w=800.0,
         duty="van", hz=1.0, jitter=0.15, fmt="parquet_day", alt="gps", soc_q=0.25, ts="+01:00",
         i_offset=-0.20, p_rated=120e3, a_acc=1.2, a_dec=1.6, payload=(100, 900)),
    dict(vehicle_id="TRK-90", model="e-tractor+trailer", curb_mass_kg=16500.0, frontal_area_m2=9.8,
         drag_coefficient=0.58, rolling_resistance_coefficient=0.0055, wheel_radius_m=0.495,
         gear_ratio=12.0, battery_capacity_kwh=540.0, battery_nominal_voltage_v=680.0,
         drivetrain_efficiency=0.90, regen_efficiency=0.72, auxiliary_power_w=2200.0,
         duty="truck", hz=1.0, jitter=0.05, fmt="csvgz_trip", alt="baro", soc_q=1.0, ts="Z",
         i_offset=0.30, p_rated=400e3, a_acc=0.45, a_dec=0.9, payload=(1500, 12000)),
]
TABLE_COLS = ["vehicle_id", "model", "curb_mass_kg", "frontal_area_m2", "drag_coefficient",
              "rolling_resistance_coefficient", "wheel_radius_m", "gear_ratio",
              "battery_capacity_kwh", "battery_nominal_voltage_v", "drivetrain_efficiency",
              "regen_efficiency", "auxiliary_power_w"]

SURF_F = dict(highway=1.00, city_smooth=1.05, rural_smooth=1.15, rural_coarse=1.35, cobblestone=1.40)
MU = dict(dry=0.9, wet=0.6, snow=0.3, ice=0.12)

# concealed-physics parameters (the answer key)
P = dict(
    aux_heat_w_per_k=40.0, aux_cool_w_per_k=35.0, aux_t_heat=16.0, aux_t_cool=24.0,  # x size factor
    regen_cutoff_kmh=15.0,
    regen_cap_kw={"TX-07": 15.0, "CITY-2": 10.0, "VAN-31": 20.0, "TRK-90": 60.0},
    soc_full_regen=90.0, soc_no_regen=94.0,
    cr_temp_slope=0.012,   # Cr(T) = Cr20 * (1 + s*(20-T))
    rot_factor={"TX-07": 1.10, "CITY-2": 1.10, "VAN-31": 1.09, "TRK-90": 1.06},
    ptl={"TX-07": (220, 3500, 700), "CITY-2": (150, 2200, 450), "VAN-31": (300, 4000, 900),
         "TRK-90": (900, 22000, 4500)},  # idle W, W at full-force^2, W at 100 km/h (linear in v)
    slip_k=0.06,
)
AUX_SCALE = {"TX-07": 1.0, "CITY-2": 0.8, "VAN-31": 1.4, "TRK-90": 2.5}


def temp_true(rng, day_mean, t_hours):
    # smooth diurnal cycle, min ~05h, max ~15h
    return day_mean + 5.0 * np.sin(2 * np.pi * (t_hours - 9.0) / 24.0)


def make_profile(rng, veh, dur_s, road):
    """Driver model: legs (cruise speed, distance) with stops/idles/crawls. Returns arrays at DT."""
    duty = veh["duty"]
    n = int(dur_s / DT)
    v = np.zeros(n); a_cmd = np.zeros(n)
    i = 0
    cur = 0.0
    a_acc = veh["a_acc"]; a_dec = veh["a_dec"]
    slippery = road in ("snow", "ice")
    if slippery:
        a_acc = min(a_acc, 0.55 * MU[road] * G)
        a_dec = min(a_dec, 0.5 * MU[road] * G)
    while i < n:
        r = rng.random()
        if duty == "taxi":
            if r < 0.18:
                kind, vc, dist, dwell = "idle", 0, 0, rng.uniform(60, 420)   # waiting for a fare
            elif r < 0.50:
                kind, vc, dist, dwell = "crawl", rng.uniform(8, 18), rng.uniform(80, 300), rng.uniform(2, 10)
            else:
                kind, vc, dist, dwell = "hop", rng.uniform(30, 58), rng.uniform(250, 1500), rng.uniform(5, 45)
        elif duty == "city":
            if r < 0.35:
                kind, vc, dist, dwell = "crawl", rng.uniform(8, 20), rng.uniform(60, 250), rng.uniform(3, 15)
            elif r < 0.8:
                kind, vc, dist, dwell = "hop", rng.uniform(30, 52), rng.uniform(200, 900), rng.uniform(5, 40)
            else:
                kind, vc, dist, dwell = "ring", rng.uniform(65, 90), rng.uniform(1500, 5000), rng.uniform(5, 20)
        elif duty == "van":
            if r < 0.35:
                kind, vc, dist, dwell = "hop", rng.uniform(25, 50), rng.uniform(150, 800), rng.uniform(60, 240)  # delivery stop
            elif r < 0.7:
                kind, vc, dist, dwell = "hop", rng.uniform(30, 55), rng.uniform(300, 1200), rng.uniform(5, 30)
            else:
                kind, vc, dist, dwell = "rural", rng.uniform(60, 85), rng.uniform(1500, 5000), rng.uniform(5, 20)
        else:  # truck
            if r < 0.85:
                kind, vc, dist, dwell = "motorway", 90.0, rng.uniform(8000, 25000), 0
            else:
                kind, vc, dist, dwell = "slow", rng.uniform(20, 60), rng.uniform(1000, 4000), rng.uniform(0, 60)
        vc /= 3.6
        if slippery:
            vc *= 0.85
        if kind == "idle":
            k = int(dwell / DT)
            v[i:i + k] = 0.0
            i += k
            continue
        hard = duty in ("taxi", "city") and rng.random() < 0.3
        dec = a_dec * (1.6 if hard and not slippery else 1.0)
        s = 0.0
        ou = 0.0
        while i < n:
            rem = dist - s
            stopping = rem <= cur * cur / (2 * dec) + 0.5 and dwell > 0
            if kind in ("motorway",):
                stopping = False
            if stopping:
                acc = -dec if cur > 0 else 0.0
                if cur <= 0.05:
                    cur = 0.0
                    break
            else:
                ou += -ou * DT / 20.0 + rng.normal(0, 0.25) * math.sqrt(DT)
                tgt = vc + ou
                if kind == "motorway":
                    tgt = min(tgt, 90.0 / 3.6)  # speed limiter
                err = tgt - cur
                acc = np.clip(err * 0.6, -dec * 0.6, a_acc * (1 - 0.5 * cur / 30.0))
                if rem <= 0 and dwell == 0:
                    break
            cur = max(0.0, cur + acc * DT)
            if kind == "motorway":
                cur = min(cur, 90.0 / 3.6 + 0.05)
            v[i] = cur
            s += cur * DT
            i += 1
        k = int(dwell / DT)
        v[i:i + k] = 0.0
        i += k
    v = v[:n]
    # smooth accel (jerk limit) with a short moving average
    ker = np.ones(5) / 5
    v = np.convolve(np.pad(v, 2, mode="edge"), ker, mode="valid")[:n]
    v = np.maximum(v, 0)
    return v


def surfaces_for(rng, duty, dist):
    """piecewise road surface along distance"""
    if duty == "truck":
        opts, pr = ["highway", "rural_smooth", "city_smooth"], [0.8, 0.15, 0.05]
    elif duty == "van":
        opts, pr = ["city_smooth", "rural_smooth", "rural_coarse", "cobblestone", "highway"], [0.4, 0.25, 0.15, 0.1, 0.1]
    else:
        opts, pr = ["city_smooth", "cobblestone", "rural_smooth", "rural_coarse", "highway"], [0.45, 0.2, 0.15, 0.1, 0.1]
    bounds = [0.0]; labs = []
    while bounds[-1] < dist[-1] + 1:
        bounds.append(bounds[-1] + rng.uniform(400, 3000))
        labs.append(rng.choice(opts, p=pr))
    idx = np.searchsorted(np.array(bounds), dist, side="right") - 1
    return np.array(labs)[np.clip(idx, 0, len(labs) - 1)]


def batt_power(veh, v, a, grade, T, p_pa, soc, surf, cond, payload, headwind, effects):
    vid = veh["vehicle_id"]
    m = veh["curb_mass_kg"] + (payload if "payload_mass" in effects else 0.0)
    Cr = np.full_like(v, veh["rolling_resistance_coefficient"])
    if "rolling_temperature" in effects:
        Cr = Cr * np.clip(1 + P["cr_temp_slope"] * (20 - T), 0.85, 1.6)
    if "rolling_speed" in effects:
        Cr = Cr * (1 + v * 3.6 / 160.0)
    if "rolling_surface" in effects:
        Cr = Cr * np.vectorize(SURF_F.get)(surf)
    rho = p_pa / (R_DRY * (T + 273.15)) if "air_density" in effects else RHO0
    vair = v + headwind if "wind" in effects else v
    CdA = veh["drag_coefficient"] * veh["frontal_area_m2"]
    mi = m * (P["rot_factor"][vid] if "rotational_inertia" in effects else 1.0)
    cosa = np.cos(np.arctan(grade)); sina = np.sin(np.arctan(grade))
    F = m * G * Cr * cosa + 0.5 * rho * CdA * vair * np.abs(vair) + m * G * sina + mi * a
    F = np.where(v < 0.01, np.minimum(F, 0) * 0, F)  # standstill: no wheel power
    Pw = F * v
    drive = Pw >= 0
    Pb = np.where(drive, Pw / veh["drivetrain_efficiency"], Pw * veh["regen_efficiency"])
    if "wheel_slip" in effects:
        mu = np.vectorize(MU.get)(cond)
        u = np.clip(np.maximum(F, 0) / (mu * m * G * 0.55), 0, 0.95)
        s = np.clip(P["slip_k"] * u / (1 - 0.8 * u), 0, 0.3)
        Pb = Pb + np.where(drive, Pw * s / (1 - s) / veh["drivetrain_efficiency"], 0.0)
    regen = ~drive
    if "regen_low_speed_cutoff" in effects:
        Pb = np.where(regen & (v * 3.6 < P["regen_cutoff_kmh"]), 0.0, Pb)
    if "regen_soc_limit" in effects:
        frac = np.clip((P["soc_no_regen"] - soc) / (P["soc_no_regen"] - P["soc_full_regen"]), 0, 1)
        Pb = np.where(regen, Pb * frac, Pb)
    if "regen_power_limit" in effects:
        Pb = np.where(regen, np.maximum(Pb, -P["regen_cap_kw"][vid] * 1e3), Pb)
    if "powertrain_loss" in effects:
        p0, pt, pv = P["ptl"][vid]
        Fmax = m * 3.0
        Pb = Pb + p0 + np.where(v > 0.01, pt * (F / Fmax) ** 2 + pv * (v * 3.6 / 100.0), 0.0)
    if "auxiliary_load" in effects:
        sc = AUX_SCALE[vid]
        aux = veh["auxiliary_power_w"] + sc * (P["aux_heat_w_per_k"] * np.maximum(0, P["aux_t_heat"] - T)
                                               + P["aux_cool_w_per_k"] * np.maximum(0, T - P["aux_t_cool"]))
    else:
        aux = veh["auxiliary_power_w"]
    return Pb + aux


def ocv(veh, soc):
    vn = veh["battery_nominal_voltage_v"]
    return vn * (0.88 + 0.22 * soc / 100.0 + 0.03 * np.tanh((soc - 10) / 5))


def sim_trip(rng, veh, trip_no, start, effects, fleet_cfg):
    duty = veh["duty"]
    vid = veh["vehicle_id"]
    dur = rng.uniform(11, 39) * 60
    winter = "wheel_slip" in effects
    cond = "dry"
    if winter:
        cond = rng.choice(["dry", "wet", "snow", "ice"], p=[0.2, 0.25, 0.35, 0.2])
    else:
        cond = rng.choice(["dry", "wet"], p=[0.8, 0.2])
    v = make_profile(rng, veh, dur, cond)
    n = len(v)
    t = np.arange(n) * DT
    a = np.gradient(v, DT)
    dist = np.cumsum(v) * DT
    # elevation: sum of sinusoids in distance
    gmax = 0.035 if duty == "truck" else 0.05
    base_alt = fleet_cfg["base_alt"][vid] + rng.uniform(-50, 50)
    if "air_density" in effects:
        base_alt = rng.uniform(100, 1900 if duty == "truck" else 1300)
    alt = np.full(n, base_alt)
    for L, fr in ((4000, 0.5), (1500, 0.3), (600, 0.2)):
        A = gmax * fr * L / (2 * np.pi) * rng.uniform(0.4, 1.0)
        alt = alt + A * np.sin(2 * np.pi * dist / L + rng.uniform(0, 6.28))
    grade = np.gradient(alt, np.maximum(dist, 1e-9)) if False else None
    dd = np.gradient(dist)
    grade = np.where(dd > 1e-3, np.gradient(alt) / np.maximum(dd, 1e-3), 0.0)
    grade = np.clip(grade, -0.09, 0.09)
    # heading: taxi/city/van turn at random, truck gentle
    heading0 = rng.uniform(0, 360)
    if duty == "truck":
        hd = heading0 + 25 * np.sin(dist / 9000.0 + rng.uniform(0, 6)) + 0.0
    else:
        turns = np.zeros(n)
        seg = 0.0
        h = heading0
        nxt = rng.uniform(300, 1500)
        for k in range(n):
            if dist[k] > nxt:
                h += rng.choice([-90, 90, -45, 45, 0, 0]) * (1 if rng.random() < 0.5 else 1)
                h = heading0 + np.clip(h - heading0, -100, 100)  # dominant direction for the trip
                nxt = dist[k] + rng.uniform(300, 1500)
            turns[k] = h
        hd = turns
    hr = np.radians(hd)
    lat0, lon0 = fleet_cfg["origin"][vid]
    dn = np.cumsum(v * np.cos(hr)) * DT; de = np.cumsum(v * np.sin(hr)) * DT
    lat = lat0 + dn / 111_132.0
    lon = lon0 + de / (111_320.0 * math.cos(math.radians(lat0)))
    # weather
    t_hours = (start.hour + start.minute / 60.0) + t / 3600.0
    day_mean = fleet_cfg["day_temp"](rng)
    T = temp_true(rng, day_mean, t_hours)
    p_sea = 101325.0 * (1 + rng.normal(0, 0.012))
    p_pa = p_sea * np.exp(-alt / 8434.0)
    # wind: from direction wdir (deg), speed W; headwind = W cos(heading - wdir)
    W = rng.uniform(3.0, 8.5); wdir = rng.uniform(0, 360)
    headwind = W * np.cos(np.radians(hd - wdir))
    payload = rng.uniform(*veh["payload"])
    surf = surfaces_for(rng, duty, dist)
    cond_arr = np.full(n, cond)
    soc0 = rng.uniform(45, 99)
    if "regen_soc_limit" in effects and rng.random() < 0.6:
        soc0 = rng.uniform(93.5, 100.0)
    if rng.random() < 0.15:
        soc0 = 100.0
    cap_j = veh["battery_capacity_kwh"] * 3.6e6
    # two passes: SOC depends on power (effects with soc)
    soc = np.full(n, soc0)
    for _ in range(2):
        Pb = batt_power(veh, v, a, grade, T, p_pa, soc, surf, cond_arr, payload, headwind, effects)
        soc = soc0 - np.cumsum(Pb) * DT / cap_j * 100.0
    Pbase = batt_power(veh, v, a, grade, T, p_pa, soc, surf, cond_arr, payload, headwind, set())
    e_true = Pb.sum() * DT / 3.6e6; e_base = Pbase.sum() * DT / 3.6e6
    # ---------- logger sampling ----------
    per = 1.0 / veh["hz"]
    ts = np.arange(0, t[-1] - 1, per)
    ts = ts + rng.uniform(-veh["jitter"], veh["jitter"], len(ts)) * per
    ts = np.clip(np.sort(ts), 0, t[-1])
    keep = np.ones(len(ts), bool)
    if duty in ("truck", "van"):  # logger buffer drops: gaps of 4-15 s
        for _ in range(rng.integers(1, 4)):
            g0 = rng.integers(50, len(ts) - 50); keep[g0:g0 + rng.integers(4, 15)] = False
    ts = ts[keep]
    def at(x):
        return np.interp(ts, t, x)
    def at_nn(x):
        return x[np.clip(np.round(ts / DT).astype(int), 0, n - 1)]
    m = len(ts)
    spd = at(v) * 3.6
    spd = np.where(spd > 0.3, spd + rng.normal(0, 0.35, m), 0.0)
    spd = np.maximum(spd, 0)
    spd = np.round(spd / 0.00390625) * 0.00390625 if duty == "truck" else np.round(spd, 2)
    altt = at(alt)
    if veh["alt"] == "baro":
        drift = rng.uniform(-6, 6) * ts / ts[-1] + np.cumsum(rng.normal(0, 0.02, m))
        alt_log = np.round((altt + drift + rng.normal(0, 0.15, m)) / 0.5) * 0.5
    else:
        alt_log = np.round(altt + rng.normal(0, 2.5, m), 1)
    la = at(lat) + rng.normal(0, 2.5e-5, m); lo = at(lon) + rng.normal(0, 3.5e-5, m)
    Pm = at(Pb)
    socm = at(soc)
    V = ocv(veh, socm) + rng.normal(0, 0.25, m)
    I = Pm / V + veh["i_offset"] + rng.normal(0, 0.4, m)
    soc_log = np.round(np.clip(socm, 0, 100) / veh["soc_q"]) * veh["soc_q"]
    # hourly weather-station temperature (stair-stepped, 0.1 C)
    hour_idx = np.floor(start.hour + start.minute / 60 + ts / 3600.0)
    Tlog = np.round(day_mean + 5.0 * np.sin(2 * np.pi * (hour_idx + 0.5 - 9.0) / 24.0), 1)
    Fw = Pm / np.maximum(at(v), 0.5)
    thr = np.clip(np.where(Pm > veh["auxiliary_power_w"] * 1.5, 100 * (Pm - veh["auxiliary_power_w"]) / veh["p_rated"] * 2.5, 0), 0, 100)
    acc_s = at(a)
    brk = np.clip(np.where((acc_s < -0.3), -acc_s * 25, 0), 0, 100)
    rpm = at(v) / veh["wheel_radius_m"] * veh["gear_ratio"] * 60 / (2 * np.pi)
    # torque ~ wheel force * r / gear (from drive power)
    tq = np.where(at(v) > 0.3, (Pm - veh["auxiliary_power_w"]) * veh["drivetrain_efficiency"] / np.maximum(at(v), 0.3) * veh["wheel_radius_m"] / veh["gear_ratio"], 0)
    stamps = start + pd.to_timedelta(ts, unit="s")
    df = pd.DataFrame(dict(
        vehicle_id=vid, trip_id=f"{vid}-T{trip_no:02d}", _t=stamps,
        speed_kmh=spd, latitude_deg=np.round(la, 6), longitude_deg=np.round(lo, 6),
        altitude_m=alt_log, battery_voltage_v=np.round(V, 2), battery_current_a=np.round(I, 2),
        soc_pct=np.round(soc_log, 2), ambient_temp_c=Tlog,
        brake_pct=np.round(brk, 1),
        motor_speed_rpm=np.round(rpm, 0),
        road_surface=at_nn(surf), road_condition=cond,
        drive_mode=rng.choice(["eco", "comfort", "sport"]),
    ))
    if duty == "truck":
        df = df.drop(columns=["brake_pct"])
        # tunnel: GPS dropout 30-90 s
        k0 = rng.integers(100, max(101, m - 200)); k1 = k0 + rng.integers(30, 90)
        df.loc[k0:k1, ["latitude_deg", "longitude_deg"]] = np.nan
    no_pack = trip_no in fleet_cfg["nopack"][vid]
    if no_pack:
        df["battery_voltage_v"] = np.nan; df["battery_current_a"] = np.nan
    # a few contract-listed defects
    defects = []
    if trip_no == 3:  # duplicated row
        k = m // 3; df = pd.concat([df.iloc[:k + 1], df.iloc[k:k + 1], df.iloc[k + 1:]], ignore_index=True)
        defects.append("duplicate_row")
    if trip_no == 5:  # out-of-order pair
        k = m // 2; idx = list(range(len(df))); idx[k], idx[k + 1] = idx[k + 1], idx[k]
        df = df.iloc[idx].reset_index(drop=True); defects.append("swapped_rows")
    if trip_no == 6 and veh["alt"] == "gps":  # altitude spike
        k = m // 4; df.loc[k, "altitude_m"] += 120.0; defects.append("altitude_spike")
    if trip_no == 7:  # impossible speed jump
        k = (2 * m) // 3
        if df.loc[k, "speed_kmh"] > 5:
            df.loc[k, "speed_kmh"] = 240.0; defects.append("speed_spike")
    info = dict(trip=f"{vid}/{vid}-T{trip_no:02d}", start=str(start), duration_min=round(dur / 60, 1),
                n_rows=len(df), no_pack=bool(no_pack), energy_true_kwh=round(e_true, 4),
                energy_baseline_physics_kwh=round(e_base, 4),
                effect_share_pct=round(100 * (e_true - e_base) / abs(e_base), 2),
                payload_kg=round(payload, 1) if "payload_mass" in effects else 0.0,
                mean_headwind_ms=round(float(np.average(headwind, weights=v + 1e-6)), 2) if "wind" in effects else 0.0,
                wind_speed_ms=round(W, 2), wind_from_deg=round(wdir, 1),
                mean_temp_c=round(float(T.mean()), 1), road_condition=cond, soc_start=round(soc0, 1),
                defects=defects)
    return df, info


def fmt_ts(stamps, off):
    if off == "Z":
        return stamps.dt.strftime("%Y-%m-%dT%H:%M:%S.%f").str[:-3] + "Z"
    loc = stamps + pd.Timedelta(hours=1)
    return loc.dt.strftime("%Y-%m-%dT%H:%M:%S.%f").str[:-3] + "+01:00"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out"); ap.add_argument("key")
    ap.add_argument("--effects", default="")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--trips", type=int, default=10)
    args = ap.parse_args()
    effects = set(e for e in args.effects.split(",") if e)
    rng = np.random.default_rng(args.seed)
    os.makedirs(args.out, exist_ok=True)
    cold = "air_density" in effects or "rolling_temperature" in effects or "auxiliary_load" in effects
    fleet_cfg = dict(
        base_alt={"TX-07": 170.0, "CITY-2": 240.0, "VAN-31": 420.0,
                  "TRK-90": 1400.0 if "air_density" in effects else 300.0},
        origin={"TX-07": (45.7578, 4.8320), "CITY-2": (45.1885, 5.7245), "VAN-31": (46.2044, 6.1432),
                "TRK-90": (45.5646, 5.9178)},
        day_temp=(lambda r: r.uniform(-14, 34)) if cold else (lambda r: r.uniform(-6, 26)),
        nopack={v["vehicle_id"]: set(rng.choice(np.arange(1, args.trips + 1), 2, replace=False).tolist()) for v in VEH},
    )
    if "air_density" in effects:  # a truck that works high passes and lowlands
        pass
    infos = []
    per_file = {}
    for veh in VEH:
        vid = veh["vehicle_id"]
        day = pd.Timestamp("2026-01-12T00:00:00", tz="UTC") + pd.Timedelta(days=int(rng.integers(0, 5)))
        for k in range(1, args.trips + 1):
            if veh["duty"] == "taxi":
                # night shift: trips 22:30..01:30, some spanning midnight
                st = day + pd.Timedelta(hours=float(rng.choice([23.4, 23.6, 23.75, 0.3, 22.9]))) 
            else:
                st = day + pd.Timedelta(hours=float(rng.uniform(6, 17)))
            df, info = sim_trip(rng, veh, k, st, effects, fleet_cfg)
            day = day + pd.Timedelta(days=int(rng.integers(1, 4)))
            infos.append(info)
            df["timestamp"] = fmt_ts(df.pop("_t"), veh["ts"])
            cols = ["vehicle_id", "trip_id", "timestamp"] + [c for c in df.columns if c not in ("vehicle_id", "trip_id", "timestamp")]
            df = df[cols]
            d0 = st.strftime("%Y%m%d")
            if veh["fmt"] == "csvgz_trip":
                df.to_csv(os.path.join(args.out, f"{vid}_{df.trip_id[0]}.csv.gz"), index=False, compression="gzip")
            else:
                # one file per vehicle and 2-day block: several trips per file
                blk = f"{vid}_{(st - pd.Timestamp('2026-01-01', tz='UTC')).days // 6:02d}"
                per_file.setdefault((veh["fmt"], blk), []).append(df)
    for (fmt, blk), dfs in per_file.items():
        df = pd.concat(dfs, ignore_index=True)
        sub = os.path.join(args.out, "logs", blk.split("_")[0])
        os.makedirs(sub, exist_ok=True)
        if fmt == "csv_day":
            df.to_csv(os.path.join(sub, f"{blk}.csv"), index=False)
        else:
            df.to_parquet(os.path.join(sub, f"{blk}.parquet"), index=False)
    vt = pd.DataFrame([{c: v[c] for c in TABLE_COLS} for v in VEH])
    vt.to_csv(os.path.join(args.out, "vehicles.csv"), index=False)
    shares = [i["effect_share_pct"] for i in infos]
    key = dict(effects=sorted(effects), seed=args.seed,
               parameters={e: param_for(e) for e in effects},
               fleet_effect_share_pct=dict(mean=round(float(np.mean(shares)), 2),
                                           mean_abs=round(float(np.mean(np.abs(shares))), 2),
                                           min=min(shares), max=max(shares)),
               trips=infos)
    with open(args.key, "w") as f:
        json.dump(key, f, indent=1, default=str)
    print(args.out, sorted(effects), key["fleet_effect_share_pct"], "trips", len(infos))


def param_for(e):
    if e == "auxiliary_load":
        return {v: dict(aux_power_w_at_0c=vv["auxiliary_power_w"] + AUX_SCALE[v] * P["aux_heat_w_per_k"] * P["aux_t_heat"],
                        aux_power_w_at_20c=vv["auxiliary_power_w"],
                        heat_w_per_k_below_16c=AUX_SCALE[v] * P["aux_heat_w_per_k"],
                        cool_w_per_k_above_24c=AUX_SCALE[v] * P["aux_cool_w_per_k"])
                for v, vv in ((x["vehicle_id"], x) for x in VEH)}
    if e == "regen_low_speed_cutoff":
        return dict(cutoff_speed_kmh=P["regen_cutoff_kmh"])
    if e == "regen_power_limit":
        return dict(max_regen_power_kw_by_vehicle=P["regen_cap_kw"])
    if e == "regen_soc_limit":
        return dict(soc_threshold_pct="linear taper: full regen <=90 %, none >=94 % (midpoint 92)")
    if e == "rolling_temperature":
        return {x["vehicle_id"]: dict(cr_at_0c=round(x["rolling_resistance_coefficient"] * (1 + 20 * P["cr_temp_slope"]), 5),
                                      cr_at_20c=x["rolling_resistance_coefficient"]) for x in VEH}
    if e == "rotational_inertia":
        return dict(mass_factor_by_vehicle=P["rot_factor"])
    if e == "powertrain_loss":
        return dict(idle_w_full_force2_w_per100kmh_w=P["ptl"], full_force="m*3 m/s2")
    if e == "rolling_speed":
        return dict(form="Cr*(1+v_kmh/160)")
    if e == "rolling_surface":
        return dict(factors=SURF_F)
    if e == "air_density":
        return dict(form="rho=p/(287.05 T), p from altitude (truck based ~1400 m), T -19..39 C")
    if e == "wind":
        return dict(form="per-trip wind 3-8.5 m/s random direction; see trips[].mean_headwind_ms")
    if e == "payload_mass":
        return dict(form="per trip, see trips[].payload_kg")
    if e == "wheel_slip":
        return dict(slip="s=0.06u/(1-0.8u), u=F/(mu m g 0.55), mu dry .9 wet .6 snow .3 ice .12")
    return {}


if __name__ == "__main__":
    main()
