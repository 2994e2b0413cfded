# ruff: noqa: E702, E741
"""The tenth outside generator, written by a trial session from shared/spec alone to probe `evpipe diagnose`.

Kept as it was written, so the diagnosis is tested on physics and noise the project did not
choose. Its own description:

Independent EV fleet generator (written from shared/spec only) for probing `evpipe diagnose`.

Baseline physics exactly as physics_catalogue.md, plus ONE optional hidden effect:
  none      - null fleet
  heater    - constant extra 1500 W whenever ambient < 10 degC (auxiliary_load)
  cutoff    - no regeneration below 15 km/h (regen_low_speed_cutoff): battery power = aux only
  gravel    - Cr x1.30 on road_surface == rural_coarse (rolling_surface); other surfaces x1.0

Usage: python fleetgen.py OUT --effect heater [--trips 8] [--seed 1] [--fleet mixed|van|car]
         [--rate VAN_HZ,CAR_HZ,SEDAN_HZ] [--minutes LO,HI] [--no-temp] [--one-day]
         [--battery-share 0.85] [--temp-range LO,HI]
Truth goes to OUT/../OUT.truth.json
"""
from __future__ import annotations

import argparse
import gzip
import json
import math
from pathlib import Path

import numpy as np

G = 9.81
RHO0 = 1.20

VEHICLES = {
    "VAN1": dict(model="Heavy e-van 3.5t", curb_mass_kg=3100.0, frontal_area_m2=4.2, drag_coefficient=0.37,
                 rolling_resistance_coefficient=0.0105, wheel_radius_m=0.35, gear_ratio=10.0, battery_capacity_kwh=90.0,
                 battery_nominal_voltage_v=400.0, drivetrain_efficiency=0.86, regen_efficiency=0.62, auxiliary_power_w=650.0),
    "CAR1": dict(model="Small city car", curb_mass_kg=1020.0, frontal_area_m2=2.0, drag_coefficient=0.31,
                 rolling_resistance_coefficient=0.0090, wheel_radius_m=0.29, gear_ratio=8.5, battery_capacity_kwh=32.0,
                 battery_nominal_voltage_v=330.0, drivetrain_efficiency=0.90, regen_efficiency=0.70, auxiliary_power_w=280.0),
    "SED1": dict(model="Mid sedan", curb_mass_kg=1750.0, frontal_area_m2=2.3, drag_coefficient=0.25,
                 rolling_resistance_coefficient=0.0082, wheel_radius_m=0.33, gear_ratio=9.2, battery_capacity_kwh=70.0,
                 battery_nominal_voltage_v=360.0, drivetrain_efficiency=0.89, regen_efficiency=0.66, auxiliary_power_w=420.0),
}


def speed_profile(rng, dur_s, dt, kind, mass, pmax):
    """A drive cycle at 10 Hz internal resolution: segments of accelerate / cruise / brake / stop."""
    n = int(dur_s / dt)
    v = np.zeros(n)
    surf = np.empty(n, dtype=object)
    i = 0
    cur = 0.0
    while i < n:
        seg_kind = rng.choice(["city", "rural", "highway", "gravel"], p=kind)
        target = {"city": rng.uniform(30, 55), "rural": rng.uniform(60, 90), "highway": rng.uniform(95, 125), "gravel": rng.uniform(25, 55)}[seg_kind] / 3.6
        surface = {"city": "city_smooth", "rural": "rural_smooth", "highway": "highway", "gravel": "rural_coarse"}[seg_kind]
        acc = rng.uniform(0.8, 2.2)
        dec = rng.uniform(0.8, 2.2)
        cruise = rng.uniform(30, 240 if seg_kind != "city" else 90)
        # accelerate
        while cur < target and i < n:
            acc_eff = min(acc * (1 - 0.5 * cur / max(target, 1)), pmax / (mass * max(cur, 1.0)))
            cur = min(target, cur + acc_eff * dt)
            v[i] = cur; surf[i] = surface; i += 1
        t_end = i + int(cruise / dt)
        wob = 0.0
        while i < min(n, t_end):
            wob = 0.998 * wob + rng.normal(0, 0.005)
            cur = max(1.0, target + wob * 3)
            v[i] = cur; surf[i] = surface; i += 1
        # brake to stop (city/gravel) or to a slower speed
        stop = seg_kind in ("city", "gravel") or rng.random() < 0.4
        goal = 0.0 if stop else target * rng.uniform(0.4, 0.7)
        while cur > goal and i < n:
            cur = max(goal, cur - dec * dt)
            v[i] = cur; surf[i] = surface; i += 1
        if stop:
            t_stop = i + int(rng.uniform(5, 45) / dt)
            while i < min(n, t_stop):
                v[i] = 0.0; surf[i] = surface; i += 1
                cur = 0.0
    # end the trip at standstill
    ramp = int(20 / dt)
    v[-ramp:] = np.minimum(v[-ramp:], np.linspace(v[-ramp], 0, ramp))
    # smooth a little (jerk limit)
    k = int(1.0 / dt)
    v = np.convolve(v, np.ones(k) / k, mode="same")
    v[v < 0.05] = 0.0
    return v, surf


def terrain(rng):
    amps = rng.uniform(3, 18, 4)
    lams = rng.uniform(600, 4000, 4)
    ph = rng.uniform(0, 2 * np.pi, 4)
    base = rng.uniform(50, 500)
    return lambda s: base + sum(a * np.sin(2 * np.pi * s / l + p) for a, l, p in zip(amps, lams, ph, strict=False))


def voc(soc):
    return 3.3 + 0.9 * soc / 100 + 0.05 * np.tanh((soc - 10) / 5)  # per cell


def make_trip(rng, vid, vp, k, args, start_ts, temp_c, effect, rate_hz, has_batt, soc0):
    dt = 0.1
    dur = rng.uniform(*args.minutes) * 60
    mix = {"VAN1": [0.45, 0.3, 0.15, 0.10], "CAR1": [0.6, 0.2, 0.05, 0.15], "SED1": [0.3, 0.3, 0.3, 0.10]}[vid]
    if args.urban:
        mix = [0.9, 0.1, 0.0, 0.0]
    if effect != "gravel":
        pass
    v, surf = speed_profile(rng, dur, dt, mix, vp["curb_mass_kg"], {"VAN1": 120e3, "CAR1": 55e3, "SED1": 140e3}[vid])
    n = v.size
    t = np.arange(n) * dt
    a = np.gradient(v, dt)
    s = np.cumsum(v) * dt
    alt_fn = terrain(rng)
    alt = alt_fn(s)
    dalt = np.gradient(alt, dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        sin_al = np.where(v > 0.1, np.clip(dalt / np.maximum(v, 0.1), -0.12, 0.12), 0.0)
    cos_al = np.sqrt(1 - sin_al ** 2)
    m = vp["curb_mass_kg"]
    cr = np.full(n, vp["rolling_resistance_coefficient"])
    if effect == "gravel":
        cr = np.where(surf == "rural_coarse", cr * 1.30, cr)
    cda = vp["frontal_area_m2"] * vp["drag_coefficient"]
    F = m * G * cr * cos_al * (v > 0.05) + 0.5 * RHO0 * cda * v ** 2 + m * G * sin_al + m * a
    Pw = F * v
    Pb = np.where(Pw >= 0, Pw / vp["drivetrain_efficiency"], Pw * vp["regen_efficiency"])
    if effect == "cutoff":
        Pb = np.where((Pw < 0) & (v * 3.6 < 15.0), 0.0, Pb)
    temp = temp_c + 0.6 * np.sin(2 * np.pi * t / max(dur, 1)) + np.cumsum(rng.normal(0, 0.002, n))
    aux = vp["auxiliary_power_w"] + np.cumsum(rng.normal(0, 2.0, n)).clip(-120, 120)  # slow aux wander
    if effect == "heater":
        aux = aux + np.where(temp < 10.0, 1500.0, 0.0)
    Pb = Pb + aux
    # battery: 96 cells in series, R 0.09 ohm pack
    ncell = round(vp["battery_nominal_voltage_v"] / 3.7)
    R = 0.09
    cap_j = vp["battery_capacity_kwh"] * 3.6e6
    soc = np.empty(n)
    V = np.empty(n)
    I = np.empty(n)
    q = soc0
    for i in range(n):
        E = voc(q) * ncell
        disc = E * E - 4 * R * Pb[i]
        cur = (E - math.sqrt(max(disc, 0.0))) / (2 * R)
        I[i] = cur
        V[i] = E - cur * R
        soc[i] = q
        q -= E * cur * dt / cap_j * 100
    # resample to the logging rate with jitter
    step = 1.0 / rate_hz
    ts = np.arange(0, dur - step, step)
    ts = ts + rng.normal(0, 0.03 * step, ts.size)
    ts = np.sort(np.clip(ts, 0, t[-1]))
    idx = np.clip(np.round(ts / dt).astype(int), 0, n - 1)
    # average power over the logging interval would be more honest; loggers sample, so sample
    heading = rng.uniform(0, 360) + np.cumsum(rng.normal(0, 0.6, n))
    hr = np.radians(heading)
    north = np.cumsum(v * np.cos(hr)) * dt
    east = np.cumsum(v * np.sin(hr)) * dt
    lat0, lon0 = 52.45 + rng.uniform(-0.1, 0.1), 13.35 + rng.uniform(-0.1, 0.1)
    lat = lat0 + north / 111_320.0
    lon = lon0 + east / (111_320.0 * math.cos(math.radians(lat0)))
    rows = []
    L = len(idx)
    spd = np.round(np.clip(v[idx] * 3.6 + rng.normal(0, 0.4, L) * (v[idx] > 0), 0, None), 1)
    altm = np.round(alt[idx] + rng.normal(0, 3.0, L), 1)
    Vm = np.round(V[idx] + rng.normal(0, 0.3, L), 2)
    Im = np.round(I[idx] + rng.normal(0, 1.5, L), 2)
    socm = np.floor(soc[idx] * 2) / 2
    tempm = np.round(temp[idx] * 2) / 2
    for j in range(L):
        tsj = start_ts + np.timedelta64(int(ts[j] * 1000), "ms")
        rows.append(dict(
            vehicle_id=vid, trip_id=f"T{k:03d}", timestamp=str(tsj) + "Z", speed_kmh=spd[j],
            latitude_deg=round(lat[idx[j]], 7), longitude_deg=round(lon[idx[j]], 7), altitude_m=altm[j],
            battery_voltage_v=Vm[j] if has_batt else None, battery_current_a=Im[j] if has_batt else None,
            soc_pct=socm[j], ambient_temp_c=tempm[j], road_surface=surf[idx[j]], road_condition="dry", drive_mode="comfort",
        ))
    truth = dict(vehicle_id=vid, trip_id=f"T{k:03d}", duration_s=dur, mean_temp_c=float(temp.mean()), has_battery_data=has_batt,
                 energy_kwh_true=float(np.sum(Pb) * dt / 3.6e6), rate_hz=rate_hz, n_rows=L,
                 heater_share_time=float(np.mean(temp < 10)) if effect == "heater" else None)
    return rows, truth, soc[-1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--effect", default="none", choices=["none", "heater", "cutoff", "gravel"])
    ap.add_argument("--trips", type=int, default=8, help="trips per vehicle")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fleet", default="VAN1,CAR1,SED1")
    ap.add_argument("--rate", default="2,1,1", help="Hz per vehicle in --fleet order")
    ap.add_argument("--minutes", default="8,35")
    ap.add_argument("--no-temp", action="store_true", help="drop the ambient_temp_c column")
    ap.add_argument("--urban", action="store_true", help="stop-and-go city driving only (90 % city segments)")
    ap.add_argument("--one-day", action="store_true", help="all trips on one day, one temperature (12 degC)")
    ap.add_argument("--battery-share", type=float, default=0.85, help="share of trips with V/I logged (1 = all)")
    ap.add_argument("--temp-range", default="-8,28")
    ap.add_argument("--total-trips", type=int, default=0, help="if >0, total trips in the fleet (overrides --trips)")
    args = ap.parse_args()
    args.minutes = tuple(float(x) for x in args.minutes.split(","))
    tlo, thi = (float(x) for x in args.temp_range.split(","))
    rng = np.random.default_rng(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fleet = args.fleet.split(",")
    rates = [float(x) for x in args.rate.split(",")]
    vt = []
    for vid in fleet:
        vt.append(dict(vehicle_id=vid, **VEHICLES[vid]))
    cols = list(vt[0].keys())
    (out / "vehicles.csv").write_text(",".join(cols) + "\n" + "".join(",".join(str(r[c]) for c in cols) + "\n" for r in vt))
    truths = []
    plan = []
    if args.total_trips:
        for k in range(args.total_trips):
            plan.append((fleet[k % len(fleet)], k // len(fleet) + 1))
    else:
        plan = [(vid, k + 1) for vid in fleet for k in range(args.trips)]
    soc_by = {vid: rng.uniform(70, 95) for vid in fleet}
    header = ["vehicle_id", "trip_id", "timestamp", "speed_kmh", "latitude_deg", "longitude_deg", "altitude_m", "battery_voltage_v",
              "battery_current_a", "soc_pct", "ambient_temp_c", "road_surface", "road_condition", "drive_mode"]
    if args.no_temp:
        header.remove("ambient_temp_c")
    for i, (vid, k) in enumerate(plan):
        vp = VEHICLES[vid]
        rate = rates[fleet.index(vid)]
        if args.one_day:
            day = np.datetime64("2026-03-10T06:00:00.000") + np.timedelta64(int(i * 50 * 60), "s")
            temp = 12.0
        else:
            day = np.datetime64("2026-01-05T07:00:00.000") + np.timedelta64(int(rng.integers(0, 200)) * 86400 + int(rng.integers(0, 12 * 3600)), "s")
            temp = float(rng.uniform(tlo, thi))
        has_batt = bool(rng.random() < args.battery_share) or args.battery_share >= 1.0
        # keep at least one trip per vehicle with battery data
        if not has_batt and k == 1:
            has_batt = True
        if soc_by[vid] < 30:
            soc_by[vid] = rng.uniform(80, 98)
        rows, truth, soc_end = make_trip(rng, vid, vp, k, args, day, temp, args.effect, rate, has_batt, soc_by[vid])
        soc_by[vid] = soc_end
        truths.append(truth)
        folder = out / vid
        folder.mkdir(exist_ok=True)
        lines = [",".join(header)]
        for r in rows:
            lines.append(",".join("" if r[c] is None else str(r[c]) for c in header))
        txt = "\n".join(lines) + "\n"
        p = folder / f"{vid}_T{k:03d}.csv"
        if k % 3 == 0:
            with gzip.open(str(p) + ".gz", "wt") as fh:
                fh.write(txt)
        else:
            p.write_text(txt)
    meta = dict(effect=args.effect, seed=args.seed, vehicles=vt, trips=truths,
                truth={"none": {}, "heater": {"aux_power_w_at_0c": 1500, "aux_power_w_at_20c": 0, "onset_c": 10},
                       "cutoff": {"cutoff_speed_kmh": 15.0}, "gravel": {"factor_rural_coarse": 1.30}}[args.effect])
    Path(str(out) + ".truth.json").write_text(json.dumps(meta, indent=1))
    print(f"{out}: {len(truths)} trips, {sum(t['n_rows'] for t in truths)} rows, battery on {sum(t['has_battery_data'] for t in truths)}")


if __name__ == "__main__":
    main()
