#!/usr/bin/env python3
"""Independent EV fleet generator for testing evpipe diagnose (the fifth outside generator).

Written by a separate session from ``../shared/spec/*.md`` alone, without reading
``pipeline/``, and kept as it was written (only renamed and linted) so that the
diagnosis is also tested on a simulator whose vehicles (a city car, an SUV, a van
and an 8.6 t midibus), routes, drivers, defects and effect parameterisations are
not ours: per-vehicle heaters, losses and regen caps, a heater warm-up boost, 10 Hz
physics logged at 1, 2 or 10 Hz. It imports nothing from ``pipeline``.

Usage: ``python independent_fleet.py FLEET_DIR KEY_DIR --seed N [--effects a,b]
[--rate-hz R] [--alt-noise M] ...``. Writes FLEET_DIR (vehicles.csv + trip files,
the input contract) and KEY_DIR/key.json (answer key, never inside the fleet folder).

Physics steps at 10 Hz; the logger records every k-th state (1, 2 or 10 Hz).
Baseline (physics_catalogue.md):
    F = m g Cr cos(a) + 0.5 rho0 CdA v^2 + m g sin(a) + m a,  P_wheel = F v
    P_batt = P_wheel/eta_d (>=0) | P_wheel*eta_r (<0) ; + P_aux
Concealed effects are added on top, never logged in any column.
"""

import argparse
import gzip
import json
import math
import os
import shutil

import numpy as np
import pandas as pd

G = 9.81
RHO0 = 1.20
R_DRY = 287.05
DT = 0.1  # physics step, s

KINDS = {
    # name: curb kg, A m2, Cd, Cr, eta_d, eta_r, aux W, kWh, Vnom, a_max, P_max kW, wheel r, gear, vmax km/h
    "city": dict(
        model="City car EV",
        m=1150,
        A=2.05,
        Cd=0.31,
        Cr=0.0095,
        ed=0.88,
        er=0.68,
        aux=250,
        kwh=36,
        vnom=330,
        amax=2.2,
        pmax=70,
        r=0.29,
        gear=9.0,
        vmax=135,
        rot=0.065,
        pl=300,
        idle=220,
        kv=18,
        kc=120,
        cap=22,
    ),
    "suv": dict(
        model="Large SUV EV",
        m=2400,
        A=2.78,
        Cd=0.30,
        Cr=0.0105,
        ed=0.87,
        er=0.64,
        aux=420,
        kwh=95,
        vnom=400,
        amax=2.6,
        pmax=220,
        r=0.37,
        gear=9.3,
        vmax=160,
        rot=0.05,
        pl=450,
        idle=380,
        kv=30,
        kc=45,
        cap=45,
    ),
    "van": dict(
        model="Delivery van EV",
        m=3000,
        A=3.95,
        Cd=0.38,
        Cr=0.0115,
        ed=0.85,
        er=0.60,
        aux=520,
        kwh=75,
        vnom=360,
        amax=1.5,
        pmax=120,
        r=0.35,
        gear=10.5,
        vmax=115,
        rot=0.07,
        pl=900,
        idle=420,
        kv=34,
        kc=40,
        cap=35,
    ),
    "bus": dict(
        model="Midibus EV",
        m=8600,
        A=6.6,
        Cd=0.62,
        Cr=0.0078,
        ed=0.86,
        er=0.66,
        aux=1500,
        kwh=250,
        vnom=620,
        amax=1.1,
        pmax=200,
        r=0.45,
        gear=11.0,
        vmax=85,
        rot=0.04,
        pl=2400,
        idle=900,
        kv=60,
        kc=8,
        cap=80,
    ),
}

SURF_URBAN = ["city_smooth"] * 9 + ["cobblestone"]
SURF_RURAL = ["rural_smooth"] * 3 + ["rural_coarse"]


def fr_eq8(T):
    return 8.53e-7 * T * T - 1.50e-4 * T + 0.0135


# ----------------------------------------------------------------------------------
# route + driver
# ----------------------------------------------------------------------------------
def make_route(rng, trip_type, kind, total_m=80000.0):
    """Segments: list of dict(start, end, type, limit_kmh, surface); stops: sorted list of
    dict(x, kind('light','stop','bus'), p_red)."""
    segs, stops = [], []
    x = 0.0
    if trip_type == "urban":
        pattern = ["urban"]
    elif trip_type == "suburban":
        pattern = ["urban", "rural", "urban", "rural"]
    elif trip_type == "motorway":
        pattern = ["urban", "rural", "motorway", "rural", "urban"]
    elif trip_type == "bus":
        pattern = ["urban"]
    else:  # rural
        pattern = ["rural", "urban", "rural"]
    i = 0
    while x < total_m:
        t = pattern[i % len(pattern)]
        i += 1
        if t == "urban":
            L = rng.uniform(1500, 5000)
            # sub-blocks with 30/50 limits and congestion
            xs = x
            while xs < x + L:
                bl = rng.uniform(300, 1200)
                lim = rng.choice([30, 50, 50, 50, 40])
                if rng.random() < 0.12:
                    lim = rng.choice([15, 20, 25])  # congestion crawl
                segs.append(
                    dict(
                        start=xs,
                        end=xs + bl,
                        type="urban",
                        limit=float(lim),
                        surface=str(rng.choice(SURF_URBAN)),
                    )
                )
                xs += bl
            pos = x + rng.uniform(100, 400)
            while pos < x + L:
                if trip_type == "bus" and rng.random() < 0.6:
                    stops.append(dict(x=pos, kind="bus", p=0.9))
                else:
                    stops.append(dict(x=pos, kind="light", p=0.45))
                pos += rng.uniform(220, 650)
            x += L
        elif t == "rural":
            L = rng.uniform(3000, 12000)
            xs = x
            while xs < x + L:
                bl = rng.uniform(800, 3000)
                lim = float(rng.choice([70, 80, 90, 100]))
                segs.append(
                    dict(
                        start=xs,
                        end=xs + bl,
                        type="rural",
                        limit=lim,
                        surface=str(rng.choice(SURF_RURAL)),
                    )
                )
                xs += bl
            pos = x + rng.uniform(1500, 4000)
            while pos < x + L:
                stops.append(dict(x=pos, kind="stop", p=0.5))
                pos += rng.uniform(2000, 6000)
            x += L
        else:
            L = rng.uniform(8000, 25000)
            xs = x
            while xs < x + L:
                bl = rng.uniform(2000, 6000)
                lim = float(rng.choice([100, 120, 130, 130]))
                segs.append(
                    dict(start=xs, end=xs + bl, type="motorway", limit=lim, surface="highway")
                )
                xs += bl
            x += L
    vmax = KINDS[kind]["vmax"]
    for s in segs:
        s["limit"] = min(s["limit"], vmax)
    return segs, stops


def drive(rng, segs, stops, kp, duration_s, style):
    """Return arrays t, x, v, a (10 Hz) and index of segment per step."""
    amax0 = kp["amax"] * style["acc"]
    dcomf = {"calm": 1.2, "normal": 1.7, "aggr": 2.4}[style["name"]]
    if kp["m"] > 5000:
        dcomf = min(dcomf, 1.2)
    pmax = kp["pmax"] * 1000.0
    m = kp["m"]
    n_max = int(duration_s / DT) + 6000
    t_arr = np.zeros(n_max)
    x_arr = np.zeros(n_max)
    v_arr = np.zeros(n_max)
    a_arr = np.zeros(n_max)
    seg_idx = np.zeros(n_max, dtype=np.int32)
    x, v, a = 0.0, 0.0, 0.0
    si, sti = 0, 0
    ou = 0.0
    dwell = rng.uniform(5, 20)  # initial standing
    stop_state = {}  # index -> decided red?/dwell
    ending = False
    end_x = None
    n = 0
    factor = style["speed"]
    while n < n_max - 1:
        tnow = n * DT
        while si < len(segs) - 1 and x >= segs[si]["end"]:
            si += 1
        seg = segs[si]
        if not ending and tnow >= duration_s and v > 0.5:
            ending = True
            end_x = x + v * v / (2 * dcomf) + 15.0
        if dwell > 0:
            dwell -= DT
            v = 0.0
            a = 0.0
        else:
            ou += (-ou / 25.0) * DT + 0.9 * math.sqrt(DT) * rng.standard_normal() * math.sqrt(
                2 / 25.0
            )
            vc = (seg["limit"] * factor + 3.0 * ou) / 3.6
            vc = max(vc, 2.0)
            vt = vc
            # next lower limits ahead (look 2 segments)
            for j in (si + 1, si + 2):
                if j < len(segs):
                    vl = segs[j]["limit"] * factor / 3.6
                    d = segs[j]["start"] - x
                    if vl < vt and d > 0:
                        vt = min(vt, math.sqrt(vl * vl + 2 * dcomf * 0.8 * d))
            # next stop
            while (
                sti < len(stops)
                and stops[sti]["x"] < x - 1.0
                and not (sti in stop_state and stop_state[sti][0])
            ):
                sti += 1
            target_stop = None
            if sti < len(stops):
                st = stops[sti]
                d = st["x"] - x
                if d < 120 and sti not in stop_state:
                    red = rng.random() < st["p"]
                    dw = {
                        "light": rng.uniform(5, 45),
                        "stop": rng.uniform(1, 8),
                        "bus": rng.uniform(12, 40),
                    }[st["kind"]]
                    stop_state[sti] = (red, dw)
                if sti in stop_state and stop_state[sti][0]:
                    target_stop = st["x"]
            if ending:
                target_stop = end_x if target_stop is None else min(target_stop, end_x)
            tau_j = 0.7
            arrived = False
            if target_stop is not None:
                d = target_stop - x - 1.0
                vt = min(vt, math.sqrt(max(0.0, 2 * dcomf * max(0.0, d))))
                if d <= 0.3 or (v < 0.4 and d < 3.0):
                    arrived = True
            amax = min(amax0, pmax / (m * max(v, 1.0)))
            acmd = (vt - v) / 2.2
            acmd = min(max(acmd, -3.5), amax)
            if target_stop is not None and not arrived and d > 0.3:
                a_need = v * v / (2 * d)
                if a_need > 0.5 * dcomf:
                    acmd = min(acmd, -a_need * 1.15)
                    tau_j = 0.35
            if arrived:
                v, a = 0.0, 0.0
                if ending and target_stop == end_x:
                    n += 1
                    t_arr[n], x_arr[n], v_arr[n], a_arr[n], seg_idx[n] = n * DT, x, 0.0, 0.0, si
                    break
                if sti < len(stops) and sti in stop_state:
                    dwell = stop_state[sti][1]
                    stop_state[sti] = (False, 0)
                    sti += 1
                n += 1
                t_arr[n], x_arr[n], v_arr[n], a_arr[n], seg_idx[n] = n * DT, x, 0.0, 0.0, si
                continue
            a += (acmd - a) * DT / tau_j
            v = v + a * DT
            if v < 0:
                v, a = 0.0, 0.0
            x += v * DT
        n += 1
        t_arr[n], x_arr[n], v_arr[n], a_arr[n], seg_idx[n] = n * DT, x, v, a, si
    # a trailing few seconds at standstill
    n_end = min(n + int(rng.uniform(3, 12) / DT), n_max - 1)
    for k in range(n + 1, n_end + 1):
        t_arr[k], x_arr[k], v_arr[k], a_arr[k], seg_idx[k] = k * DT, x, 0.0, 0.0, si
    n = n_end
    sl = slice(0, n + 1)
    v = v_arr[sl]
    # true acceleration consistent with v
    a_true = np.gradient(v, DT)
    return t_arr[sl], x_arr[sl], v, a_true, seg_idx[sl]


def altitude_profile(rng, length_m, hilly):
    s = np.arange(0.0, length_m + 2.0, 1.0)
    base = rng.uniform(120, 520)
    alt = np.full_like(s, base)
    for _ in range(5):
        L = rng.uniform(500, 7000)
        gmax = rng.uniform(0.005, 0.025) * hilly
        A = gmax * L / (2 * math.pi)
        alt += A * np.sin(2 * math.pi * s / L + rng.uniform(0, 2 * math.pi))
    # discrete hills (smooth ramps)
    pos = rng.uniform(500, 3000)
    while pos < length_m:
        h = rng.uniform(-60, 60) * hilly
        w = rng.uniform(800, 2500)
        alt += h * 0.5 * (1 + np.tanh((s - pos) / (w / 4)))
        pos += rng.uniform(2000, 8000)
    grade = np.gradient(alt, 1.0)
    grade = np.clip(grade, -0.10, 0.10)
    alt = base + np.concatenate([[0.0], np.cumsum(0.5 * (grade[1:] + grade[:-1]))])
    return s, alt, grade


def heading_profile(rng, segs, length_m):
    s = np.arange(0.0, length_m + 2.0, 1.0)
    curv = np.zeros_like(s)
    h0 = rng.uniform(0, 2 * math.pi)
    for seg in segs:
        i0, i1 = int(seg["start"]), min(int(seg["end"]), len(s) - 1)
        if i1 <= i0:
            continue
        if seg["type"] == "urban":
            # straight with a 90 degree turn at the block end
            if rng.random() < 0.5 and i1 - 20 > i0:
                curv[i1 - 20 : i1] += rng.choice([-1, 1]) * (math.pi / 2) / 20
        elif seg["type"] == "rural":
            k = rng.normal(0, 1.0 / 600.0)
            curv[i0:i1] += k * np.sin(np.linspace(0, rng.uniform(1, 4) * math.pi, i1 - i0))
        else:
            curv[i0:i1] += rng.normal(0, 1.0 / 4000.0)
    hd = h0 + np.cumsum(curv)
    east = np.cumsum(np.sin(hd))
    north = np.cumsum(np.cos(hd))
    return s, hd, east, north


def voc_cell(soc01):
    s = np.clip(soc01, 0, 1)
    return 3.30 + 0.90 * s - 0.50 * s**2 + 0.45 * s**3


# ----------------------------------------------------------------------------------
# power
# ----------------------------------------------------------------------------------
def battery_power(veh, trip, v, a, grade, hd, alt_true, T_amb, soc_trace, eff, surf_arr):
    """True battery terminal power (W), plus components. soc_trace: SOC % at each step (for
    SOC-dependent effects)."""
    m_table = veh["m"]
    m = m_table + (trip["payload_kg"] if "payload_mass" in eff else 0.0)
    m_acc = m * (
        eff["rotational_inertia"]["factor_by_vehicle"][veh["id"]]
        if "rotational_inertia" in eff
        else 1.0
    )
    alpha = np.arctan(grade)
    Cr = veh["Cr"] * np.ones_like(v)
    if "rolling_temperature" in eff:
        k = eff["rolling_temperature"]["shape_exponent"]
        Cr = Cr * (fr_eq8(T_amb) / fr_eq8(20.0)) ** k
    if "rolling_speed" in eff:
        Cr = Cr * (1.0 + eff["rolling_speed"]["coef_per_kmh"] * v * 3.6)
    if "rolling_surface" in eff:
        fac = {
            "highway": 1.0,
            "city_smooth": 1.05,
            "rural_smooth": 1.15,
            "rural_coarse": 1.35,
            "cobblestone": 1.40,
        }
        Cr = Cr * np.array([fac[x] for x in surf_arr])
    rho = RHO0 * np.ones_like(v)
    if "air_density" in eff:
        p = trip["pressure_sl_pa"] * (1 - 2.25577e-5 * alt_true) ** 5.25588
        rho = p / (R_DRY * (T_amb + 273.15))
    v_air = v.copy()
    if "wind" in eff:
        # wind blowing FROM direction wd; headwind component = W cos(heading - wd)
        v_air = v + trip["wind_ms"] * np.cos(hd - trip["wind_from_rad"])
    CdA = veh["Cd"] * veh["A"]
    F = (
        m * G * Cr * np.cos(alpha)
        + 0.5 * rho * CdA * v_air * np.abs(v_air)
        + m * G * np.sin(alpha)
        + m_acc * a
    )
    Pw = F * v
    P = np.where(Pw >= 0, Pw / veh["ed"], Pw * veh["er"])
    regen = Pw < 0
    gate = np.ones_like(v)
    if "regen_low_speed_cutoff" in eff:
        gate = np.where(regen & (v * 3.6 < eff["regen_low_speed_cutoff"]["cutoff_kmh"]), 0.0, gate)
    if "regen_soc_limit" in eff:
        e = eff["regen_soc_limit"]
        gate = np.where(
            regen & (soc_trace > e["soc_threshold_pct"]), gate * (1 - e["share_lost"]), gate
        )
    P = np.where(regen, P * gate, P)
    if "regen_power_limit" in eff:
        cap = eff["regen_power_limit"]["cap_kw_by_vehicle"][veh["id"]] * 1000.0
        P = np.where(regen, np.maximum(P, -cap), P)
    if "powertrain_loss" in eff:
        e = eff["powertrain_loss"]["by_vehicle"][veh["id"]]
        moving = v > 0.1
        P = (
            P
            + e["idle_w"]
            + e["speed_w_per_mps"] * v
            + np.where(moving, e["copper_w_per_kn2"] * (F / 1000.0) ** 2, 0.0)
        )
    P = P + veh["aux"]
    if "auxiliary_load" in eff:
        e = eff["auxiliary_load"]["by_vehicle"][veh["id"]]
        hv = e["heat_w_per_k"] * max(0.0, e["heat_below_c"] - trip["T"]) + e["cool_w_per_k"] * max(
            0.0, trip["T"] - e["cool_above_c"]
        )
        hv *= trip["hvac_scale"]
        tt = np.arange(len(v)) * DT
        warm = (
            1.0 + e["warmup_boost"] * np.exp(-tt / 300.0) if trip["T"] < e["heat_below_c"] else 1.0
        )
        P = P + hv * warm
    # not-in-catalogue effects
    if "x_soc_low_thermal" in eff:
        e = eff["x_soc_low_thermal"]
        on = np.zeros(len(v), dtype=bool)
        state = soc_trace[0] < e["on_below_pct"]
        for i in range(len(v)):
            if state and soc_trace[i] > e["off_above_pct"]:
                state = False
            elif (not state) and soc_trace[i] < e["on_below_pct"]:
                state = True
            on[i] = state
        P = P + np.where(on, e["power_w"], 0.0)
    if "x_periodic_load" in eff:
        e = eff["x_periodic_load"]
        tt = np.arange(len(v)) * DT + trip["periodic_phase_s"]
        on = (tt % e["period_s"]) < e["on_s"]
        P = P + np.where(on, e["power_w"], 0.0)
    if "x_motor_thermal" in eff:
        e = eff["x_motor_thermal"]
        trac = np.maximum(Pw, 0.0)
        th = np.zeros(len(v))
        x = 0.0
        aa = DT / e["tau_s"]
        pref = e["p_ref_kw"] * 1000.0
        for i in range(len(v)):
            x += aa * (trac[i] / pref - x)
            th[i] = x
        th = np.minimum(th, 1.5)
        extra = np.where(
            Pw > 0,
            Pw / veh["ed"] * (e["max_eff_drop"] * th / 1.5) / (1 - e["max_eff_drop"] * th / 1.5),
            0.0,
        )
        P = P + extra
    return P


def run_battery(P, veh, soc0):
    ns = veh["ns"]
    R = veh["R_ohm"]
    q_as = veh["kwh"] * 1000.0 / veh["vnom"] * 3600.0
    soc = np.zeros(len(P))
    cur_a = np.zeros(len(P))
    V = np.zeros(len(P))
    s = soc0
    for i in range(len(P)):
        voc = ns * float(voc_cell(s / 100.0))
        # R grows a little at high current (001 eq. 21 flavour)
        Ri = R
        disc = voc * voc - 4 * Ri * P[i]
        cur = (voc - math.sqrt(max(disc, 0.0))) / (2 * Ri)
        cur_a[i] = cur
        V[i] = voc - cur * Ri
        soc[i] = s
        s -= cur * DT / q_as * 100.0
    return soc, V, cur_a


# ----------------------------------------------------------------------------------
# fleet
# ----------------------------------------------------------------------------------
def build_effects(rng, effects, vehicles):
    eff = {}
    for e in effects:
        if e == "auxiliary_load":
            by = {}
            for v in vehicles:
                scale = {"city": 1.0, "suv": 1.3, "van": 1.2, "bus": 3.2}[v["kind"]]
                by[v["id"]] = dict(
                    heat_w_per_k=round(float(rng.uniform(95, 140) * scale), 1),
                    heat_below_c=round(float(rng.uniform(15.5, 18.5)), 2),
                    cool_w_per_k=round(float(rng.uniform(70, 110) * scale), 1),
                    cool_above_c=round(float(rng.uniform(22.5, 25.0)), 2),
                    warmup_boost=0.25,
                )
            for v in vehicles:
                b = by[v["id"]]
                b["steady_w_at_0c"] = round(b["heat_w_per_k"] * max(0, b["heat_below_c"] - 0), 1)
                b["steady_w_at_20c"] = round(
                    b["heat_w_per_k"] * max(0, b["heat_below_c"] - 20)
                    + b["cool_w_per_k"] * max(0, 20 - b["cool_above_c"]) * 0,
                    1,
                )
                b["steady_w_at_30c"] = round(b["cool_w_per_k"] * max(0, 30 - b["cool_above_c"]), 1)
            eff[e] = dict(
                by_vehicle=by,
                note="per-trip multiplier hvac_scale ~ N(1, 0.10); heating +25% decaying with tau 300 s after trip start",
            )
        elif e == "regen_low_speed_cutoff":
            eff[e] = dict(cutoff_kmh=round(float(rng.uniform(9.0, 12.5)), 2))
        elif e == "regen_soc_limit":
            eff[e] = dict(
                soc_threshold_pct=round(float(rng.uniform(89.0, 93.0)), 2), share_lost=0.85
            )
        elif e == "regen_power_limit":
            eff[e] = dict(
                cap_kw_by_vehicle={
                    v["id"]: round(KINDS[v["kind"]]["cap"] * float(rng.uniform(0.9, 1.1)), 1)
                    for v in vehicles
                }
            )
        elif e == "rotational_inertia":
            eff[e] = dict(
                factor_by_vehicle={
                    v["id"]: round(1 + KINDS[v["kind"]]["rot"] * float(rng.uniform(0.85, 1.15)), 4)
                    for v in vehicles
                }
            )
        elif e == "rolling_speed":
            eff[e] = dict(coef_per_kmh=round(1.0 / float(rng.uniform(130, 170)), 6))
        elif e == "rolling_temperature":
            eff[e] = dict(shape_exponent=round(float(rng.uniform(0.9, 1.15)), 3))
        elif e == "air_density":
            eff[e] = dict(
                note="rho = p(z)/(R T) with per-trip sea-level pressure ~ N(101325, 1200) Pa"
            )
        elif e == "wind":
            eff[e] = dict(
                note="per-trip wind 0-8 m/s from random direction; headwind = W cos(heading - from)"
            )
        elif e == "payload_mass":
            eff[e] = dict(
                note="per-trip payload uniform 0..kind max (city 300, suv 450, van 900, bus 2400 kg)"
            )
        elif e == "powertrain_loss":
            by = {}
            for v in vehicles:
                k = KINDS[v["kind"]]
                by[v["id"]] = dict(
                    idle_w=round(k["idle"] * float(rng.uniform(0.8, 1.2)), 1),
                    speed_w_per_mps=round(k["kv"] * float(rng.uniform(0.8, 1.2)), 2),
                    copper_w_per_kn2=round(k["kc"] * float(rng.uniform(0.8, 1.2)), 2),
                )
            eff[e] = dict(by_vehicle=by)
        elif e == "x_soc_low_thermal":
            eff[e] = dict(
                power_w=2200.0,
                on_below_pct=35.0,
                off_above_pct=38.0,
                note="NOT IN CATALOGUE: battery conditioning load when SOC is low",
            )
        elif e == "x_periodic_load":
            eff[e] = dict(
                power_w=1500.0,
                period_s=420.0,
                on_s=180.0,
                note="NOT IN CATALOGUE: 1.5 kW switched 3 min on / 4 min off, random phase per trip",
            )
        elif e == "x_motor_thermal":
            eff[e] = dict(
                tau_s=900.0,
                p_ref_kw=15.0,
                max_eff_drop=0.07,
                note="NOT IN CATALOGUE: traction efficiency drops as motor heats with traction power",
            )
        else:
            raise SystemExit("unknown effect " + e)
    return eff


def fmt_ts(t0, secs):
    ts = t0 + pd.to_timedelta(np.round(secs * 1000).astype(np.int64), unit="ms")
    return ts.strftime("%Y-%m-%dT%H:%M:%S.%f").str[:-3] + "Z"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fleet_dir")
    ap.add_argument("key_dir")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--effects", default="")
    ap.add_argument("--rate-hz", type=float, default=1.0)
    ap.add_argument("--kinds", default="city,suv,van,bus")
    ap.add_argument("--trips", type=int, default=9)
    ap.add_argument("--nopack-per-vehicle", type=int, default=2)
    ap.add_argument("--table-error", default="", help="e.g. mass=-0.05,cda=0.08")
    ap.add_argument("--table-blank", action="store_true")
    ap.add_argument("--alt-noise", type=float, default=2.0, help="total GPS altitude noise sd, m")
    ap.add_argument("--hilly", type=float, default=1.0)
    ap.add_argument("--soc-start", default="30,95")
    ap.add_argument(
        "--dump-truth",
        action="store_true",
        help="write per-logged-sample truth to KEY_DIR/truth_samples",
    )
    ap.add_argument("--min-min", type=float, default=15)
    ap.add_argument("--max-min", type=float, default=40)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    effects = [e for e in args.effects.split(",") if e]
    if os.path.exists(args.fleet_dir):
        shutil.rmtree(args.fleet_dir)
    os.makedirs(args.fleet_dir)
    os.makedirs(args.key_dir, exist_ok=True)

    vehicles = []
    for i, kind in enumerate(args.kinds.split(",")):
        k = KINDS[kind]
        vid = f"{kind.upper()}-{i + 1:02d}"
        ns = int(round(k["vnom"] / 3.66))
        veh = dict(
            id=vid,
            kind=kind,
            model=k["model"],
            m=round(k["m"] * rng.uniform(0.96, 1.04), 1),
            A=round(k["A"] * rng.uniform(0.97, 1.03), 3),
            Cd=round(k["Cd"] * rng.uniform(0.95, 1.05), 4),
            Cr=round(k["Cr"] * rng.uniform(0.92, 1.08), 5),
            ed=round(k["ed"] + rng.uniform(-0.02, 0.02), 3),
            er=round(k["er"] + rng.uniform(-0.03, 0.03), 3),
            aux=round(k["aux"] * rng.uniform(0.85, 1.15), 0),
            kwh=k["kwh"],
            vnom=k["vnom"],
            ns=ns,
            R_ohm=round(ns * 0.0011 * (60.0 / k["kwh"]) ** 0.5 * rng.uniform(0.9, 1.1), 4),
            r=k["r"],
            gear=k["gear"],
        )
        vehicles.append(veh)
    eff = build_effects(rng, effects, vehicles)

    # vehicle table (possibly wrong or blank)
    errs = {}
    for part in [p for p in args.table_error.split(",") if p]:
        kk, vv = part.split("=")
        errs[kk] = float(vv)
    rows = []
    for vi, veh in enumerate(vehicles):
        row = dict(
            vehicle_id=veh["id"],
            model=veh["model"],
            curb_mass_kg=round(veh["m"] * (1 + errs.get("mass", 0)), 1),
            frontal_area_m2=veh["A"],
            drag_coefficient=round(veh["Cd"] * (1 + errs.get("cda", 0)), 4),
            rolling_resistance_coefficient=round(veh["Cr"] * (1 + errs.get("cr", 0)), 5),
            wheel_radius_m=veh["r"],
            gear_ratio=veh["gear"],
            battery_capacity_kwh=veh["kwh"],
            battery_nominal_voltage_v=veh["vnom"],
            drivetrain_efficiency=round(veh["ed"] + errs.get("ed", 0), 3),
            regen_efficiency=round(veh["er"] + errs.get("er", 0), 3),
            auxiliary_power_w=veh["aux"] + errs.get("aux", 0),
        )
        if args.table_blank:
            if vi == 1:
                row["rolling_resistance_coefficient"] = None
                row["drivetrain_efficiency"] = None
                row["regen_efficiency"] = None
            elif vi == 2:
                row["drag_coefficient"] = None
                row["frontal_area_m2"] = None
                row["auxiliary_power_w"] = None
            elif vi == 3:
                row = None  # vehicle missing from the table
        if row is not None:
            rows.append(row)
    pd.DataFrame(rows).to_csv(os.path.join(args.fleet_dir, "vehicles.csv"), index=False)

    step = max(1, int(round(1.0 / (args.rate_hz * DT))))
    key_trips = {}
    soc_lo, soc_hi = [float(x) for x in args.soc_start.split(",")]
    for vi, veh in enumerate(vehicles):
        vdir = os.path.join(args.fleet_dir, veh["id"])
        os.makedirs(vdir)
        n = args.trips
        temps = rng.permutation(np.linspace(-10, 35, n) + rng.uniform(-2.5, 2.5, n))
        nopack = set(rng.choice(n, size=args.nopack_per_vehicle, replace=False).tolist())
        pending_pair = None
        for ti in range(n):
            tid = f"T{ti + 1:03d}"
            T = float(np.clip(temps[ti], -12, 37))
            # date consistent with temperature: cold -> winter
            doy = (
                int(np.clip(20 + 182 * (T + 10) / 45 + rng.uniform(-15, 15), 1, 200))
                if rng.random() < 0.5
                else int(np.clip(385 - 182 * (T + 10) / 45 + rng.uniform(-15, 15), 200, 364))
            )
            t0 = (
                pd.Timestamp("2026-01-01", tz="UTC")
                + pd.Timedelta(days=doy - 1)
                + pd.Timedelta(seconds=int(rng.uniform(6, 20) * 3600))
            )
            if veh["kind"] == "bus":
                ttype = "bus"
            elif veh["kind"] == "van":
                ttype = str(rng.choice(["urban", "suburban", "suburban", "motorway"]))
            else:
                ttype = str(rng.choice(["urban", "suburban", "motorway", "rural"]))
            style = dict(name=str(rng.choice(["calm", "normal", "aggr"])))
            style["acc"] = {"calm": 0.55, "normal": 0.8, "aggr": 1.1}[style["name"]]
            style["speed"] = {"calm": 0.95, "normal": 1.0, "aggr": 1.07}[
                style["name"]
            ] * rng.uniform(0.97, 1.03)
            dur = rng.uniform(args.min_min, args.max_min) * 60
            segs, stops = make_route(rng, ttype, veh["kind"])
            t, x, v, a, sidx = drive(
                rng, segs, stops, KINDS[veh["kind"]] | dict(m=veh["m"]), dur, style
            )
            length = float(x[-1]) + 5
            s_grid, alt_g, grade_g = altitude_profile(rng, length, args.hilly)
            _, hd_g, east_g, north_g = heading_profile(rng, segs, length)
            alt = np.interp(x, s_grid, alt_g)
            grade = np.interp(x, s_grid, grade_g)
            hd = np.interp(x, s_grid, hd_g)
            east = np.interp(x, s_grid, east_g)
            north = np.interp(x, s_grid, north_g)
            surf = np.array([segs[i]["surface"] for i in sidx])
            T_arr = T + 0.8 * np.sin(np.linspace(0, rng.uniform(0.5, 2) * math.pi, len(t)))
            trip = dict(
                T=T,
                payload_kg=float(rng.uniform(0, KINDS[veh["kind"]]["pl"])),
                pressure_sl_pa=float(rng.normal(101325, 1200)),
                wind_ms=float(rng.uniform(0, 8)),
                wind_from_rad=float(rng.uniform(0, 2 * math.pi)),
                hvac_scale=float(np.clip(rng.normal(1, 0.10), 0.7, 1.3)),
                periodic_phase_s=float(rng.uniform(0, 420)),
            )
            soc0 = float(rng.uniform(soc_lo, soc_hi))
            # pass 1 without SOC gating, pass 2 with the SOC trace of pass 1
            soc_tr = np.full(len(t), soc0)
            for _ in range(3):
                P = battery_power(veh, trip, v, a, grade, hd, alt, T_arr, soc_tr, eff, surf)
                soc_tr, V, cur_a = run_battery(P, veh, soc0)
            # baseline on true signals (what a perfect baseline would give)
            Pb = battery_power(
                veh, dict(trip, payload_kg=0.0), v, a, grade, hd, alt, T_arr, soc_tr, {}, surf
            )
            # ---- logging ----
            idx = np.arange(0, len(t), step)
            if step > 1:
                jit = rng.choice([-1, 0, 1], size=len(idx), p=[0.1, 0.8, 0.1])
                idx = np.clip(idx + jit, 0, len(t) - 1)
                idx = np.unique(idx)
            ts = t[idx] + (rng.normal(0, 0.004, len(idx)) if step == 1 else 0.0)
            lat0, lon0 = 48.0 + vi * 0.3 + rng.uniform(-0.1, 0.1), 11.0 + rng.uniform(-0.3, 0.3)
            lat = lat0 + north[idx] / 111320.0
            lon = lon0 + east[idx] / (111320.0 * math.cos(math.radians(lat0)))
            nl = len(idx)
            # GPS altitude noise: white + AR(1) correlated
            sw = args.alt_noise * 0.5
            sc = args.alt_noise * math.sqrt(0.75)
            dtl = step * DT
            phi = math.exp(-dtl / 40.0)
            corr = np.zeros(nl)
            e = rng.normal(0, sc * math.sqrt(1 - phi * phi), nl)
            corr[0] = rng.normal(0, sc)
            for i in range(1, nl):
                corr[i] = phi * corr[i - 1] + e[i]
            alt_log = np.round(alt[idx] + corr + rng.normal(0, sw, nl), 1)
            spd = np.round(np.maximum(0, v[idx] * 3.6 + rng.normal(0, 0.3, nl)), 1)
            spd[v[idx] < 0.05] = 0.0
            Vl = np.round(V[idx] + rng.normal(0, 0.25, nl), 2)
            Il = np.round(cur_a[idx] + rng.normal(0, 0.3, nl), 1)
            socl = np.round(soc_tr[idx] * 2) / 2
            # pedals from the nominal (table) model, no hidden physics
            Fb = (
                veh["m"] * (G * veh["Cr"] + G * np.sin(np.arctan(grade[idx])) + a[idx])
                + 0.6 * veh["Cd"] * veh["A"] * v[idx] ** 2
            )
            fmax = veh["m"] * 3.0
            thr = np.round(np.clip(Fb / fmax * 100, 0, 100) * (v[idx] > 0.05), 1)
            brk = np.round(np.clip(-Fb / fmax * 100 - 3, 0, 100) + 12.0 * (v[idx] < 0.05), 1)
            rpm = np.round(v[idx] / veh["r"] * veh["gear"] * 60 / (2 * math.pi), 0)
            cond = "dry"
            r_ = rng.random()
            if r_ < 0.25:
                cond = "wet" if T > 1 else ("snow" if rng.random() < 0.6 else "ice")
            df = pd.DataFrame(
                dict(
                    vehicle_id=veh["id"],
                    trip_id=tid,
                    timestamp=fmt_ts(t0, ts),
                    speed_kmh=spd,
                    latitude_deg=np.round(lat, 7),
                    longitude_deg=np.round(lon, 7),
                    altitude_m=alt_log,
                    battery_voltage_v=Vl,
                    battery_current_a=Il,
                    soc_pct=socl,
                    ambient_temp_c=np.round(T_arr[idx] * 2) / 2,
                    throttle_pct=thr,
                    brake_pct=brk,
                    motor_speed_rpm=rpm,
                    road_surface=surf[idx],
                    road_condition=cond,
                    drive_mode=str(rng.choice(["eco", "comfort", "sport"])),
                )
            )
            trip_def = []
            if ti in nopack:
                df["battery_voltage_v"] = np.nan
                df["battery_current_a"] = np.nan
                df["soc_pct"] = np.nan
            # GPS dropouts
            if rng.random() < 0.35:
                for _ in range(int(rng.integers(1, 3))):
                    L = int(rng.uniform(20, 80) / dtl)
                    s0 = int(rng.uniform(0.1, 0.8) * nl)
                    df.loc[s0 : s0 + L, ["latitude_deg", "longitude_deg", "altitude_m"]] = np.nan
                    trip_def.append(f"gps_dropout rows {s0}-{s0 + L}")
            # altitude spike
            if rng.random() < 0.2:
                s0 = int(rng.uniform(0.1, 0.9) * nl)
                df.loc[s0, "altitude_m"] += 45.0
                trip_def.append(f"altitude_spike row {s0}")
            # speed spike
            if rng.random() < 0.15:
                s0 = int(rng.uniform(0.1, 0.9) * nl)
                df.loc[s0, "speed_kmh"] = 255.0
                trip_def.append(f"speed_spike row {s0}")
            # duplicated rows
            if rng.random() < 0.2:
                s0 = int(rng.uniform(0.1, 0.9) * nl)
                df = pd.concat(
                    [df.iloc[: s0 + 1], df.iloc[s0 : s0 + 1], df.iloc[s0 + 1 :]], ignore_index=True
                )
                trip_def.append(f"duplicate row {s0}")
            if args.dump_truth:
                os.makedirs(os.path.join(args.key_dir, "truth_samples"), exist_ok=True)
                pd.DataFrame(
                    dict(
                        t_s=t[idx],
                        v_mps=v[idx],
                        a_mps2=a[idx],
                        grade=grade[idx],
                        alt_m=alt[idx],
                        p_true_w=P[idx],
                        p_baseline_true_w=Pb[idx],
                    )
                ).to_parquet(
                    os.path.join(args.key_dir, "truth_samples", f"{veh['id']}_{tid}.parquet"),
                    index=False,
                )
            # energies
            tl = t[idx]
            i0, i1 = idx[0], idx[-1]
            e_true = float(P[i0:i1].sum() * DT / 3.6e6)
            e_base_true = float(Pb[i0:i1].sum() * DT / 3.6e6)
            key_trips[f"{veh['id']}/{tid}"] = dict(
                vehicle_id=veh["id"],
                trip_id=tid,
                nopack=ti in nopack,
                type=ttype,
                style=style["name"],
                ambient_c=round(T, 2),
                duration_s=round(float(tl[-1] - tl[0]), 1),
                distance_km=round(float(x[-1]) / 1000, 3),
                energy_kwh_true=round(e_true, 5),
                energy_kwh_true_baseline_physics=round(e_base_true, 5),
                soc_start=round(soc0, 2),
                soc_end=round(float(soc_tr[-1]), 2),
                payload_kg=round(trip["payload_kg"], 1) if "payload_mass" in eff else 0.0,
                mean_headwind_ms=round(
                    float(np.mean((trip["wind_ms"] * np.cos(hd - trip["wind_from_rad"]))[v > 0.5])),
                    3,
                )
                if "wind" in eff
                else 0.0,
                wind_ms=round(trip["wind_ms"], 2) if "wind" in eff else 0.0,
                pressure_sl_pa=round(trip["pressure_sl_pa"], 0) if "air_density" in eff else None,
                rho_mean=round(
                    float(
                        np.mean(
                            trip["pressure_sl_pa"]
                            * (1 - 2.25577e-5 * alt) ** 5.25588
                            / (R_DRY * (T_arr + 273.15))
                        )
                    ),
                    4,
                ),
                mean_alt_m=round(float(alt.mean()), 1),
                hvac_scale=round(trip["hvac_scale"], 3) if "auxiliary_load" in eff else None,
                defects=trip_def,
            )
            # write: CSV mostly, some gz, one vehicle parquet, sometimes 2 trips in one file
            fmt = "parquet" if vi == 2 and ti % 2 == 0 else ("gz" if ti % 4 == 3 else "csv")
            if pending_pair is not None and fmt == "csv":
                df = pd.concat([pending_pair[1], df], ignore_index=True)
                name = pending_pair[0] + "_and_" + tid
                pending_pair = None
            elif fmt == "csv" and ti % 5 == 1 and ti < n - 1:
                pending_pair = (tid, df)
                continue
            else:
                name = tid
            path = os.path.join(vdir, f"{veh['id']}_{name}")
            if fmt == "parquet":
                d2 = df.copy()
                d2["timestamp"] = pd.to_datetime(d2["timestamp"], utc=True)
                d2.to_parquet(path + ".parquet", index=False)
            else:
                text = df.to_csv(index=False, na_rep="")
                # occasionally one bad row (fewer fields) in the middle
                if rng.random() < 0.2:
                    lines = text.split("\n")
                    k = int(len(lines) * 0.5)
                    lines.insert(k, ",".join(lines[k].split(",")[:6]))
                    text = "\n".join(lines)
                    key_trips[f"{veh['id']}/{tid}"]["defects"].append(
                        "bad_row (6 fields) inserted mid-file"
                    )
                if fmt == "gz":
                    with gzip.open(path + ".csv.gz", "wt") as fh:
                        fh.write(text)
                else:
                    with open(path + ".csv", "w") as fh:
                        fh.write(text)
        if pending_pair is not None:
            path = os.path.join(vdir, f"{veh['id']}_{pending_pair[0]}")
            pending_pair[1].to_csv(path + ".csv", index=False, na_rep="")
    key = dict(
        seed=args.seed,
        effects=effects,
        effect_parameters=eff,
        rate_hz=args.rate_hz,
        table_error=errs,
        table_blank=args.table_blank,
        alt_noise_m=args.alt_noise,
        vehicles_true={
            v["id"]: {
                k: v[k]
                for k in ("kind", "m", "A", "Cd", "Cr", "ed", "er", "aux", "kwh", "vnom", "R_ohm")
            }
            for v in vehicles
        },
        trips=key_trips,
    )
    with open(os.path.join(args.key_dir, "key.json"), "w") as fh:
        json.dump(key, fh, indent=1)
    nb = sum(1 for k in key_trips.values() if not k["nopack"])
    print(
        f"{args.fleet_dir}: {len(vehicles)} vehicles, {len(key_trips)} trips ({nb} with pack data), effects={effects}"
    )


if __name__ == "__main__":
    main()
