"""`evpipe fit`: the energy models per trip, fitted with trips held out, stored in DuckDB.

The flow, in order:

1. read trips, vehicles and samples from the published database, and put the
   trips ingested with their speed as logged on their vehicle's pooled GPS
   scale where it has one (``speed_scale.py``, table ``speed_calibration``);
2. assign every trip with battery data to one of ``folds`` groups
   (``sklearn.model_selection.GroupKFold``-style, by trip);
3. for each fold: identify each vehicle's blank baseline parameters on the
   other folds (seed 002, ``identify.py``), predict the fold's trips with the
   baseline, train the physics-residual correction and the trip regression
   on the other folds and predict the fold: these out-of-fold predictions are
   the stored ones for trips with battery data (``heldout`` true);
4. fit everything once more on all battery trips: those parameters are
   stored, and they predict the trips without battery data (never fitted
   on, ``heldout`` true) and the per-sample modelled power;
5. the 1-RC battery model per trip (``battery.py``);
6. publish every table in one transaction (``pipeline.store.db.publish``).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.models import battery as battery_model
from pipeline.models import regression as reg
from pipeline.models import residual as res
from pipeline.models.baseline import (
    PARAMETER_NAMES,
    STARTING_VALUES,
    VehicleParameters,
    baseline_battery_power_w,
    parameters_from_vehicle_row,
)
from pipeline.models.identify import IdentificationResult, block_index, identify_vehicle
from pipeline.models.speed_scale import (
    apply_speed_factors,
    trip_speed_factors,
    vehicle_speed_scales,
)
from pipeline.schema import unique_trip_keys
from pipeline.store import db as store
from pipeline.store.paths import claim_folders, predictions_dir
from pipeline.store.sample_files import require_samples

log = logging.getLogger(__name__)

MODELS = ("baseline", "regression", "physics_residual")
NOMINAL_DRIVETRAIN_EFFICIENCY = 0.90
"""Used when both mass and drivetrain efficiency are blank: battery power alone cannot
separate them (scaling m, CdA and eta_drive together leaves traction power unchanged)."""

AUX_VARIATION_W = 50.0
"""Spread of trip-mean logged auxiliary power [W] above which the physics part uses it."""


SAMPLE_QUERY = """
select vehicle_id, trip_id, sample_index, segment_id, elapsed_s, dt_s, speed_mps, accel_mps2, grade_pct,
       altitude_smooth_m, battery_power_w, battery_voltage_v, battery_current_a, soc_pct, ambient_temp_c,
       aux_power_w, motor_torque_nm, road_surface, road_condition, drive_mode
from samples
order by vehicle_id, trip_id, sample_index
"""


@dataclass
class FitSummary:
    fit_id: int
    n_trips: int = 0
    n_trips_battery: int = 0
    n_samples: int = 0
    summary: pl.DataFrame | None = None
    warnings: list[str] = field(default_factory=list)
    n_folds: int = 0  # the folds by trip used: --folds, or fewer with fewer battery trips (1: nothing held out)


def fold_of_trips(keys: list[str], vehicles: list[str], folds: int, seed: int = 0) -> dict[str, int]:
    """Trips dealt round-robin to folds after a seeded shuffle (every fold gets trips of every vehicle).

    ``vehicles`` is each key's vehicle id, given beside the key rather than parsed from it:
    a vehicle id may hold a ``/`` ("depot/7"), which makes a ``vehicle/trip`` key ambiguous.
    """
    rng = np.random.default_rng(seed)
    by_vehicle: dict[str, list[str]] = {}
    for k, v in zip(keys, vehicles, strict=True):
        by_vehicle.setdefault(v, []).append(k)
    out = {}
    offset = 0
    for v in sorted(by_vehicle):
        trips = sorted(by_vehicle[v])
        rng.shuffle(trips)
        for i, k in enumerate(trips):
            out[k] = (i + offset) % folds
        offset += len(trips)
    return out


@dataclass
class _VehicleData:
    vehicle_id: str
    rows: np.ndarray  # sample rows of this vehicle in the fleet frame
    trip_keys: np.ndarray  # per sample
    known: dict
    free: tuple[str, ...]
    defaults: dict  # parameters taken as typical values, with the reason
    warnings: list[str]
    torque_logged: bool = False  # motor torque on every sample: physics_residual's physics part uses it


def _plan_vehicle(vehicle_id, row: dict | None, identify: str, has_battery: bool) -> tuple[dict, tuple, dict, list]:
    known = parameters_from_vehicle_row(row or {})
    warnings = []
    defaults = {}
    if identify == "all":
        free = tuple(n for n in PARAMETER_NAMES if n != "mass_kg" or known["mass_kg"] is None)
    elif identify == "missing":
        free = tuple(n for n in PARAMETER_NAMES if known[n] is None)
    else:
        free = ()
    if "mass_kg" in free and "drivetrain_efficiency" in free:
        free = tuple(n for n in free if n != "drivetrain_efficiency")
        defaults["drivetrain_efficiency"] = NOMINAL_DRIVETRAIN_EFFICIENCY
        warnings.append(
            f"mass and drivetrain efficiency are both blank: battery power cannot separate them, so drivetrain_efficiency is taken as {NOMINAL_DRIVETRAIN_EFFICIENCY}"
        )
    if not has_battery and free:
        for n in free:
            defaults[n] = STARTING_VALUES[n]
        warnings.append(f"no trips with battery data to identify {', '.join(free)}: typical values used")
        free = ()
    for n in PARAMETER_NAMES:
        if known[n] is None and n not in free and n not in defaults:
            defaults[n] = STARTING_VALUES[n]
            warnings.append(f"{n} blank and not identified: typical value {STARTING_VALUES[n]} used")
    return known, free, defaults, warnings


def _identify(vd: _VehicleData, s: dict, mask: np.ndarray) -> IdentificationResult | None:
    """Identify ``vd.free`` on the vehicle's samples where ``mask`` (battery trips of the training folds).

    When the vehicle table's mass is held fixed and an efficiency then stops
    at its bound, the table's mass cannot be the mass moved: a curb mass
    leaves out driver, measuring equipment and rotating parts (the BMW i3
    recordings move about 1.3 x the 1195 kg curb mass by their logged motor
    torque). Battery power cannot separate mass from drivetrain efficiency
    (scaling m, CdA and eta_drive together leaves traction power unchanged),
    so with a wrong fixed mass the efficiencies absorb the difference until
    a bound stops them, and the fit goes wrong. The vehicle is then
    identified again with the mass free, within its physical bounds
    (``BOUNDS``), and the drivetrain efficiency at
    ``NOMINAL_DRIVETRAIN_EFFICIENCY``, as when both are blank; that fit is
    kept when its regen efficiency is not at a bound either. A mass that
    comes out below the table's is said to be: no curb mass exceeds the mass
    moved, so the table's is then wrong (a trial's 16000 kg for a car: the
    table's mass as the lower bound kept it at 16000 kg, with a note that the
    mass had been "identified instead").
    """
    first = _identify_once(vd, s, mask, vd.free, {})
    if first is None or "mass_kg" in vd.free or "drivetrain_efficiency" not in vd.free or vd.known.get("mass_kg") is None:
        return first
    at_bound = [n for n in ("drivetrain_efficiency", "regen_efficiency") if any(w.startswith(f"{n} stopped at its bound") for w in first.warnings)]
    if not at_bound:
        return first
    table_mass = float(vd.known["mass_kg"])
    free = tuple("mass_kg" if n == "drivetrain_efficiency" else n for n in vd.free)
    second = _identify_once(vd, s, mask, free, {"drivetrain_efficiency": NOMINAL_DRIVETRAIN_EFFICIENCY})
    # Kept only when it explains the data with physical efficiencies; otherwise the fixed mass
    # was not what stopped them (Peugeot e-208: no altitude logged, the climb is missing).
    if second is None or any(w.startswith("regen_efficiency stopped at its bound") for w in second.warnings):
        return first
    mass = second.parameters.mass_kg
    note = (
        f"with the table's mass {table_mass:g} kg fixed, {' and '.join(at_bound)} stopped at a bound: mass identified instead "
        f"({mass:.0f} kg), drivetrain_efficiency taken as {NOMINAL_DRIVETRAIN_EFFICIENCY}"
    )
    if mass < table_mass:
        note += f"; the identified mass is below the table's curb mass {table_mass:g} kg, which cannot exceed the mass moved: the table's mass looks wrong"
    source = {**second.parameters.source, "drivetrain_efficiency": "default"}
    return dataclasses.replace(second, parameters=dataclasses.replace(second.parameters, source=source), warnings=(note, *second.warnings))


def _identify_once(vd: _VehicleData, s: dict, mask: np.ndarray, free: tuple[str, ...], fixed: dict) -> IdentificationResult | None:
    known = {**vd.known, **vd.defaults, **fixed}
    if free:
        known = {**known, **dict.fromkeys(free)}
    rows = vd.rows[mask]
    if rows.size == 0:
        return None
    trip_idx = np.unique(vd.trip_keys[mask], return_inverse=True)[1]
    blocks = block_index(trip_idx, s["segment_id"][rows], s["elapsed_s"][rows])
    dt_s = np.where(np.isfinite(s["battery_power_w"][rows]), s["dt_s"][rows], 0.0)
    aux_w = s["aux_power_w"][rows]
    try:
        ident = identify_vehicle(
            vd.vehicle_id, s["speed_mps"][rows], s["grade_pct"][rows], s["altitude_smooth_m"][rows],
            s["battery_power_w"][rows], dt_s, blocks, known, int(trip_idx.max()) + 1, free=free,
            logged_aux_w=aux_w,
        )
    except ValueError as exc:
        log.warning("%s", exc)
        return None
    # identify_vehicle returns auxiliary_power_w as the baseline's whole constant load: the
    # logged HVAC power's mean over these samples plus any constant remainder (BMW i3: without
    # the mean the baseline missed 1.1 kW on average, 2.9 kW on TripB37), and a table value as
    # that whole load (it used to be counted on top of the logged load: 320 W twice for a van).
    return ident


def _params(vd: _VehicleData, ident: IdentificationResult | None) -> VehicleParameters:
    if ident is not None:
        p = ident.parameters
        return VehicleParameters(**p.as_dict(), source={**p.source, **dict.fromkeys(vd.defaults, "default")})
    values = {n: (vd.known[n] if vd.known[n] is not None else vd.defaults.get(n, STARTING_VALUES[n])) for n in PARAMETER_NAMES}
    source = {n: ("vehicle_table" if vd.known[n] is not None else "default") for n in PARAMETER_NAMES}
    return VehicleParameters(**values, source=source)


def _trip_energy(values: np.ndarray, dt_s: np.ndarray, trip_codes: np.ndarray, n_trips: int) -> np.ndarray:
    return np.bincount(trip_codes, weights=np.nan_to_num(values) * dt_s, minlength=n_trips) / 3.6e6


def _why_no_trips(db_path: Path) -> str:
    """What the ingestion runs say about an empty trips table: nothing ingested, or all quarantined."""
    con = store.connect_readonly(db_path)
    try:
        files, quarantined, rejected = con.execute(
            "select count(distinct source_file), count(distinct source_file) filter (where status = 'quarantined'), coalesce(sum(trips_rejected), 0) from ingested_files"
        ).fetchone()
    except Exception:  # a database of another layout: the plain advice
        files = quarantined = rejected = 0
    finally:
        con.close()
    if not files:
        return "run `evpipe ingest` first"
    return (
        f"`evpipe ingest` read {files} file(s): {quarantined} quarantined, {rejected} trip(s) rejected; "
        "`evpipe sql --db ... \"select * from quarantine\"` says why"
    )


def stale_fit_reason(con) -> str | None:
    """Why the stored fit no longer describes the stored trips, or None when it does.

    ``con`` is an open connection. A fit is stale when there is none, when trips were
    ingested (new or replaced content) after the last fit started, or when the number
    of trips differs from the one it fitted (trips removed). Diagnosing against such a
    fit would mix models of different trips (and crash on a vehicle it never saw).
    """
    has = {r[0] for r in con.execute("select table_name from duckdb_tables() where table_name in ('fit_runs', 'trips')").fetchall()}
    if "trips" not in has:
        return "no trips"
    if "fit_runs" not in has:
        return "never fitted"
    last = con.execute("select started_at, n_trips from fit_runs where finished_at is not null order by fit_id desc limit 1").fetchone()
    if last is None:
        return "never fitted"
    started, n_fitted = last
    n_now, newest = con.execute("select count(*), max(ingested_at) from trips").fetchone()
    if newest is not None and newest > started:
        n_after = con.execute("select count(*) from trips where ingested_at > ?", [started]).fetchone()[0]
        return f"{n_after} trip(s) ingested after the last fit"
    if n_now != n_fitted:
        return f"the last fit covered {n_fitted} trips, the database now holds {n_now}"
    changed = _vehicle_table_changes(con)
    if changed:
        return f"the vehicle table changed since the last fit ({', '.join(changed[:5])}{', ...' if len(changed) > 5 else ''})"
    return None


def _vehicle_table_changes(con) -> list[str]:
    """``vehicle parameter`` of every table value that differs from the one the last fit used."""
    has = {r[0] for r in con.execute("select table_name from duckdb_tables() where table_name in ('vehicle_parameters', 'vehicles')").fetchall()}
    if has != {"vehicle_parameters", "vehicles"}:
        return []
    used = con.execute(
        "select vehicle_id, parameter, table_value from vehicle_parameters where fit_id = (select max(fit_id) from vehicle_parameters)"
    ).fetchall()
    rows = {r["vehicle_id"]: r for r in con.sql("select * from vehicles").pl().to_dicts()}
    out = []
    for vid, name, was in used:
        now = parameters_from_vehicle_row(rows.get(vid) or {})[name]
        if (was is None) != (now is None) or (was is not None and not np.isclose(was, now, rtol=1e-9, atol=0.0)):
            out.append(f"{vid} {name} {'blank' if was is None else f'{was:g}'} -> {'blank' if now is None else f'{now:g}'}")
    return out


def fit(db_path: Path, folds: int = 5, identify: str = "missing", lock_timeout_s: float = 0.0, seed: int = 0) -> FitSummary:
    """Fit and store every model; see the module docstring for the flow."""
    if identify not in ("missing", "all", "none"):
        raise ValueError(f"identify must be missing, all or none, not {identify!r}")
    db_path = Path(db_path).resolve()  # the file a symlink names: publish replaces it, not the link
    if not db_path.exists():  # before the lock, which would leave a stray .lock file beside nothing
        raise FileNotFoundError(f"{db_path}: no such database (run `evpipe ingest SOURCE --db {db_path}` first)")
    claim_folders(db_path)
    with store.writer_lock(db_path, lock_timeout_s):
        con = store.connect_readonly(db_path)
        try:
            trips = con.sql("select * from trips order by vehicle_id, trip_id").pl()
            vehicles = {r["vehicle_id"]: r for r in con.sql("select * from vehicles").pl().to_dicts()}
            samples = con.sql(SAMPLE_QUERY).pl()
            has_fits = con.execute("select count(*) from duckdb_tables() where table_name = 'fit_runs'").fetchall()[0][0]
            fit_id = int(con.execute("select coalesce(max(fit_id), 0) + 1 from fit_runs").fetchall()[0][0]) if has_fits else 1
            previous = con.execute("select max(fit_id) from fit_runs where finished_at is not null").fetchone()[0] if has_fits else None
        finally:
            con.close()
        started = dt.datetime.now(dt.UTC)
        out = FitSummary(fit_id, trips.height, int(trips["has_battery_data"].sum()), samples.height)
        if trips.height == 0:
            raise ValueError(f"{db_path}: no trips to fit ({_why_no_trips(db_path)})")
        require_samples(db_path, trips)
        calibration = vehicle_speed_scales(trips)
        samples = apply_speed_factors(samples, trip_speed_factors(trips, calibration))
        for r in calibration.filter(pl.col("status") == "applied").iter_rows(named=True):  # (applied: some trip is rescaled)
            out.warnings.append(
                f"{r['vehicle_id']}: speed {abs(r['speed_scale'] - 1.0) * 100:.1f} % {'short of' if r['speed_scale'] > 1 else 'beyond'} GPS distance over "
                f"{r['gps_windows']} straight windows of its {r['n_trips']} trips: {r['n_trips_scaled']} trips ingested as logged modelled on speed x {r['speed_scale']:.4f}"
            )
        tables = _fit_tables(trips, vehicles, samples, folds, identify, seed, fit_id, out)
        tables["speed_calibration"] = calibration.with_columns(fit_id=pl.lit(fit_id, pl.Int64))
        pred_folder = predictions_dir(db_path) / f"fit_{fit_id}"
        _write_predictions(pred_folder, tables.pop("sample_predictions"))
        with store.publish(db_path) as wcon:
            diagnosed = wcon.execute("select max(diagnosed_at) from diagnosis_runs").fetchone()[0]  # (publish applies the schema)
            if diagnosed is not None:
                # its 'diagnosed' rows go with the fit's (one delete below); the report stays, marked out of date
                out.warnings.append(f"the stored diagnosis ({diagnosed:%Y-%m-%d %H:%M} UTC) compared with the fit this one replaces: its 'diagnosed' predictions are cleared; run `evpipe diagnose` again")
            for name in ("vehicle_parameters", "trip_predictions", "trip_model_stats", "model_summary", "regression_coefficients", "battery_fits", "speed_calibration"):
                wcon.execute(f"delete from {name}")
                frame = tables[name]
                if frame.height:
                    wcon.register("_frame", frame.to_arrow())
                    cols = ", ".join(frame.columns)
                    wcon.execute(f"insert into {name} ({cols}) select {cols} from _frame")
                    wcon.unregister("_frame")
            wcon.execute(
                "insert into fit_runs values (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [fit_id, started, dt.datetime.now(dt.UTC), out.n_trips, out.n_trips_battery, out.n_samples, folds, identify, "; ".join(out.warnings)[:4000]],
            )
        _remove_old_predictions(predictions_dir(db_path), keep={f"fit_{fit_id}", f"fit_{previous}"})
        out.summary = tables["model_summary"]
    return out


def _write_predictions(folder: Path, frame: pl.DataFrame) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for (vehicle_id,), part in frame.partition_by("vehicle_id", as_dict=True).items():
        from pipeline.store.sample_files import _safe

        path = folder / f"{_safe(str(vehicle_id))}.parquet"
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        part.write_parquet(tmp, compression="zstd")
        os.replace(tmp, path)


def _remove_old_predictions(root: Path, keep: set[str]) -> None:
    """Delete every ``fit_*`` folder but ``keep``: the new fit's and the one it replaces.

    A reader that attached the database before this fit published still reads
    the previous fit's files (``sample_predictions`` picks the fit its state
    names); deleted at once, they vanished under it (a trial's query loop hit
    'Cannot open file' in 2 of 4 fits). Older ones, and those of fits that
    never published, go.
    """
    import shutil

    for p in root.glob("fit_*"):
        if p.name not in keep:
            shutil.rmtree(p, ignore_errors=True)


def _fit_tables(trips, vehicles, samples, folds, identify, seed, fit_id, out: FitSummary) -> dict[str, pl.DataFrame]:
    s = {c: samples[c].cast(pl.Float64).fill_null(np.nan).to_numpy() for c in ("segment_id", "elapsed_s", "dt_s", "speed_mps", "accel_mps2", "grade_pct", "altitude_smooth_m", "battery_power_w", "aux_power_w", "motor_torque_nm")}
    trip_key_s = (samples["vehicle_id"] + "/" + samples["trip_id"]).to_numpy()
    trip_keys = unique_trip_keys(trips)
    # each trip's ids from the columns, by position: a "/" in a vehicle id makes the key unsplittable
    trip_vehicle, trip_ids = trips["vehicle_id"].to_list(), trips["trip_id"].to_list()
    code_of = {k: i for i, k in enumerate(trip_keys)}
    trip_code = np.array([code_of[k] for k in trip_key_s]) if samples.height else np.zeros(0, int)
    n_trips = len(trip_keys)
    has_batt = dict(zip(trip_keys, trips["has_battery_data"].to_list(), strict=True))
    battery_trips = [k for k in trip_keys if has_batt[k]]
    k_folds = max(1, min(folds, len(battery_trips)))
    out.n_folds = k_folds
    fold_of = fold_of_trips(battery_trips, [v for k, v in zip(trip_keys, trip_vehicle, strict=True) if has_batt[k]], k_folds, seed)
    sample_fold = np.array([fold_of.get(k, -1) for k in trip_key_s]) if samples.height else np.zeros(0, int)
    sample_batt = sample_fold >= 0
    dt_s = s["dt_s"]
    measured_e = _trip_energy(s["battery_power_w"], np.where(sample_batt, dt_s, 0.0), trip_code, n_trips)

    vdata: dict[str, _VehicleData] = {}
    vehicle_s = samples["vehicle_id"].to_numpy()
    for vid in sorted(set(trips["vehicle_id"].to_list())):
        rows = np.flatnonzero(vehicle_s == vid)
        known, free, defaults, warnings = _plan_vehicle(vid, vehicles.get(vid), identify, bool(sample_batt[rows].any()))
        # The torque powertrain needs its input on every trip it predicts, so it is the
        # vehicle's physics part only when every sample of every trip carries a torque.
        torque_logged = bool(rows.size) and bool(np.isfinite(s["motor_torque_nm"][rows]).all())
        if torque_logged:
            warnings = [*warnings, "motor torque logged on every sample: physics_residual's physics part is the powertrain fed by the measured shaft power"]
        folds_of_vehicle = {fold_of[k] for k in set(trip_key_s[rows].tolist()) if k in fold_of}
        if free and len(folds_of_vehicle) == 1 and k_folds > 1:
            # every battery trip of it is in one fold: held out, it is predicted with nothing of its
            # own identified (a trial's single-trip van, -17.9 % held out, without a word)
            warnings = [
                *warnings,
                f"its trips with battery data all fall in one fold: held out, they are predicted with {', '.join(free)} "
                "at typical values (nothing of its own to identify them from), so their held-out error measures those values, not the identification",
            ]
        vdata[vid] = _VehicleData(vid, rows, trip_key_s[rows], known, free, defaults, warnings, torque_logged)
        out.warnings += [f"{vid}: {w}" for w in warnings]

    table = res.block_table(samples, np.zeros(samples.height))
    blk = table.sample_block
    n_blocks = table.duration_s.size
    block_trip = np.zeros(n_blocks, dtype=np.int64)
    block_trip[blk] = trip_code
    block_fold = np.full(n_blocks, -1)
    block_fold[blk] = sample_fold

    def block_mean(values):
        w = np.bincount(blk, weights=dt_s, minlength=n_blocks)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.bincount(blk, weights=np.nan_to_num(values) * dt_s, minlength=n_blocks) / w

    def baseline_power(params: dict[str, VehicleParameters]) -> np.ndarray:
        p = np.full(samples.height, np.nan)
        for vid, vd in vdata.items():
            r = vd.rows
            p[r] = baseline_battery_power_w(s["speed_mps"][r], s["accel_mps2"][r], np.nan_to_num(s["grade_pct"][r]), params[vid])
        return p

    aux_logged = s["aux_power_w"]
    has_aux = np.isfinite(aux_logged)

    def physics_part(base: np.ndarray, train_mask: np.ndarray) -> np.ndarray:
        """The physics part of physics_residual: the baseline plus the logged auxiliary power's departure from its training mean.

        For a vehicle whose logger measures the motor torque on every sample,
        it is instead the torque powertrain (``residual.TorquePowertrain``)
        fitted on the training samples, plus the logged auxiliary power.

        Where a logger measures the HVAC power, that power reaches the battery
        one to one: the physics part of physics_residual uses it as an input
        instead of leaving it to the learner (the baseline's constant P_aux,
        identified on the same trips, already holds its mean).
        """
        out = base.copy()
        for vd in vdata.values():
            r = vd.rows
            if vd.torque_logged:
                t = train_mask[r]
                tp = res.fit_torque_powertrain(s["motor_torque_nm"][r][t], s["speed_mps"][r][t], s["battery_power_w"][r][t], dt_s[r][t], aux_logged[r][t])
                if tp is not None:
                    out[r] = res.torque_battery_power_w(s["motor_torque_nm"][r], s["speed_mps"][r], tp, np.nan_to_num(aux_logged[r]))
                    continue
            m = has_aux[r] & train_mask[r]
            if not m.any():
                continue
            # Only a load that varies from trip to trip says more than the constant P_aux
            # already does; a steady logged value would only add its sensor noise.
            trip_means = pl.DataFrame({"k": vd.trip_keys[m], "a": aux_logged[r][m]}).group_by("k").agg(pl.col("a").mean())["a"]
            if trip_means.len() < 2 or float(trip_means.std()) < AUX_VARIATION_W:
                continue
            mean = float(np.average(aux_logged[r][m], weights=np.maximum(dt_s[r][m], 1e-9)))
            out[r] = np.where(has_aux[r], base[r] + aux_logged[r] - mean, base[r])
        return out

    features = reg.trip_features(trips)
    target = trips["kwh_per_100km"].to_numpy()
    trip_fold = np.array([fold_of.get(k, -1) for k in trip_keys])
    trip_usable = np.isfinite(target.astype(float)) & (trips["distance_km"].to_numpy() > 0.5)

    pred = {m: np.full(n_trips, np.nan) for m in MODELS}
    heldout = {m: np.ones(n_trips, bool) for m in MODELS}
    power_pred_oof = {"baseline": np.full(samples.height, np.nan), "physics_residual": np.full(samples.height, np.nan)}

    # ---- out-of-fold predictions for trips with battery data
    folds_without_correction = 0
    for f in range(k_folds if k_folds > 1 else 0):
        params_f = {}
        for vid, vd in vdata.items():
            train = sample_batt[vd.rows] & (sample_fold[vd.rows] != f)
            params_f[vid] = _params(vd, _identify(vd, s, train) if vd.free else None)
        base_f = baseline_power(params_f)
        test_s = sample_fold == f
        power_pred_oof["baseline"][test_s] = base_f[test_s]
        phys_f = physics_part(base_f, sample_batt & (sample_fold != f))
        resid_block = block_mean(s["battery_power_w"] - phys_f)
        train_blocks = np.flatnonzero((block_fold >= 0) & (block_fold != f))
        test_blocks = np.flatnonzero(block_fold == f)
        table_f = res.BlockTable(table.features, table.feature_names, np.where(block_fold >= 0, resid_block, np.nan), table.duration_s, table.trip_key, blk)
        model = res.fit_correction(table_f, train_blocks, seed)
        folds_without_correction += model is None
        corr_block = np.zeros(n_blocks)
        corr_block[test_blocks] = res.predict_correction(model, table_f, test_blocks)
        power_pred_oof["physics_residual"][test_s] = phys_f[test_s] + corr_block[blk][test_s]
        tf = trip_fold == f
        pred["baseline"][tf] = _trip_energy(base_f, np.where(test_s, dt_s, 0.0), trip_code, n_trips)[tf]
        pred["physics_residual"][tf] = _trip_energy(phys_f + corr_block[blk], np.where(test_s, dt_s, 0.0), trip_code, n_trips)[tf]
        train_trips = trip_usable & (trip_fold >= 0) & (trip_fold != f)
        if train_trips.sum() >= 4:
            rfit = reg.fit_regression(features.filter(pl.Series(train_trips)), target[train_trips])
            pred["regression"][tf] = reg.predict_regression(rfit, features.filter(pl.Series(tf))) * trips["distance_km"].to_numpy()[tf] / 100.0

    # ---- final fit on every battery trip
    idents = {vid: (_identify(vd, s, sample_batt[vd.rows]) if vd.free else None) for vid, vd in vdata.items()}
    params = {vid: _params(vd, idents[vid]) for vid, vd in vdata.items()}
    # a parameter identified at a bound, or two the data cannot separate, is said where `fit` is
    # run, not only in vehicle_parameters.warnings (an outside trial's truck: aux 1.6e-13 W and
    # CdA 6.0 m2 at its bound, with nothing on the screen)
    for vid, ident in idents.items():
        out.warnings += [f"{vid}: {w}" for w in (ident.warnings if ident else ()) if "bound" in w or "cannot separate" in w]
    base = baseline_power(params)
    phys = physics_part(base, sample_batt)
    resid_block = block_mean(s["battery_power_w"] - phys)
    table_all = res.BlockTable(table.features, table.feature_names, np.where(block_fold >= 0, resid_block, np.nan), table.duration_s, table.trip_key, blk)
    model = res.fit_correction(table_all, np.flatnonzero(block_fold >= 0), seed)
    corr = res.predict_correction(model, table_all, np.arange(n_blocks))[blk] if n_blocks else np.zeros(0)
    if folds_without_correction or model is None:
        # said, not left for a reader to find: physics_residual equal to baseline looks like a bug
        where = [f"{folds_without_correction} of {k_folds} folds"] if folds_without_correction else []
        where += ["the final fit (trips without battery data)"] if model is None else []
        few = len(battery_trips) < 3
        out.warnings.append(
            f"physics_residual: no learned correction with {len(battery_trips)} trip(s) with battery data (three are needed: two to learn from, one to check it on); "
            "physics_residual is its physics part alone, which is the baseline unless auxiliary power or motor torque is logged"
            if few else
            f"physics_residual: the learned correction did not improve held-out trips' energy (by {100 * res.MIN_GAIN:.0f} % of its squared error) "
            f"without raising their power error in {' and '.join(where)}; there physics_residual is its physics part alone, which is the baseline "
            "unless auxiliary power or motor torque is logged"
        )
    full = {"baseline": base, "physics_residual": phys + corr}
    regression_fit = None
    if (trip_usable & (trip_fold >= 0)).sum() >= 4:
        regression_fit = reg.fit_regression(features.filter(pl.Series(trip_usable & (trip_fold >= 0))), target[trip_usable & (trip_fold >= 0)])
    if regression_fit is None:
        # said, like physics_residual's missing correction: a column of NULL predictions looks like a bug
        out.warnings.append(
            f"regression: not fitted: {int((trip_usable & (trip_fold >= 0)).sum())} trip(s) with battery data over 0.5 km "
            f"(4 are needed); its predictions are NULL, with heldout true (no trip was used to fit it)"
        )

    for m in ("baseline", "physics_residual"):
        e_full = _trip_energy(full[m], dt_s, trip_code, n_trips)
        fill = ~np.isfinite(pred[m])
        pred[m][fill] = e_full[fill]
        # A battery trip predicted by the full fit (no other fold to learn from) was seen in fitting.
        heldout[m][fill & (trip_fold >= 0)] = False
        for i, vid in enumerate(trip_vehicle):
            if not vdata[vid].free and m == "baseline" and trip_fold[i] >= 0:
                heldout[m][i] = True  # nothing was fitted: the table's parameters
    if regression_fit is not None:
        e_reg = reg.predict_regression(regression_fit, features) * trips["distance_km"].to_numpy() / 100.0
        fill = ~np.isfinite(pred["regression"])
        pred["regression"][fill] = e_reg[fill]
        heldout["regression"][fill & (trip_fold >= 0)] = False
    for m in ("baseline", "physics_residual"):
        oof = power_pred_oof[m]
        fill = ~np.isfinite(oof)
        oof[fill] = full[m][fill]

    # ---- tables
    measured_col = [float(measured_e[i]) if has_batt[k] else None for i, k in enumerate(trip_keys)]
    pred_rows = []
    stats_rows = []
    err = {}
    sample_err_sq = {m: np.bincount(trip_code, weights=np.where(sample_batt, np.nan_to_num((power_pred_oof[m] - s["battery_power_w"]) ** 2) * dt_s, 0.0), minlength=n_trips) for m in power_pred_oof}
    sample_res = {m: np.bincount(trip_code, weights=np.where(sample_batt, np.nan_to_num(s["battery_power_w"] - power_pred_oof[m]) * dt_s, 0.0), minlength=n_trips) for m in power_pred_oof}
    batt_time = np.bincount(trip_code, weights=np.where(sample_batt, dt_s, 0.0), minlength=n_trips)
    for m in MODELS:
        err[m] = np.full(n_trips, np.nan)
        for i, (v, t) in enumerate(zip(trip_vehicle, trip_ids, strict=True)):
            p = pred[m][i]
            pred_rows.append({"vehicle_id": v, "trip_id": t, "model": m, "energy_kwh_measured": measured_col[i], "energy_kwh_predicted": None if not np.isfinite(p) else float(p), "heldout": bool(heldout[m][i]), "fit_id": fit_id})
            if measured_col[i] is not None and np.isfinite(p):
                e = p - measured_col[i]
                err[m][i] = 100.0 * e / measured_col[i] if abs(measured_col[i]) > 1e-6 else np.nan
                rmse = float(np.sqrt(sample_err_sq[m][i] / batt_time[i])) if (m in sample_err_sq and batt_time[i] > 0) else None
                stats_rows.append({"vehicle_id": v, "trip_id": t, "model": m, "energy_error_kwh": float(e), "energy_error_pct": float(err[m][i]), "power_rmse_w": rmse, "residual_mean_w": (float(sample_res[m][i] / batt_time[i]) if (m in sample_res and batt_time[i] > 0) else None), "fit_id": fit_id})
    summary_rows = []
    veh_of_trip = np.array(trip_vehicle)
    for m in MODELS:
        for vid in [None, *sorted(vdata)]:
            sel = np.isfinite(err[m]) & heldout[m] & (trip_fold >= 0) & ((veh_of_trip == vid) if vid else True)
            if not sel.any():
                continue
            abs_err = np.abs(err[m][sel])
            e_kwh = np.array([pred[m][i] - measured_col[i] for i in np.flatnonzero(sel)])
            p_rmse = None
            if m in sample_err_sq:
                p_rmse = float(np.sqrt(sample_err_sq[m][sel].sum() / batt_time[sel].sum()))
            summary_rows.append({"model": m, "vehicle_id": vid, "n_trips": int(sel.sum()), "trip_energy_mape_pct": float(abs_err.mean()), "median_abs_error_pct": float(np.median(abs_err)), "max_abs_error_pct": float(abs_err.max()), "energy_rmse_kwh": float(np.sqrt(np.mean(e_kwh**2))), "power_rmse_w": p_rmse, "fit_id": fit_id})

    out.warnings += _irreconcilable_baseline_notes(summary_rows, params, vehicles)

    param_rows = []
    for vid, vd in vdata.items():
        ident = idents[vid]
        p = params[vid]
        table_known = parameters_from_vehicle_row(vehicles.get(vid) or {})
        for n in PARAMETER_NAMES:
            ci = ident.intervals.get(n) if ident else None
            param_rows.append({
                "fit_id": fit_id, "vehicle_id": vid, "parameter": n, "value": float(getattr(p, n)), "source": p.source.get(n, "vehicle_table"),
                "ci_low": ci[0] if ci else None, "ci_high": ci[1] if ci else None, "stderr": ident.stderr.get(n) if ident else None,
                "table_value": table_known[n], "n_trips": ident.n_trips if ident else None,
                "warnings": "; ".join([*vd.warnings, *(ident.warnings if ident else ())]) or None,
            })
    coef_rows = []
    if regression_fit is not None:
        units = {"const": "kWh/100 km"}
        for term, (est, se, lo, hi, pv) in regression_fit.coefficients.items():
            coef_rows.append({"term": term, "estimate": est, "stderr": se, "ci_low": lo, "ci_high": hi, "p_value": pv, "unit": units.get(term, f"kWh/100 km per unit of {term}"), "fit_id": fit_id})

    batt_rows, voltage_model = _battery_fits(samples, trip_key_s, has_batt, fit_id)
    sample_pred = pl.DataFrame({
        "vehicle_id": samples["vehicle_id"], "trip_id": samples["trip_id"], "sample_index": samples["sample_index"],
        "power_baseline_w": full["baseline"], "power_physics_residual_w": full["physics_residual"], "voltage_model_v": voltage_model,
        "fit_id": np.full(samples.height, fit_id, dtype=np.int64),
    })
    sample_pred = _nan_to_null(sample_pred)

    def frame(rows):
        # NaN is "not a number" to SQL, not "unknown": avg() over a NaN is NaN and count() counts
        # it. The models' NaN (no charge current: no charge efficiency; no battery data: no
        # modelled voltage) is stored as NULL.
        return _nan_to_null(pl.DataFrame(rows, infer_schema_length=None)) if rows else pl.DataFrame()

    return {
        "vehicle_parameters": frame(param_rows),
        "trip_predictions": frame(pred_rows),
        "trip_model_stats": frame(stats_rows),
        "model_summary": frame(summary_rows),
        "regression_coefficients": frame(coef_rows),
        "battery_fits": frame(batt_rows),
        "sample_predictions": sample_pred,
    }


IRRECONCILABLE_BASELINE_MAPE_PCT = 30.0
"""A vehicle's held-out baseline trip-energy MAPE [%] above which `fit` says its parameters
cannot be reconciled with its data. The real data sets, whose baselines leave out heating and
a missing altitude, stay below it (BMW i3 19.3 %, Peugeot e-208 22.3 %); a mass ten times too
large in the table gave 464 %."""


def _irreconcilable_baseline_notes(summary_rows: list[dict], params: dict[str, VehicleParameters], vehicles: dict) -> list[str]:
    """A note per vehicle whose baseline is more than ``IRRECONCILABLE_BASELINE_MAPE_PCT`` off on
    its held-out trips with battery data, naming the table values it used.

    A wrong table value (a mass typed ten times too large) was accepted silently: held-out
    MAPE 464 % and nothing on the screen.
    """
    notes = []
    for r in summary_rows:
        vid = r["vehicle_id"]
        if r["model"] != "baseline" or vid is None or r["trip_energy_mape_pct"] <= IRRECONCILABLE_BASELINE_MAPE_PCT:
            continue
        p = params[vid]
        from_table = [f"{n} {getattr(p, n):.6g}" for n in PARAMETER_NAMES if p.source.get(n) == "vehicle_table"]
        where = (
            f"the vehicle table is probably wrong: check the values it gave ({', '.join(from_table)}), e.g. a mass or an efficiency in the wrong unit"
            if from_table else "every parameter was identified or a default; check the battery power's units and sign"
        )
        notes.append(
            f"{vid}: the baseline cannot be reconciled with this vehicle's data: held-out trip-energy MAPE "
            f"{r['trip_energy_mape_pct']:.0f} % over {r['n_trips']} trips (max {r['max_abs_error_pct']:.0f} %); {where}"
            + ("" if vid in vehicles else " (the vehicle is not in the vehicle table)")
        )
    return notes


def _nan_to_null(frame: pl.DataFrame) -> pl.DataFrame:
    """Every float column with NaN replaced by null (NULL in DuckDB)."""
    return frame.with_columns(pl.col(pl.Float32, pl.Float64).fill_nan(None))


def _battery_fits(samples: pl.DataFrame, trip_key_s: np.ndarray, has_batt: dict, fit_id: int):
    rows = []
    voltage = np.full(samples.height, np.nan)
    bounds = np.flatnonzero(np.concatenate(([True], trip_key_s[1:] != trip_key_s[:-1], [True])))
    u_all = samples["battery_voltage_v"].fill_null(np.nan).to_numpy()
    i_all = samples["battery_current_a"].fill_null(np.nan).to_numpy()
    soc_all = samples["soc_pct"].fill_null(np.nan).to_numpy()
    t_all = samples["elapsed_s"].to_numpy()
    seg_all = samples["segment_id"].to_numpy()
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        key = trip_key_s[a]
        if not has_batt.get(key) or np.isfinite(soc_all[a:b]).sum() < 10 or b - a < 60:
            continue
        v, t = samples["vehicle_id"][int(a)], samples["trip_id"][int(a)]
        try:
            fit = battery_model.identify_battery(u_all[a:b], i_all[a:b], soc_all[a:b], t_all[a:b], segment_id=seg_all[a:b])
            voltage[a:b] = battery_model.predict_terminal_voltage(fit, soc_all[a:b], i_all[a:b], t_all[a:b], segment_id=seg_all[a:b])
        except Exception as exc:  # a trip the pack model cannot fit is reported, not fatal
            rows.append({"vehicle_id": v, "trip_id": t, "warnings": f"battery model not identified: {exc}", "fit_id": fit_id})
            continue
        eff = fit.efficiency
        # The SOC range over which Voc was fitted, within the SOC the trip stored: coulomb
        # counting anchored to a quantised log can run past it (a trial's trip: -16.5 % with
        # no stored SOC below 0), and Voc is not known beyond what was measured.
        soc_lo, soc_hi = np.nanmin(soc_all[a:b]), np.nanmax(soc_all[a:b])
        rows.append({
            "vehicle_id": v, "trip_id": t, "r0_ohm": fit.parameters.r0_ohm, "r1_ohm": fit.parameters.r1_ohm,
            # tau = R1 C1 is undefined, not 0 s, without an RC branch (R1 at its bound 0; the warning says so)
            "tau_s": fit.parameters.tau_s if fit.parameters.r1_ohm > 0.0 else None,
            "voltage_rmse_v": fit.rmse_v, "voc_degree": fit.voc_degree,
            # highest power first (numpy.polyval order), in the SOC fraction s = soc_pct / 100
            "voc_coefficients_v": [float(c) for c in reversed(fit.parameters.voc_coefficients_v)],
            "soc_range_low_pct": float(np.clip(fit.soc_range_pct[0], soc_lo, soc_hi)), "soc_range_high_pct": float(np.clip(fit.soc_range_pct[1], soc_lo, soc_hi)),
            "discharge_efficiency": eff.discharge_efficiency, "charge_efficiency": eff.charge_efficiency, "round_trip_efficiency": eff.round_trip_efficiency,
            "ohmic_loss_kwh": eff.ohmic_loss_kwh, "warnings": "; ".join(fit.warnings) or None, "fit_id": fit_id,
        })
    return rows, voltage
