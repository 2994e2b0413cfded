"""`evpipe diagnose`: locate the mismatch, name the left-out physics, model it, show the fit improve.

The flow, in order:

1. read samples, trips and the fitted baseline parameters (``evpipe fit`` runs
   first if there are none);
2. residual = measured battery power - baseline power, on 10 s blocks;
3. base model: per vehicle, a correction of each baseline parameter that was
   identified from the data rather than read from the vehicle table
   (constant auxiliary power, rolling, aerodynamic, drivetrain and regen
   efficiency), so parameters identified before the diagnosis cannot hide
   missing physics: they are re-fitted jointly with every candidate
   (diagnosis_notes.md "traps"); plus a fleet-wide scale of the grade term;
4. forward selection over the catalogue terms (``terms.py``) against their
   nulls (``select.py``), then a backward pass;
5. ``unexplained``: what a generic learner still finds in the residual beyond
   its own null, with where it sits and what it correlates with;
6. the report (``report.py``): DuckDB tables, JSON, Markdown.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.derive.soc import dequantised_soc_by_trip
from pipeline.diagnose import select as sel
from pipeline.diagnose.terms import (
    CONFUSABLE,
    DENSITY_SCALE_PLAUSIBLE,
    TERM_BY_EFFECT,
    TERMS,
    ByVehicle,
    State,
    with_vehicle_thresholds,
)
from pipeline.models.baseline import PARAMETER_NAMES, VehicleParameters, baseline_wheel_power_w
from pipeline.models.powertrain import battery_power_from_wheel_w
from pipeline.models.speed_scale import (
    apply_speed_factors,
    trip_speed_factors,
    vehicle_speed_scales,
)
from pipeline.schema import unique_trip_keys
from pipeline.store import db as store
from pipeline.store.sample_files import require_samples

log = logging.getLogger(__name__)

FOLDS = 5
MAX_FINDINGS = 6
EVIDENCE_FACTOR = 10.0  # p-values within this factor of the round's smallest count as equally strong evidence
# Below this many acting trips the null decides (and a near miss is listed whatever its p):
# where a one-sided signed-rank test cannot reach MAX_P even with every trip improved,
# 2^-n >= MAX_P, i.e. n <= 6. With 10 here, a 59 kW regen cap beside a 10 Hz heater, on 9
# trips at a signed-rank p of 0.064 (inconsistent over the trips that could decide), passed
# by beating 49 nulls.
FEW_TRIPS = int(np.ceil(np.log2(1.0 / sel.MAX_P)))  # 7
PERMUTATIONS = 49  # fresh nulls a few-trip candidate must all beat
# ... and the least it must explain: on a handful of trips a few mis-modelled hard brakes can
# beat every null by a fraction of a percent (seen: a 90 kW regen cap taking 0.3 % of an
# inertia residual), a concentrated real effect explains far more (SOC limit on 3 trips: 7 %)
FEW_TRIPS_MIN_GAIN_PCT = 1.0
# Below this p a finding stands on its power-fit evidence alone; at or above it (0.001 <= p <
# MAX_P, or a few-trip term passed by permutation) it must also not make the held-out trip
# energies worse. On an outside simulator's null fleets a 24-25 km/h "cutoff" losing 20 % of
# the recovery (p 0.007) and a rolling_surface (p 0.008) each beat their nulls by 0.2 % and
# raised the trip-energy MAPE (1.4 -> 2.1 %); the real findings there whose trip energies
# got worse (a 2 Hz cutoff, an inertia factor of 1.087: the baseline's own bias showing) had
# p 2e-6 and 1e-6.
ENERGY_CHECK_P = 1e-3
REGEN_LIMITS = ("regen_low_speed_cutoff", "regen_soc_limit", "regen_power_limit")
# What a per-trip finding's text says of a fleet-wide confusable candidate it left nothing to add
ABSORBED_TEXT = {
    ("payload_mass", "rotational_inertia"): (
        "the share of payload common to all of a vehicle's trips is also what {alt} would give in acceleration (a mass factor "
        "the same in every trip; payload differs from it only by its smaller rolling part), and this fit does not separate them: "
        "beside the payloads an inertia term has nothing left to add, whether or not the vehicle has one (a mass factor of a few % "
        "would show as every trip's payload that much high), so read the per-trip differences as payload and their common "
        "level as payload or inertia"
    ),
}
# A term fitted per vehicle must explain with its fleet-wide form at least this share of what its
# per-vehicle form adds (see the forward search)
PER_VEHICLE_SHARED_FACTOR = 0.5
# Two confusable candidates the power fit cannot tell apart: the second goes first where its
# held-out trip-energy MAPE is lower by more than this (points of MAPE; see _confusable_tie)
TIE_MAPE_MARGIN_PCT = 0.05
# A candidate that beats its null on this few trips is listed as a near miss whatever its p:
# more trips could decide it (the BMW i3's 7 trips: a heater at p 0.055).
NEAR_MISS_FEW_TRIPS = 10

SAMPLE_QUERY = """
select vehicle_id, trip_id, sample_index, segment_id, elapsed_s, dt_s, speed_mps, accel_mps2, grade_pct,
       battery_power_w, soc_pct, ambient_temp_c, heading_deg, altitude_smooth_m, road_surface, road_condition, distance_m
from samples order by vehicle_id, trip_id, sample_index
"""


@dataclass
class Finding:
    effect: str
    rank: int
    explanation: str
    parameters: dict
    intervals: dict
    share_pct: float
    where: str
    trips: list[str]
    before: dict
    after: dict
    null_gain_pct: float
    gain_pct: float
    p_value: float
    alternatives: list[str] = field(default_factory=list)
    # vehicle -> held-out gain on its own trips (% of its own squared error) and its share of the
    # fleet's gain (%): which vehicles the evidence comes from (``gain_by_vehicle``)
    by_vehicle: dict = field(default_factory=dict)


@dataclass
class Diagnosis:
    dataset: str
    n_trips: int
    baseline: dict
    findings: list[Finding]
    final: dict
    locations: pl.DataFrame
    trip_rows: list[dict]
    unexplained: dict | None = None
    sample_power: pl.DataFrame | None = None  # vehicle_id, trip_id, sample_index, power_diagnosed_w [W]
    # Candidates of the last selection round that beat their null on held-out error but
    # failed the acceptance rule (too few or too inconsistent trips): what they would say.
    near_misses: list[dict] = field(default_factory=list)
    # Vehicle parameters that are not the vehicle table's (identified from the data by `fit`, or a
    # default where the data could not identify one): vehicle -> "name value (source)", for the
    # Markdown, so a reader sees which baselines rest on the data rather than on the table.
    parameter_sources: dict[str, list[str]] = field(default_factory=dict)
    # The stored fit the diagnosis compared with (its baseline): the report is stored only while
    # that fit still describes the stored trips (``report.store_report``).
    fit_id: int | None = None
    # False when the findings improved on the stored baseline only with the identified
    # parameters as `fit` left them (``_beat_the_stored_baseline``): the report says so
    refit_identified: bool = True
    # Effects these data cannot test, because no sample with battery data logs the signal they
    # act through (a fleet without ambient temperature cannot show a heater): one sentence each
    untestable: list[str] = field(default_factory=list)


def _load(db_path: Path):
    con = store.connect_readonly(db_path)
    try:
        samples = con.sql(SAMPLE_QUERY).pl()
        trips = con.sql("select * from trips order by vehicle_id, trip_id").pl()
        require_samples(db_path, trips)
        # the speeds `evpipe fit` modelled (its stored baseline is compared with): trips ingested as
        # logged on their vehicle's GPS scale, as the fit's table speed_calibration says
        stored_cal = con.sql("select vehicle_id, speed_scale, status from speed_calibration").pl() if _has_table(con, "speed_calibration") else None
        calibration = stored_cal if stored_cal is not None and stored_cal.height else vehicle_speed_scales(trips)
        samples = apply_speed_factors(samples, trip_speed_factors(trips, calibration))
        trips = trips.select("vehicle_id", "trip_id", "has_battery_data", "energy_kwh_measured")
        params = con.sql("select vehicle_id, parameter, value, source, warnings from vehicle_parameters").pl() if _has_table(con, "vehicle_parameters") else pl.DataFrame()
        # fit's own baseline predictions (out of fold): the report's baseline is the one SQL users see
        stored = (
            con.sql("select vehicle_id, trip_id, energy_kwh_predicted from trip_predictions where model = 'baseline'").pl()
            if _has_table(con, "trip_predictions")
            else pl.DataFrame(schema={"vehicle_id": pl.String, "trip_id": pl.String, "energy_kwh_predicted": pl.Float64})
        )
        trips = trips.join(stored.rename({"energy_kwh_predicted": "baseline_kwh_stored"}), on=["vehicle_id", "trip_id"], how="left", maintain_order="left")
        # the report's dataset (diagnosis_report.md: "path or name of what was ingested"): the folders the
        # stored trips came from, the database's path when it records none
        roots = [r for (r,) in con.execute("select distinct root from ingestion_runs where trips_new + trips_replaced > 0 order by root").fetchall()] if _has_table(con, "ingestion_runs") else []
        fit_id = con.execute("select max(fit_id) from fit_runs where finished_at is not null").fetchone()[0] if _has_table(con, "fit_runs") else None
    finally:
        con.close()
    return samples, trips, params, "; ".join(roots) or str(db_path), fit_id


def _has_table(con, name: str) -> bool:
    return bool(con.execute("select count(*) from duckdb_tables() where table_name = ?", [name]).fetchall()[0][0])


def _vehicle_params(params: pl.DataFrame) -> dict[str, VehicleParameters]:
    out = {}
    for (vid,), part in params.partition_by("vehicle_id", as_dict=True).items():
        values = dict(part.select("parameter", "value").rows())
        out[vid] = VehicleParameters(**{n: float(values[n]) for n in PARAMETER_NAMES})
    return out


def _scramble(st: State, field_name: str, kind: str, rng) -> State:
    """The state with one covariate scrambled: across trips (``trip``) or shifted within each (``shift``)."""
    x = getattr(st, field_name)
    starts, stops = _trip_bounds(st.trip)
    if kind == "shift":
        out = _roll_within_trips(x, st.trip, rng)
    else:
        out = np.array(x, copy=True)
        order = rng.permutation(len(starts))
        # a derangement, so no trip keeps its own covariate
        for i in range(len(order)):
            if order[i] == i:
                j = (i + 1) % len(order)
                order[i], order[j] = order[j], order[i]
        for (a, b), src in zip(zip(starts, stops, strict=True), order, strict=True):
            sa, sb = starts[src], stops[src]
            pos = np.linspace(0, sb - sa - 1, b - a).round().astype(int)
            out[a:b] = x[sa:sb][pos]
    return replace(st, **{field_name: out})


def diagnose(db_path: Path, folds: int = FOLDS, seed: int = 0, dataset: str | None = None, lock_timeout_s: float = 0.0) -> Diagnosis:
    """Run the whole diagnosis on a fitted database (see the module docstring)."""
    db_path = Path(db_path).resolve()  # the file a symlink names, as fit and store_report use it
    from pipeline.models.fit import fit, stale_fit_reason

    con = store.connect_readonly(db_path)
    try:
        stale = stale_fit_reason(con)
    finally:
        con.close()
    if stale:
        # the diagnosis compares with the stored baseline: it must describe these trips
        log.warning("%s: %s; running `evpipe fit` first", db_path, stale)
        fit(db_path, lock_timeout_s=lock_timeout_s)
    samples, trips, params, ingested_from, fit_id = _load(db_path)
    if not trips["has_battery_data"].any():
        raise ValueError(f"{db_path}: no trip has battery voltage and current, so there is no measured power to compare the physics with; nothing to diagnose")
    vp = _vehicle_params(params)
    trip_keys = unique_trip_keys(trips)
    # per trip code, from the column: a "/" in a vehicle id ("depot/7") makes the key unsplittable
    trip_vehicle = trips["vehicle_id"].to_numpy().astype(str)
    trip_ids = trips["trip_id"].to_list()
    code = {k: i for i, k in enumerate(trip_keys)}
    key_s = (samples["vehicle_id"] + "/" + samples["trip_id"]).to_numpy()
    trip_s = np.array([code[k] for k in key_s])
    has_batt = trips["has_battery_data"].to_numpy()
    from pipeline.models.fit import fold_of_trips  # the same folds as `evpipe fit`

    fold_of = fold_of_trips([k for k, b in zip(trip_keys, has_batt, strict=True) if b], [v for v, b in zip(trip_vehicle, has_batt, strict=True) if b], folds, seed)
    fold_t = np.array([fold_of.get(k, -1) for k in trip_keys])

    def num(c):
        return samples[c].cast(pl.Float64).fill_null(np.nan).to_numpy()

    v, a, g = num("speed_mps"), num("accel_mps2"), np.nan_to_num(num("grade_pct"))
    veh = samples["vehicle_id"].to_numpy()
    pv = {n: np.array([getattr(vp[x], n) for x in veh]) if veh.size else np.zeros(0) for n in PARAMETER_NAMES}
    wheel = np.zeros(samples.height)
    base = np.zeros(samples.height)
    for vid, p in vp.items():
        m = veh == vid
        wheel[m] = baseline_wheel_power_w(v[m], a[m], g[m], p)
        base[m] = battery_power_from_wheel_w(wheel[m], p.drivetrain_efficiency, p.regen_efficiency, p.auxiliary_power_w)
    st = State(
        v=v, a=a, grade_pct=g, temp_c=num("ambient_temp_c"), soc_pct=dequantised_soc_by_trip(num("elapsed_s"), num("soc_pct"), trip_s), heading_deg=num("heading_deg"),
        surface=samples["road_surface"].fill_null("").to_numpy().astype(str), condition=samples["road_condition"].fill_null("").to_numpy().astype(str),
        mass_kg=pv["mass_kg"], cr=pv["rolling_coefficient"], cda_m2=pv["drag_area_m2"], eta_drive=pv["drivetrain_efficiency"], eta_regen=pv["regen_efficiency"],
        wheel_w=wheel, trip=trip_s, altitude_m=num("altitude_smooth_m"), vehicle=veh, elapsed_s=num("elapsed_s"),
        aux_from_table=np.isin(veh, params.filter((pl.col("parameter") == "auxiliary_power_w") & (pl.col("source") == "vehicle_table"))["vehicle_id"].to_numpy()),
    )
    ctx = _context(vp, st)
    p_meas = num("battery_power_w")
    dt_s = num("dt_s")
    batt_s = has_batt[trip_s] & np.isfinite(p_meas)
    untestable = _untestable(st, batt_s)
    dt_fit = np.where(batt_s, dt_s, 0.0)

    # blocks
    elapsed = num("elapsed_s")
    seg = samples["segment_id"].cast(pl.Int64).to_numpy()
    keyb = trip_s.astype(np.int64) * 1_000_000 + seg * 100_000 + np.floor(elapsed / sel.BLOCK_S).astype(np.int64)
    _, of_sample = np.unique(keyb, return_inverse=True)
    nb = int(of_sample.max()) + 1 if of_sample.size else 0
    dur_all = np.bincount(of_sample, weights=dt_s, minlength=nb)
    dur_fit = np.bincount(of_sample, weights=dt_fit, minlength=nb)
    btrip = np.zeros(nb, dtype=np.int64)
    btrip[of_sample] = trip_s
    bhalf = np.zeros(nb, dtype=np.int64)
    bhalf[of_sample] = (np.floor(elapsed / sel.HALF_CHUNK_S).astype(np.int64) % 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        y = np.bincount(of_sample, weights=np.nan_to_num(p_meas - base) * dt_fit, minlength=nb) / dur_fit
    usable_block = (dur_fit >= 0.5 * sel.BLOCK_S) & np.isfinite(y)
    y = np.where(usable_block, y, np.nan)
    bveh = trip_vehicle[btrip]
    blocks = sel.Blocks(y=y, dur=np.where(usable_block, dur_fit, 0.0), trip=btrip, vehicle=bveh, fold=np.where(usable_block, fold_t[btrip], -1), half=bhalf, of_sample=of_sample, dt=dt_s)
    # block means over all samples (for predicting trips without battery data) use the full dt
    blocks_all = sel.Blocks(y=y, dur=dur_all, trip=btrip, vehicle=bveh, fold=blocks.fold, half=bhalf, of_sample=of_sample, dt=dt_s)

    def block_cols(x):
        return blocks_all.mean(x)

    block_mass = block_cols(st.mass_kg[:, None])[:, 0]  # (a block lies within one trip, so one vehicle's mass)

    # Re-fit, jointly with every candidate, the baseline parameters that were identified
    # from data (they may have absorbed the missing physics) or defaulted by `fit` where the
    # data could not separate them; vehicle-table values stand.
    # Identified efficiencies absorb a missing loss or a missing recovery as readily as the
    # constant, rolling and drag do: seed 2's EV03, whose table lacks them, got a drivetrain
    # efficiency of 0.78 from trips with a concealed speed-dependent rolling loss (0.88
    # without), and the found term added on top counted that loss twice (EV03's trips never
    # fitted: -2 % -> +10 %). They enter as relative corrections of the traction and the
    # recovered battery power, and always beside a candidate, never judged alone: absorbed
    # physics shows only next to the term that models it.
    identified = {(r["vehicle_id"], r["parameter"]) for r in params.filter(pl.col("source") != "vehicle_table").to_dicts()}
    base_groups = []
    aux_col: dict[str, tuple[int, float]] = {}  # base group -> (column of its constant aux, identified W)
    for vid in sorted(vp):
        m = (veh == vid).astype(float)
        cols, lo, hi = [], [], []
        for pname, col, bounds in (
            # the constant may fall by no more than it is: no auxiliary draw is negative (the
            # Peugeot set's identified 0 W was re-fitted to -324 W beside a heater candidate)
            ("auxiliary_power_w", m, (-max(float(vp[vid].auxiliary_power_w), 0.0), 3000.0)),
            ("rolling_coefficient", st.drivetrain(st.rolling_w) * m, (-0.5, 1.0)),
            ("drag_area_m2", st.drivetrain(st.aero_w) * m, (-0.5, 1.0)),
            ("drivetrain_efficiency", np.where(st.traction, st.wheel_w / st.eta_drive, 0.0) * m, (-0.3, 0.5)),
            ("regen_efficiency", st.regen_battery_w * m, (-0.5, 0.5)),
        ):
            if (vid, pname) in identified:
                if pname == "auxiliary_power_w":
                    aux_col[f"base:{vid}"] = (len(cols), vp[vid].auxiliary_power_w)
                cols.append(col)
                lo.append(bounds[0])
                hi.append(bounds[1])
        if cols:
            base_groups.append(sel.Group(f"base:{vid}", block_cols(np.column_stack(cols)), np.array(lo), np.array(hi)))
    # Grade from smoothed GPS altitude is attenuated (a smoothing spline flattens the slopes,
    # about 4 % on the project's fleets) and, through the asymmetric drivetrain, that leaves a
    # grade-shaped residual that a mass term (payload) would otherwise take. A fleet-wide
    # scale of the grade term, fitted with every candidate, absorbs it.
    base_groups.append(sel.Group("base:grade_scale", block_cols(st.drivetrain(st.grade_w)[:, None]), np.array([-0.2]), np.array([0.2])))

    n_trips = len(trip_keys)
    e_meas = np.array([r if r is not None else np.nan for r in trips["energy_kwh_measured"].to_list()])
    e_base = np.bincount(trip_s, weights=np.nan_to_num(base) * dt_s, minlength=n_trips) / 3.6e6
    rng = np.random.default_rng(seed + 1)

    def metrics(pred_blocks: np.ndarray) -> dict:
        ok = np.isfinite(pred_blocks)
        corr_e = np.bincount(btrip, weights=np.where(ok, pred_blocks, 0.0) * blocks.dur, minlength=n_trips) / 3.6e6
        e_base_fit = np.bincount(trip_s, weights=np.nan_to_num(base) * dt_fit, minlength=n_trips) / 3.6e6
        pred_e = e_base_fit + corr_e
        use = (fold_t >= 0) & np.isfinite(e_meas) & (np.abs(e_meas) > 1e-6)
        mape = float(np.mean(np.abs(pred_e[use] / e_meas[use] - 1.0)) * 100.0) if use.any() else float("nan")
        r = np.isfinite(y) & ok
        rmse = float(np.sqrt(np.sum((y[r] - pred_blocks[r]) ** 2 * blocks.dur[r]) / np.sum(blocks.dur[r]))) if r.any() else float("nan")
        return {"trip_energy_mape_pct": round(mape, 3), "power_rmse_w": round(rmse, 1)}

    def candidate_groups(term, state: State, threshold, trip_grouping=None):
        Xs = term.columns(state, threshold)
        Xb = block_cols(Xs)
        lo = np.array([b[0] for b in term.bounds])
        hi = np.array([b[1] for b in term.bounds])
        if term.per_trip:
            grouping = btrip if trip_grouping is None else trip_grouping
            Xe, lo_e, hi_e = sel.expand_by(Xb, grouping, lo, hi)
            if term.effect == "payload_mass":
                hi_e = np.maximum(hi_e, _payload_upper_kg(grouping, block_mass))
            return sel.Group(term.effect, Xe, lo_e, hi_e, per_trip=True), Xs
        return by_vehicle_if_chosen(term, sel.Group(term.effect, Xb, lo, hi)), Xs

    # Effects fitted per vehicle (Term.vehicle_specific, chosen on held-out trips in the forward search)
    by_vehicle: set[str] = set()
    fleet_vehicles = tuple(np.unique(bveh).tolist())  # (the order expand_by_vehicle gives them)

    def by_vehicle_if_chosen(term, g):
        return sel.expand_by_vehicle(g, bveh) if term.effect in by_vehicle and g.vehicles is None else g

    profiles: dict[str, tuple[float, float]] = {}
    vehicle_profiles: dict[str, dict[str, tuple[float, float]]] = {}  # per-vehicle thresholds' intervals (ByVehicle)
    profiles2: dict[str, tuple[float, float]] = {}  # the second threshold's (Term.grid2)
    # the thresholds inside the profile intervals, as the term takes them (pairs for two)
    profile_sets: dict[str, list] = {}

    def profile_over(term, current, candidates, rows):
        """(SSE of the fit with the term at each threshold in ``candidates``, in order; columns).

        Per-trip groups in the model (payload, wind: one or two columns per trip) are held at their
        fit without the term: a threshold acts in braking or in the cold, nearly apart from them,
        and a profile refitting 80 wind columns at every grid point cost 22 of a wind fleet's 31 s.
        """
        b_use, y_use, fixed, n_fixed = blocks, y, list(current), 0
        if any(gg.per_trip for gg in current):
            coef0 = sel.fit_groups(current, rows, blocks)
            off = sel.column_offsets(current)
            held = [i for i, gg in enumerate(current) if gg.per_trip]
            y_use = y - sum(current[i].X @ coef0[off[i] : off[i + 1]] for i in held)
            b_use = replace(blocks, y=y_use)
            fixed = [gg for gg in current if not gg.per_trip]
            n_fixed = sum(current[i].X.shape[1] for i in held)
        sses = []
        for th in candidates:
            grp, _ = candidate_groups(term, st, th)
            groups = [*fixed, grp]
            coef = sel.fit_groups(groups, rows, b_use)
            X = np.hstack([gg.X for gg in groups])
            sses.append(float(np.sum((y_use[rows] - X[rows] @ coef) ** 2 * blocks.dur[rows])))
        return sses, X.shape[1] + n_fixed

    def profile_interval(grid, sses, limit):
        """The grid values whose SSE is within ``limit``, widened by one grid step either side."""
        inside = [t for t, v in zip(grid, sses, strict=True) if v <= limit]
        # the grid's resolution bounds what the profile can say: one step either side (a
        # quantised covariate, e.g. SOC logged in 0.5 % steps, gives every threshold up to
        # the next logged value the same columns)
        grid = list(grid)
        i, j = grid.index(min(inside)), grid.index(max(inside))
        step_lo = grid[i] - grid[i - 1] if i > 0 else (grid[1] - grid[0] if len(grid) > 1 else 0.0)
        step_hi = grid[j + 1] - grid[j] if j + 1 < len(grid) else (grid[-1] - grid[-2] if len(grid) > 1 else 0.0)
        return (min(inside) - step_lo, max(inside) + step_hi)

    def best_vehicle_thresholds(term, current, rows, record: bool, start):
        """``best_threshold`` of a per-vehicle-threshold term (``Term.fleet_term`` set): a ``ByVehicle``."""
        # one threshold per vehicle: from the fleet-wide best, each vehicle's profiled in turn with
        # the others held, until a pass moves none (their columns share no block, but they share
        # the term's coefficient: from a fleet-wide 7 kW cap, one pass left the first vehicle there)
        # The rest of the model is held at its fit without the term, as profile_over holds per-trip
        # terms (refitting it at each of 4 vehicles x 35 caps x passes took 12 s a round under load),
        # and each vehicle's block columns at each threshold are computed once.
        # A vehicle whose data are explained as well without the limit (within chi2(1, 95 %) of its
        # best, as the profile intervals) has none (None): a vehicle that never asks for more than
        # its cap would otherwise get the grid value that fits its noise best.
        # ``start``: the thresholds to start from (re-profiling); else the fleet-wide best.
        in_rows = set(bveh[rows].tolist())
        fitted_vehicles = [vid for vid in fleet_vehicles if vid in in_rows]
        unfitted = tuple(vid for vid in fleet_vehicles if vid not in fitted_vehicles)
        if start is None:
            t0 = best_threshold(term.fleet_term, current, record=False)
            start = ByVehicle(tuple((vid, t0) for vid in fleet_vehicles), unfitted)
        held_y = y - (np.hstack([gg.X for gg in current]) @ sel.fit_groups(current, rows, blocks) if current else 0.0)
        held = replace(blocks, y=held_y)
        lo = np.array([b[0] for b in term.bounds])
        hi = np.array([b[1] for b in term.bounds])
        mine = {vid: (bveh == vid)[:, None] for vid in fleet_vehicles}
        at = {t: block_cols(term.fleet_term.columns(st, t)) for t in term.grid}

        def sse(th_c):
            parts = [at[t] * mine[vid] for vid, t in th_c.values if t is not None]
            if not parts:
                return float(np.sum(held_y[rows] ** 2 * blocks.dur[rows]))
            X = sum(parts)
            c = sel.fit_groups([sel.Group(term.effect, X, lo, hi)], rows, held)
            return float(np.sum((held_y[rows] - X[rows] @ c) ** 2 * blocks.dur[rows]))

        grp0, _ = candidate_groups(term, st, start)
        deff = sel.design_effect([*current, grp0], rows, blocks)
        n_eff = max(rows.size - sum(gg.X.shape[1] for gg in current) - len(term.names), 1)
        th = start
        spans = {}
        for _pass in range(4):
            before_pass = th
            for vid in fitted_vehicles:
                candidates = [th.replaced(vid, t) for t in term.grid]
                sses = [sse(c) for c in candidates]
                best = int(np.argmin(sses))
                limit = sses[best] * (1.0 + 3.84 * deff / n_eff)
                none_sse = sse(th.replaced(vid, None))
                th = th.replaced(vid, None) if none_sse <= limit else candidates[best]
                spans[vid] = None if none_sse <= limit else profile_interval(term.grid, sses, limit)
            if th == before_pass:
                break
        if record:  # each vehicle's interval, from the last pass (the others at their final values)
            vehicle_profiles[term.effect] = {vid: span for vid, span in spans.items() if span is not None}
        return th

    def best_threshold(term, current, record: bool = True, start=None):
        """The term's threshold at the smallest SSE beside ``current``; with ``record``, its profile
        interval (and the thresholds inside it) go to ``profiles`` / ``profiles2`` / ``profile_sets``,
        which the report states: a trial re-profiling (``reprofiled``) leaves them as they are."""
        if not term.grid:
            return None
        rows = np.flatnonzero(np.isfinite(y) & (blocks.fold >= 0))
        if term.fleet_term is not None:
            return best_vehicle_thresholds(term, current, rows, record, start)
        if not term.grid2:
            grid = list(term.grid)
            sses, k = profile_over(term, current, grid, rows)
            best = grid[int(np.argmin(sses))]  # the first of equal minima
            taken = list(grid)
        else:
            # Two thresholds (heating below, cooling above): heating with cooling a typical 6 K
            # higher, then cooling given heating, then (if cooling moved) heating given cooling.
            first, _ = profile_over(term, current, [(h, h + 6.0) for h in term.grid], rows)
            h = term.grid[int(np.argmin(first))]
            grid2 = [c for c in term.grid2 if c > h]
            sses2, _ = profile_over(term, current, [(h, c) for c in grid2], rows)
            c = grid2[int(np.argmin(sses2))]
            # The typical offset stands unless the data reject it: the onset of cooling rests on
            # the few warm trips, and their block power is mostly noise. (A threshold picked by
            # the smallest SSE alone, in sample or held out, fitted that noise on a foreign fleet
            # and made its trips never fitted worse.)
            grp_c, _ = candidate_groups(term, st, (h, c))
            k2 = sum(gg.X.shape[1] for gg in (*current, grp_c))
            deff2 = sel.design_effect([*current, grp_c], rows, blocks)
            if (h + 6.0) in grid2 and sses2[grid2.index(h + 6.0)] <= min(sses2) * (1.0 + 3.84 * deff2 / max(rows.size - k2, 1)):
                c = h + 6.0
            if c == h + 6.0:  # nothing moved: the first profile stands
                grid, sses, best, k = list(term.grid), first, (h, c), k2
                taken = [(t, t + 6.0) for t in grid]
            else:
                grid = [t for t in term.grid if t < c]
                taken = [(t, c) for t in grid]
                sses, k = profile_over(term, current, taken, rows)
                best = (grid[int(np.argmin(sses))], c)
        if not record:
            return best
        best_sse = min(sses)
        # Profile interval: thresholds whose SSE lies within chi2(1, 95 %) of the best, with the
        # residual variance per unit weight estimated at the best. Blocks of one trip share
        # their grade and filter errors, so the variance is inflated by the design effect of
        # the term's coefficient (trip-clustered over naive variance, at least 1).
        n_eff = max(rows.size - k, 1)
        grp_best, _ = candidate_groups(term, st, best)
        deff = sel.design_effect([*current, grp_best], rows, blocks)
        limit = best_sse * (1.0 + 3.84 * deff / n_eff)
        profiles[term.effect] = profile_interval(grid, sses, limit)
        profile_sets[term.effect] = _ends_and_middle([t for t, v in zip(taken, sses, strict=True) if v <= limit])
        if term.grid2:
            limit2 = min(sses2) * (1.0 + 3.84 * deff / n_eff)
            profiles2[term.effect] = profile_interval(grid2, sses2, limit2)
            profile_sets[term.effect] += _ends_and_middle([(best[0], c2) for c2, v in zip(grid2, sses2, strict=True) if v <= limit2])
        return best

    def pseudo_trips():
        # blocks regrouped into pseudo-trips of 5-minute chunks drawn from different trips of a vehicle
        chunk = np.floor(np.bincount(of_sample, weights=elapsed, minlength=nb) / np.maximum(np.bincount(of_sample, minlength=nb), 1) / 300.0).astype(np.int64)
        unit = btrip * 10_000 + chunk
        mapping = {}
        for vid in np.unique(bveh):
            us = np.unique(unit[bveh == vid])
            n_t = len(np.unique(btrip[bveh == vid]))
            labels = rng.permutation(np.arange(us.size) % max(n_t, 1))
            base_code = int(np.flatnonzero(trip_vehicle == vid)[0])
            for u, lab in zip(us, labels, strict=True):
                mapping[u] = base_code + int(lab)
        return np.array([mapping[u] for u in unit])

    def acting_trips(term, th) -> np.ndarray:
        """Per trip code: the term acts on at least one of its samples (the trips its p is taken over)."""
        act = term.active(st, th) if term.active else np.ones(st.v.size, bool)
        return np.bincount(st.trip, weights=act.astype(float), minlength=n_trips) > 0

    def null_group(term, th):
        """The term with its own covariate scrambled (terms.py ``null_kind``), a fresh draw per call.

        Free to be absent (lower bounds at most 0): a term whose physics sets a floor (a cutoff
        loses at least half the recovery below it) would otherwise force its null to do harm, and
        a harmful null is no comparison."""
        if term.per_trip:
            g = candidate_groups(term, st, th, trip_grouping=pseudo_trips())[0]
        elif term.null_field == "columns":
            g = by_vehicle_if_chosen(term, _shifted_columns_group(term, st, th, rng, block_cols))
        else:
            g = candidate_groups(term, _scramble(st, term.null_field, term.null_kind, rng), th)[0]
        return g if (g.lo <= 0.0).all() else replace(g, lo=np.minimum(g.lo, 0.0))

    def reprofiled(beside: list, keep: bool = False) -> list[tuple[int, object, object]]:
        """The accepted threshold terms re-profiled beside ``beside`` (the model without them): (index in
        ``accepted``, threshold, group) for each whose threshold moves. With ``keep`` False the profile
        intervals stay those of the model as it is (a trial must not overwrite them)."""
        moved = []
        for i, item in enumerate(accepted):
            term_a, th_a, grp_a = item[0], item[1], item[2]
            if not term_a.grid:
                continue
            th_new = best_threshold(term_a, [gg for gg in beside if gg is not grp_a], record=keep, start=th_a if isinstance(th_a, ByVehicle) else None)
            if th_new != th_a:
                moved.append((i, th_new, candidate_groups(term_a, st, th_new)[0]))
        return moved

    def with_moved(groups: list, moved) -> list:
        """``groups`` with the accepted groups of ``moved`` (see ``reprofiled``) replaced by their re-profiled ones."""
        swap = {id(accepted[i][2]): g_new for i, _, g_new in moved}
        return [swap.get(id(gg), gg) for gg in groups]

    def apply_moved(moved) -> None:
        nonlocal current, moved_any
        moved_any = moved_any or bool(moved)
        current = with_moved(current, moved)
        for i, th_new, g_new in moved:
            log.info("%-24s re-profiled beside the other findings: threshold %s -> %s", accepted[i][0].effect, accepted[i][1], th_new)
            accepted[i] = (accepted[i][0], th_new, g_new, *accepted[i][3:])

    n_fitted_trips = int((fold_t >= 0).sum())
    # vehicles with enough fitted trips for a coefficient of their own to be judged on held-out ones
    fitted_per_vehicle = Counter(trip_vehicle[fold_t >= 0].tolist())
    n_vehicles_fitted = sum(1 for n in fitted_per_vehicle.values() if n >= 3)

    def per_vehicle_kept(term, form: str, before, after, after_v, acting) -> bool:
        """The rule for a per-vehicle form (coefficients or thresholds) against the fleet-wide one.

        It must predict held-out trips better by the margin, consistently (signed-rank p), and
        hardware that differs by vehicle still has what the vehicles share: a term whose fleet-wide
        form explains less than half of what its vehicle-to-vehicle spread adds stands in for some
        other per-vehicle error (an outside fleet's regen caps of 21 to 86 kW: a per-vehicle copper
        loss with no fleet-wide part, 0.1 % against 2.8 %, took the place of the rotational inertia
        that was there). Both gains are shares of the error before the term."""
        gain_v, p_v = sel.gain_pct(after, after_v), sel.p_value(after, after_v, acting)
        gain_fleet = sel.gain_pct(before, after)
        spread = sel.gain_pct(before, after_v) - gain_fleet
        log.info("%-24s %s: held-out gain over the fleet-wide form %.2f %%  p %.1e (fleet-wide alone %.2f %%, the spread adds %.2f %%)", term.effect, form, gain_v, p_v, gain_fleet, spread)
        return gain_v > sel.MIN_MARGIN_PCT and p_v < sel.MAX_P and gain_fleet >= PER_VEHICLE_SHARED_FACTOR * spread
    current = list(base_groups)
    moved_any = False  # an accepted threshold was re-profiled: its evidence is measured again at the end
    sc_folds = sel.score(current, blocks, "folds", n_trips)
    # The grade scale stays only where it earns its place on held-out trips: on clean logs the
    # slopes are hardly flattened, and a scale fitted anyway moved hilly trips by 2-6 % (an
    # outside 10 Hz fleet without noise: baseline MAPE 0.29 %, with the scale 1.11 %).
    no_scale = [gg for gg in current if gg.name != "base:grade_scale"]
    sc_no_scale = sel.score(no_scale, blocks, "folds", n_trips)
    base_model_metrics, no_scale_metrics = metrics(sc_folds.pred), metrics(sc_no_scale.pred)
    if sel.gain_pct(sc_no_scale, sc_folds) < sel.MIN_MARGIN_PCT or base_model_metrics["trip_energy_mape_pct"] > no_scale_metrics["trip_energy_mape_pct"]:
        log.info("grade scale left out: held-out gain %.2f %%", sel.gain_pct(sc_no_scale, sc_folds))
        current, sc_folds, base_model_metrics = no_scale, sc_no_scale, no_scale_metrics
    empty_metrics = metrics(sel.heldout_predictions([], blocks, "folds"))
    # The baseline as stored by `fit` (trip_predictions, model 'baseline', out of fold), so the
    # report's "before" is the figure anyone can check with SQL; its power RMSE is the plain
    # baseline's on 10 s means (the stored rows hold trip energies only).
    e_stored = np.array([r if r is not None else np.nan for r in trips["baseline_kwh_stored"].to_list()])
    use_b = (fold_t >= 0) & np.isfinite(e_meas) & (np.abs(e_meas) > 1e-6)
    if use_b.any() and np.isfinite(e_stored[use_b]).all():
        baseline_metrics = {"trip_energy_mape_pct": round(float(np.mean(np.abs(e_stored[use_b] / e_meas[use_b] - 1.0)) * 100.0), 3), "power_rmse_w": empty_metrics["power_rmse_w"]}
    else:
        e_stored, baseline_metrics = None, empty_metrics
    log.info("stored baseline %s, empty model %s, base model %s", baseline_metrics, empty_metrics, base_model_metrics)
    findings: list[Finding] = []
    accepted: list[tuple] = []  # (term, threshold, group, gain, null gain, p, alternatives, before, after)
    remaining = list(TERMS)
    results, eligible, n_active_trips = [], [], {}
    energy_rejected: dict[str, tuple] = {}  # effect -> (result, MAPE before, after): see ENERGY_CHECK_P
    offset_rejected: dict[str, tuple] = {}  # effect -> (result, W added, residual there, residual standing): see _cutoff_is_an_offset
    absorbed_alternatives: dict[str, set] = {}  # finding -> confusable candidates it left nothing to add
    def judged_against(term):
        """The held-out scheme a candidate is judged on, and the current model's score on it."""
        scheme = _scheme_for(term, current)
        return scheme, sc_halves if scheme == "halves" else sc_folds

    block_v = block_cols(st.v[:, None])[:, 0]  # (standing blocks: see _heater_absent_at_standstill)
    standstill_evidence: dict[str, tuple[float, float]] = {}  # finding -> (heater W at standstill, residual W there)
    for _step in range(MAX_FINDINGS):
        results = []
        energy_rejected.clear()  # only the last round's rejections stand: earlier ones were judged beside a model since changed
        offset_rejected.clear()
        sc_halves = sel.score(current, blocks, "halves", n_trips)
        for term in remaining:
            by_vehicle.discard(term.effect)
            th = best_threshold(term, current)
            grp, _ = candidate_groups(term, st, th)
            scheme, before = judged_against(term)
            after = sel.score([*current, grp], blocks, scheme, n_trips)
            if term.vehicle_specific and n_vehicles_fitted >= 2:
                # The same term fitted per vehicle, kept where it predicts held-out trips better than
                # one fleet-wide term, consistently over the trips (signed-rank p): an outside fleet's
                # midibus drew 3.2 times the cars' heater power and 2-4 times their powertrain losses,
                # which no fleet-wide term fits, and a fleet-wide heater at the 24 degC end of its grid
                # took their place.
                by_vehicle.add(term.effect)
                th_v = best_threshold(term, current, record=False)
                grp_v, _ = candidate_groups(term, st, th_v)
                after_v = sel.score([*current, grp_v], blocks, scheme, n_trips)
                if per_vehicle_kept(term, "per vehicle", before, after, after_v, acting_trips(term, th_v)):
                    if term.grid:
                        best_threshold(term, current)  # its profile interval, as the report states it
                    th, grp, after = th_v, grp_v, after_v
                else:
                    by_vehicle.discard(term.effect)
            gain = sel.gain_pct(before, after)
            gain_null = sel.gain_pct(before, sel.score([*current, null_group(term, th)], blocks, scheme, n_trips))
            if term.vehicle_thresholds and n_vehicles_fitted >= 2 and gain - max(gain_null, 0.0) > sel.MIN_MARGIN_PCT:
                # One threshold per vehicle, kept by the rule of the per-vehicle coefficients above: an
                # outside fleet's regen caps were 21 kW on the city car and 86 on the midibus, which one
                # fleet-wide cap (53 kW) fits on neither. Tried only where the fleet-wide threshold
                # beats its null: a limit nobody has is not made one per vehicle.
                term_v = with_vehicle_thresholds(term)
                th_v = best_threshold(term_v, current)
                grp_v, _ = candidate_groups(term_v, st, th_v)
                after_v = sel.score([*current, grp_v], blocks, scheme, n_trips)
                if per_vehicle_kept(term, f"threshold per vehicle ({th_v})", before, after, after_v, acting_trips(term_v, th_v)):
                    profiles.pop(term.effect, None)  # (the fleet-wide threshold's interval: per vehicle there is none)
                    profile_sets.pop(term.effect, None)
                    term, th, grp, after = term_v, th_v, grp_v, after_v
                    gain = sel.gain_pct(before, after)
                    gain_null = sel.gain_pct(before, sel.score([*current, null_group(term, th)], blocks, scheme, n_trips))
            # significance over the trips where the term acts at all
            active_trips = acting_trips(term, th)
            pval = sel.p_value(before, after, active_trips)
            n_active_trips[term.effect] = int((active_trips & (fold_t >= 0)).sum())
            results.append((term, th, grp, after, gain, gain_null, pval))
            log.info("%-24s gain %6.2f %%  null %6.2f %%  p %.1e  threshold %s", term.effect, gain, gain_null, pval, th)
        eligible = [r for r in results if sel.accepted(r[4], r[5], r[6], per_trip=r[0].per_trip)]
        # A candidate may look weak because an accepted threshold term took its share at a threshold
        # chosen without it: a heater profiled beside a missing idle loss ran "on" at every
        # temperature (heating below 24, cooling above 24.5 degC) and left the powertrain loss at
        # p 0.013 (or just behind a rolling_speed that took its speed part). Every candidate that
        # beats its null is judged again with the accepted thresholds re-profiled beside it, and its
        # null beside them re-profiled the same way; where that passes the rule, it stands.
        moved_for: dict[str, list] = {}
        if any(item[0].grid for item in accepted):
            for k, r in enumerate(results):
                term, th, grp, after, gain, gain_null, pval = r
                if gain - max(gain_null, 0.0) <= sel.MIN_MARGIN_PCT:
                    continue
                moved = reprofiled([*current, grp])
                if not moved:
                    continue
                scheme, before = judged_against(term)
                after2 = sel.score(with_moved([*current, grp], moved), blocks, scheme, n_trips)
                null_g = null_group(term, th)
                # (the null re-profiled beside itself may land worse than without: it is never taken below the plain null)
                null2 = max(gain_null, sel.gain_pct(before, sel.score(with_moved([*current, null_g], reprofiled([*current, null_g])), blocks, scheme, n_trips)))
                gain2 = sel.gain_pct(before, after2)
                p2 = sel.p_value(before, after2, acting_trips(term, th))
                log.info("%-24s beside re-profiled thresholds: gain %6.2f %%  null %6.2f %%  p %.1e", term.effect, gain2, null2, p2)
                if sel.accepted(gain2, null2, p2, per_trip=term.per_trip):
                    if r in eligible:
                        eligible.remove(r)
                    results[k] = (term, th, grp, after2, gain2, null2, p2)
                    eligible.append(results[k])
                    moved_for[term.effect] = moved
        # A candidate acting on fewer than FEW_TRIPS trips cannot reach MAX_P in a signed-rank
        # test whatever its size (3 trips: p >= 0.125). Then the null itself decides: the gain
        # must beat each of PERMUTATIONS fresh nulls by the same margin and factor (permutation
        # p = 1 / (PERMUTATIONS + 1)) and explain at least FEW_TRIPS_MIN_GAIN_PCT. Only in a
        # fleet of FEW_TRIPS battery trips or more: scrambling 4 trips has only 9 distinct
        # derangements, so 49 draws would not be 49 nulls. Tried only where it would lead the
        # round, as it is costly.
        best_gain = max((r[4] for r in eligible), default=-np.inf)
        for k, r in sorted(enumerate(results), key=lambda kr: -kr[1][4]):
            term, th, grp, after, gain, gain_null, pval = r
            if gain <= best_gain:
                break
            # (Letting a candidate on many trips with 0.01 <= p < 0.05 pass by the same test of
            # fresh nulls was tried: it took an outside fleet's air density, but also a spurious
            # payload and regen power cap beside a 10 Hz heater, and was not kept.)
            if r in eligible or n_active_trips[term.effect] >= FEW_TRIPS or n_fitted_trips < FEW_TRIPS or gain < FEW_TRIPS_MIN_GAIN_PCT or not sel.accepted(gain, gain_null, 0.0, per_trip=term.per_trip):
                continue
            scheme, before = judged_against(term)
            nulls = [gain_null]
            while len(nulls) <= PERMUTATIONS and sel.accepted(gain, max(nulls), 0.0, per_trip=term.per_trip):
                nulls.append(sel.gain_pct(before, sel.score([*current, null_group(term, th)], blocks, scheme, n_trips)))  # stops at the first null it fails to beat
            log.info("%-24s on %d trips: best of %d nulls %.2f %%", term.effect, n_active_trips[term.effect], len(nulls), max(nulls))
            if sel.accepted(gain, max(nulls), 0.0, per_trip=term.per_trip):
                results[k] = (term, th, grp, after, gain, max(nulls), 1.0 / (len(nulls) + 1))
                eligible.append(results[k])
                break
        if not eligible:
            break
        # Eligible means it beats its own null. Among those, the ones whose evidence (p over trips)
        # is within EVIDENCE_FACTOR of the strongest count as equally sure, and of them the one
        # that explains most (gain over its null) goes first. By p alone, a regen cutoff acting on
        # every trip (p 1.9e-7) led a heater that explained twice as much but acts only outside
        # the comfort band (p 8.3e-7; an outside fleet), and p saturates at 2^-n on n trips; by
        # gain over null alone, a rolling-surface term took part of a powertrain loss first
        # (matrix, seed 2).
        p_best = min(r[6] for r in eligible)
        eligible.sort(key=lambda r: (r[6] > EVIDENCE_FACTOR * p_best, -(r[4] - max(r[5], 0.0)), r[6]))
        # (before the pinned-heater and energy rules below, which may still move the pair's winner back)
        _confusable_tie(eligible, judged_against, metrics, EVIDENCE_FACTOR * p_best)
        _plausible_first(eligible, current, np.flatnonzero(np.isfinite(y) & (blocks.fold >= 0)), blocks)
        for r in [r for r in eligible if r[0].effect == "regen_low_speed_cutoff"]:
            offset = _cutoff_is_an_offset(r, judged_against, blocks, block_v)
            if offset is not None:
                eligible.remove(r)
                offset_rejected[r[0].effect] = (r, *offset)
        if not eligible:
            break
        standstill = _heater_absent_at_standstill(eligible, judged_against, blocks, block_v)
        if standstill is not None:
            standstill_evidence["rolling_temperature"] = standstill
        # A cabin heated up to the warmest onset searched is no heater: HVAC at 22-24 degC ambient is
        # small, and a heating "load" that grows linearly all the way up there is a constant or a cold
        # loss standing in (an outside fleet's per-vehicle idle losses and cold rolling resistance: a
        # heater at 24 degC took them in the first round, and a rolling_speed the rest). Such a heater
        # goes behind every other eligible candidate: it is judged again in the next round, beside them.
        pinned = [r for r in eligible if r[0].effect == "auxiliary_load" and isinstance(r[1], tuple) and r[1][0] >= r[0].grid[-1]]
        if pinned and len(eligible) > len(pinned):
            log.info("auxiliary_load heating onset at the top of its grid (%s): taken after the other candidates", pinned[0][1])
            eligible = [r for r in eligible if r not in pinned] + pinned
        # Marginal evidence must not cost trip energy (see ENERGY_CHECK_P).
        for r in list(eligible):
            if r[6] < ENERGY_CHECK_P:
                break
            m_before, m_after = metrics(judged_against(r[0])[1].pred), metrics(r[3].pred)
            if not m_after["trip_energy_mape_pct"] > m_before["trip_energy_mape_pct"]:  # (a NaN MAPE decides nothing)
                break
            log.info("%-24s p %.1e only, and held-out trip MAPE %.2f -> %.2f %%: not accepted", r[0].effect, r[6], m_before["trip_energy_mape_pct"], m_after["trip_energy_mape_pct"])
            eligible.remove(r)
            energy_rejected[r[0].effect] = (r, m_before["trip_energy_mape_pct"], m_after["trip_energy_mape_pct"])
        if not eligible:
            break
        term, th, grp, after, gain, gain_null, pval = eligible[0]
        alternatives = [r[0].effect for r in eligible[1:] if _rival(term, gain, r, standstill_evidence)]
        # A confusable rival that explains as much and beats its null as clearly, but fails only
        # on consistency over trips, is not told apart either: a trial's one-van heater fleet (8
        # trips, 3 cold) named rolling_temperature at a permutation p of 0.02 over the 5 trips it
        # acts on, while the heater gained 12.6 % (null -13.1 %) against its 10.0 % at p 0.09.
        alternatives += [
            r[0].effect for r in results
            if r not in eligible and not r[0].per_trip and r[4] - max(r[5], 0.0) > sel.MIN_MARGIN_PCT and _rival(term, gain, r, standstill_evidence)
        ]
        apply_moved(moved_for.get(term.effect, []))
        current = [*current, grp]
        # the thresholds accepted before are re-profiled beside the new finding, so that the next
        # round's "before" is each at its best with everything found so far
        apply_moved(reprofiled(current, keep=True))
        sc_folds = sel.score(current, blocks, "folds", n_trips)
        # A fleet-wide confusable candidate that beat its null in this round and has nothing left to
        # add beside a per-trip term taken is not told apart from that term's level common to every
        # trip, however much less it explained alone: a per-trip payload takes a fleet's rotational
        # inertia whole (the same acceleration power in every trip; payloads 55-85 kg high on
        # 1.3-2.4 t cars with a mass factor of 1.04 concealed beside them). (Between two fleet-wide
        # terms, one absorbing the other is the data telling them apart: a heater leaves a
        # rolling_temperature nothing, but not the other way round, as it runs at a standstill.)
        now = {"folds": sc_folds}  # the model as it is now, per scheme (sc_halves is the round's, from before the finding)
        for r in eligible[1:] if term.per_trip else []:
            if r[0].per_trip or r[0].effect in alternatives or frozenset({term.effect, r[0].effect}) not in CONFUSABLE:
                continue
            scheme_r = _scheme_for(r[0], current)
            if scheme_r not in now:
                now[scheme_r] = sel.score(current, blocks, scheme_r, n_trips)
            if sel.gain_pct(now[scheme_r], sel.score([*current, r[2]], blocks, scheme_r, n_trips)) < sel.MIN_MARGIN_PCT:
                alternatives.append(r[0].effect)
                absorbed_alternatives.setdefault(term.effect, set()).add(r[0].effect)
        # (before / after are filled in rank order once the set is settled, below)
        accepted.append((term, th, grp, gain, gain_null, pval, alternatives, None, None))
        remaining = [t for t in remaining if t.effect != term.effect]

    # backward pass: drop a term the others made redundant
    changed, dropped_any = True, False
    first_effect = accepted[0][0].effect if accepted else None  # accepted against the base alone
    dropped: list[dict] = []  # for the report's "not accepted": taken by the forward search, then dropped
    # per vehicle: it stands for each vehicle's table regen efficiency being off, which is a vehicle's
    regen_scale = sel.expand_by_vehicle(sel.Group("base:regen_scale", block_cols(st.regen_battery_w[:, None]), np.array([-0.3]), np.array([0.3])), bveh)
    while changed and accepted:
        changed = False
        scheme = _scheme(current)  # both sides judged alike, or a per-trip term would look useless
        full = sel.score(current, blocks, scheme, n_trips)
        full_scaled = None  # the model beside a regen scale per vehicle, scored once a regen limit asks
        # the model without each term, and its score: shared by both tests below
        leave_out = [(w, sel.score(w, blocks, scheme, n_trips)) for w in ([gg for gg in current if gg is not item[2]] for item in accepted)]
        for i, item in enumerate(accepted):
            without, sc = leave_out[i]
            if sel.gain_pct(sc, full) < sel.MIN_MARGIN_PCT:
                log.info("backward pass: %s made redundant", item[0].effect)
                dropped.append(_dropped_entry(item, sel.gain_pct(sc, full), None, "accepted at first, then made redundant by the other findings"))
                accepted.pop(i)
                current = without
                changed = dropped_any = True
                break
        if changed:
            continue
        # Each term must still pass the forward rule (margin, p, trip energy) as if it had been
        # added last: a flexible term taken first on the strength of its p over trips, then mostly
        # replaced by the effect it stood in for, keeps a sliver of SSE above the margin but is no
        # longer consistent across trips (0.5 Hz rolling_speed fleet: powertrain_loss 16.4 % first,
        # 0.14 % beside rolling_speed at p 0.23). Few-trip terms passed by permutation are exempt:
        # their p cannot reach MAX_P.
        weakest = None
        for i, item in enumerate(accepted):
            term, th = item[0], item[1]
            if n_active_trips.get(term.effect, FEW_TRIPS) < FEW_TRIPS:
                continue
            if len(accepted) == 1 and term.effect == first_effect and term.effect not in REGEN_LIMITS:
                continue  # alone, "as if last" is the forward test it passed: a fresh null would only redraw it
            without, sc = leave_out[i]
            gain = sel.gain_pct(sc, full)
            null = sel.gain_pct(sc, sel.score([*without, null_group(term, th)], blocks, scheme, n_trips))
            pval = sel.p_value(sc, full, acting_trips(term, th))
            log.info("backward pass: %-24s as if last: gain %.2f %%  null %.2f %%  p %.1e", term.effect, gain, null, pval)
            # The margin over the null and p, not the null factor: a winter fleet's heater (every trip
            # cold, so the trip-scrambled null keeps most of the load) passed only beside a
            # rolling_temperature the pass then found redundant, 73.4 % against 64.7 %: 8.7 points
            # of margin, below 1.25 x the null.
            why = ""
            if term.effect in REGEN_LIMITS:
                # A regen limit must also beat its null beside a scale of each vehicle's recovery:
                # where the baseline recovers a few % too much at every speed (an outside
                # generator: 5-10 %), a 24 km/h "cutoff" losing 28 % of it took a slice of that.
                if full_scaled is None:
                    full_scaled = sel.score([*current, regen_scale], blocks, scheme, n_trips)
                sc_s = sel.score([*without, regen_scale], blocks, scheme, n_trips)
                gain_s = sel.gain_pct(sc_s, full_scaled)
                null_s = sel.gain_pct(sc_s, sel.score([*without, regen_scale, null_group(term, th)], blocks, scheme, n_trips))
                log.info("backward pass: %-24s beside a regen scale: gain %.2f %%  null %.2f %%", term.effect, gain_s, null_s)
                if gain_s - max(null_s, 0.0) <= sel.MIN_MARGIN_PCT:
                    why = (
                        f"accepted at first, but a scale of each vehicle's regenerated power explains it as well (beside it: gain {gain_s:.2f} % against {null_s:.2f} % for its null): "
                        "these data cannot tell this limit from a regen efficiency a few % off the vehicle's; braking at low speed more often (city stop-and-go) would"
                    )
            if why:
                pass  # the first rule that fails names the reason
            elif gain - max(null, 0.0) <= sel.MIN_MARGIN_PCT:
                why = "accepted at first, then no longer beat its null beside the other findings"
            elif pval >= sel.MAX_P:
                why = f"accepted at first, then no longer consistent across trips beside the other findings (p = {pval:.3g}, needs < {sel.MAX_P:g})"
            elif pval >= ENERGY_CHECK_P:
                m_without, m_with = metrics(sc.pred)["trip_energy_mape_pct"], metrics(full.pred)["trip_energy_mape_pct"]
                if m_with > m_without:
                    why = f"accepted at first, then, at p = {pval:.2g} only, made the held-out trip energies worse beside the other findings (MAPE {m_without:.2f} -> {m_with:.2f} %)"
            if why and (weakest is None or gain - max(null, 0.0) < weakest[1]):
                weakest = (i, gain - max(null, 0.0), gain, null, why)
        if weakest is not None:
            item = accepted.pop(weakest[0])
            dropped.append(_dropped_entry(item, weakest[2], weakest[3], weakest[4]))
            log.info("backward pass: %s dropped: %s", item[0].effect, weakest[4])
            current = [gg for gg in current if gg is not item[2]]
            changed = dropped_any = True
    if dropped_any:  # the thresholds at their best beside the findings that stay
        apply_moved(reprofiled(current, keep=True))
    sc_folds = sel.score(current, blocks, _scheme(current), n_trips)
    refit_kept = True
    if accepted:
        current, sc_folds, refit_kept = _beat_the_stored_baseline(current, sc_folds, accepted, dropped, blocks, n_trips, metrics)
    # Rank = explains most: by what the final model loses on held-out trips without the term,
    # not by the order the greedy search took them in (a rolling-surface term accepted before
    # the powertrain loss it partly stood in for would otherwise stay first: matrix, seed 2).
    # "Most" is of the energy mismatch, the trip-energy error, and the power error breaks ties:
    # a regen cap acts in a few hard brakes whose 10 s power errors are large, so on power alone
    # it ranked above a cold-weather rolling loss that held five times the residual energy
    # (a trial's seed 12: trip MAPE 5.2 -> 4.1 % for the cap, 4.1 -> 0.7 % for the rolling loss).
    if len(accepted) > 1:
        final_mape = metrics(sc_folds.pred)["trip_energy_mape_pct"]

        def loss_without(item):
            without = [gg for gg in current if gg is not item[2]]
            sc_w = sel.score(without, blocks, _scheme(current), n_trips)
            return (round(metrics(sc_w.pred)["trip_energy_mape_pct"] - final_mape, 2), sel.gain_pct(sc_w, sc_folds))
        accepted.sort(key=loss_without, reverse=True)
    # Before and after of each surviving finding, in rank order, once the backward pass has
    # settled the set: a term it dropped must not stay in the numbers of those ranked after it
    # (a finding's after is the fit with it and every finding above it; the last one's is the final).
    # When the backward pass dropped a term, the evidence of those accepted after it was measured
    # beside it, and when an accepted threshold was re-profiled, its own evidence was measured at the
    # old one: it is measured again in rank order, each finding against the ones above it (a
    # few-trip term keeps its permutation p, which a signed-rank test cannot reach).
    prefix = [gg for gg in current if gg.name.startswith("base:")]
    by_vehicle_of: dict[int, dict] = {}  # id(group) -> the finding's held-out gain vehicle by vehicle
    scored: dict[tuple, sel.Score] = {}

    def score_of(groups: list, scheme: str) -> sel.Score:
        # each (model, scheme) scored once: a finding's "after" is the next one's "before", and
        # a fleet-wide term's own scheme is the model's (5 held-out fits a score)
        key = (tuple(id(gg) for gg in groups), scheme)
        if key not in scored:
            scored[key] = sel.score(groups, blocks, scheme, n_trips)
        return scored[key]

    for i, item in enumerate(accepted):
        before_i = baseline_metrics if i == 0 else metrics(score_of(prefix, _scheme(prefix)).pred)
        term, th = item[0], item[1]
        scheme = _scheme_for(term, prefix)
        sc_b, sc_a = score_of(prefix, scheme), score_of([*prefix, item[2]], scheme)
        by_vehicle_of[id(item[2])] = gain_by_vehicle(sc_b, sc_a, trip_vehicle)
        if dropped_any or moved_any:
            few = n_active_trips.get(term.effect, FEW_TRIPS) < FEW_TRIPS  # keeps its permutation null and p
            null = item[4] if few else sel.gain_pct(sc_b, sel.score([*prefix, null_group(term, th)], blocks, scheme, n_trips))
            pval = item[5] if few else sel.p_value(sc_b, sc_a, acting_trips(term, th))
            item = (term, th, item[2], sel.gain_pct(sc_b, sc_a), null, pval, *item[6:])
        prefix = [*prefix, item[2]]
        accepted[i] = (*item[:7], before_i, metrics(score_of(prefix, _scheme(prefix)).pred))

    # final coefficients on every battery block
    rows = np.flatnonzero(np.isfinite(y) & (blocks.fold >= 0))
    coef_all = sel.fit_groups(current, rows, blocks) if (rows.size and current) else np.zeros(0)
    offsets = sel.column_offsets(current)
    coef_of = {id(gg): coef_all[offsets[i] : offsets[i + 1]] for i, gg in enumerate(current)}
    # A trip never fitted (no battery data) gets, for a per-trip unknown, the mean of its
    # vehicle's estimated trips, or the fleet's (Term.unseen_trip_mean): the best guess short
    # of knowing its payload or wind.
    coef_pred = coef_all.copy()
    fitted_trip = np.bincount(btrip[rows], minlength=n_trips) > 0 if rows.size else np.zeros(n_trips, bool)
    term_of = {id(item[2]): item[0] for item in accepted}
    for i, gg in enumerate(current):
        if gg.vehicles is not None and rows.size:
            # a vehicle with no battery trip has no coefficient of its own: the median of the fitted
            # vehicles' (not their time-weighted mean, which the one vehicle that differs dominates:
            # a 3x heater pulled a car's trips never fitted from 2.5 to 10.8 % MAPE)
            nv = len(gg.vehicles)
            c = coef_pred[offsets[i] : offsets[i + 1]].reshape(nv, -1)
            empty = _empty_columns(gg.X, rows).reshape(nv, -1)
            fallback = np.array([np.median(c[~empty[:, j], j]) if (~empty[:, j]).any() else 0.0 for j in range(c.shape[1])])
            coef_pred[offsets[i] : offsets[i + 1]] = np.where(empty, fallback[None, :], c).ravel()
        if not gg.per_trip:
            continue
        trips_in = np.unique(btrip)
        k = gg.X.shape[1] // trips_in.size
        c = coef_pred[offsets[i] : offsets[i + 1]].reshape(trips_in.size, k)
        by_fleet = id(gg) in term_of and term_of[id(gg)].unseen_trip_mean == "fleet"
        vehicles_of = np.array(["fleet" if by_fleet else trip_vehicle[t] for t in trips_in])
        for vid in np.unique(vehicles_of):
            mine = vehicles_of == vid
            known_rows = mine & fitted_trip[trips_in]
            if known_rows.any():
                c[mine & ~fitted_trip[trips_in]] = c[known_rows].mean(axis=0)
        coef_pred[offsets[i] : offsets[i + 1]] = c.ravel()

    # 95 % intervals of the linear coefficients: standard errors from OLS (statsmodels) on the
    # final blocks, clustered by trip (blocks of a trip share grade and filter errors), around
    # the bounded estimates that the report states
    coef_ci = {}
    if current and rows.size:
        se = sel.clustered_se(current, rows, blocks)
        if se is not None:
            ci = np.column_stack([coef_all - 1.96 * se, coef_all + 1.96 * se])
            for i, gg in enumerate(current):
                coef_ci[id(gg)] = ci[offsets[i] : offsets[i + 1]]

    not_new = {item[0].effect for item in accepted} | {m["effect"] for m in dropped}
    energy_misses = [_energy_miss_entry(r, mb, ma) for eff, (r, mb, ma) in energy_rejected.items() if eff not in not_new]
    energy_misses += [_offset_miss_entry(*v) for eff, v in offset_rejected.items() if eff not in not_new]
    listed = {m["effect"] for m in dropped + energy_misses}
    near_misses = dropped + energy_misses + [m for m in _near_misses(results if not eligible else [], current, rows, blocks, ctx, n_active_trips, aux_col) if m["effect"] not in listed]

    X_all = np.hstack([gg.X for gg in current]) if current else np.zeros((nb, 0))
    findings = []
    total_abs = float(np.nansum(np.abs(np.nan_to_num(y)) * blocks.dur))
    found_effects = {item[0].effect for item in accepted}
    for rank, (term, th, grp, gain, gain_null, pval, alternatives, before_m, after_m) in enumerate(accepted, start=1):
        # a rival accepted later beside this finding was told apart from it after all
        alternatives = [a for a in alternatives if a not in found_effects]
        c = c_group = coef_of[id(grp)]  # c: the term's k coefficients (a per-vehicle group's pooled); c_group: the group's own
        intervals = {}
        if term.per_trip:
            params_ = _per_trip_parameters(term, c, btrip, blocks, st, trip_keys, of_sample, block_cols)
            if term.effect == "payload_mass" and rows.size:  # (not the wind: see _per_trip_intervals)
                intervals = _per_trip_intervals(term, c, _per_trip_variances(grp, rows, y[rows] - X_all[rows] @ coef_all, blocks), trip_keys, grp.hi)
        else:
            c, ci_group = sel.pooled_coefficients(grp, c_group, rows, blocks, coef_ci.get(id(grp)))
            names = dict(zip(term.names, c.tolist(), strict=True))
            params_ = term.parameters(names, th, ctx)
            # a column with no fitted data (no battery trip warmer than the cooling onset, say)
            # leaves its coefficient at 0 by default, not by measurement: its parameters are null
            unsupported = _pooled_empty(grp, rows)
            unknown = _unidentified_parameters(term, th, [n for n, u in zip(term.names, unsupported, strict=True) if u])
            if term.effect == "auxiliary_load":
                params_ |= _constant_aux(current, [coef_of[id(gg)] for gg in current], aux_col)
            if grp.vehicles is not None:
                params_ |= _by_vehicle_parameters(term, c_group, grp, th, ctx, rows)
            for name_p in unknown:
                params_[name_p] = None
            onset_unknown = _unidentified_thresholds(term, unknown)
            for name_p in onset_unknown:
                params_[name_p] = None
            intervals = {}
            ci = ci_group
            if ci is not None:
                ci = np.where(unsupported[:, None], c[:, None], ci)  # a null parameter has no interval to give
                ci = _clip_to_bounds(term, ci)
            if ci is not None and np.isfinite(ci).all():
                spans = _parameter_spans(term, ci, th, ctx, params_)
                # A threshold is itself uncertain (its profile interval): the coefficients'
                # intervals at the chosen threshold alone are conditional on it and missed the
                # truth where slope and onset trade off (an outside fleet's cooling: onset 26.5
                # vs 24 degC, slope +50 %). The union over the thresholds inside the profile
                # interval, each refitted with the rest of the model, is stated instead.
                for th_alt in profile_sets.get(term.effect, []):
                    if th_alt == th:
                        continue
                    alt = _refit_at_threshold(term, th_alt, grp, current, rows, blocks, st, candidate_groups, unsupported)
                    if alt is None:
                        continue
                    c_alt, ci_alt = alt
                    ci_alt = _clip_to_bounds(term, ci_alt)
                    p_alt = term.parameters(dict(zip(term.names, c_alt.tolist(), strict=True)), th_alt, ctx)
                    for name_p, (lo_v, hi_v) in _parameter_spans(term, ci_alt, th_alt, ctx, p_alt).items():
                        if name_p in spans and name_p not in unknown:
                            spans[name_p] = (min(spans[name_p][0], lo_v), max(spans[name_p][1], hi_v))
                for name_p, (lo_v, hi_v) in spans.items():
                    val = params_[name_p]
                    if name_p in term.assumed_rel_95:
                        extra = abs(val) * term.assumed_rel_95[name_p]
                        lo_v, hi_v = val - np.hypot(val - lo_v, extra), val + np.hypot(hi_v - val, extra)
                    intervals[name_p] = [float(f"{lo_v:.4g}"), float(f"{hi_v:.4g}")]
            if isinstance(th, ByVehicle) and vehicle_profiles.get(term.effect):
                intervals[f"{term.threshold_name}_by_vehicle"] = {vid: [float(lo_v), float(hi_v)] for vid, (lo_v, hi_v) in vehicle_profiles[term.effect].items() if vid not in th.unfitted}
            if term.threshold_name and term.effect in profiles and term.threshold_name not in onset_unknown:
                intervals[term.threshold_name] = [float(profiles[term.effect][0]), float(profiles[term.effect][1])]
            if term.threshold2_name and term.effect in profiles2 and term.threshold2_name not in onset_unknown:
                intervals[term.threshold2_name] = [float(profiles2[term.effect][0]), float(profiles2[term.effect][1])]
            if term.effect == "auxiliary_load":
                _add_total_aux(params_, intervals)
        active_s = term.active(st, th) if term.active else np.ones(st.v.size, bool)
        active_b = np.bincount(of_sample, weights=active_s.astype(float) * dt_s, minlength=nb) > 0
        share = float(np.nansum(np.abs(np.nan_to_num(y)) * blocks.dur * active_b) / total_abs * 100.0) if total_abs > 0 else 0.0
        contrib = grp.X @ c_group
        trip_contrib = np.bincount(btrip, weights=np.abs(np.nan_to_num(contrib)) * blocks.dur, minlength=n_trips)
        top = [trip_keys[i] for i in np.argsort(-trip_contrib)[: min(10, int((trip_contrib > 0.05 * trip_contrib.max()).sum()) if trip_contrib.max() > 0 else 0)]]
        explanation = term.explanation(params_) if not term.per_trip else term.explanation({})
        if not term.per_trip and unknown:
            explanation += "; " + _unidentified_note(term, th, unknown, st.temp_c[batt_s])
        if not term.per_trip:
            # A coefficient held at a bound other than "absent" (0) says the term's shape does not
            # fit this data well: its parameters then describe the bound, not the car.
            at_bound = _at_bound(term, c)
            if grp.vehicles is not None:  # (and a vehicle's own coefficient at a bound, which the pooled figure hides)
                at_bound += [note for vid, row in zip(grp.vehicles, c_group.reshape(len(grp.vehicles), -1), strict=True) for note in _at_bound(term, row, f" of {vid}")]
            if at_bound:
                explanation += f"; {', '.join(at_bound)}: read its parameters with care"
            if edge := _grid_edge_note(term, th, skip=onset_unknown):
                explanation += f"; {edge}"
            if wide := _wide_threshold_note(term, profiles.get(term.effect)):
                explanation += f"; {wide}"
            if grp.vehicles is not None:
                explanation += "; " + _by_vehicle_note(term, params_)
        else:
            # the same for a per-trip unknown, counted over the trips it was fitted on
            k = len(term.names)
            per = c.reshape(-1, k) if c.size % k == 0 else np.zeros((0, k))
            caps = [b_ for (lo_b, hi_b) in term.bounds for b_ in (lo_b, hi_b) if b_ != 0.0]
            n_cap = int(np.any([np.isclose(per, b_, rtol=1e-6, atol=1e-9) for b_ in caps], axis=0).any(axis=1).sum()) if caps and per.size else 0
            if n_cap:
                explanation += f"; on {n_cap} of {per.shape[0]} trips an estimate sits at the term's bound ({', '.join(f'{b_:g}' for b_ in sorted(set(caps)))}): the term may be standing in for something else there"
        absorbed = [a for a in alternatives if a in absorbed_alternatives.get(term.effect, set())]
        close = [a for a in alternatives if a not in absorbed]
        if close:
            explanation += f"; the data cannot tell it apart from {', '.join(close)}, which explains the residual almost as well"
        if term.effect in standstill_evidence:
            heater_w, resid_w = standstill_evidence[term.effect]
            explanation += (
                f"; not a cabin heater, which the moving samples alone could not rule out: where the vehicle stands, a heater would add "
                f"{heater_w:.0f} W and the residual there is {resid_w:.0f} W"
            )
        for alt in absorbed:
            explanation += "; " + ABSORBED_TEXT.get((term.effect, alt), "the data cannot tell it apart from {alt}: beside it, {alt} has nothing left to add").format(alt=alt)
        # Accepted on the held-out power fit; say so where the trip energies do not follow.
        if after_m["trip_energy_mape_pct"] > before_m["trip_energy_mape_pct"] + 0.05:
            explanation += (
                f"; it improves the held-out power fit (RMSE {before_m['power_rmse_w']:.0f} -> {after_m['power_rmse_w']:.0f} W)"
                f" but not the trip energies (MAPE {before_m['trip_energy_mape_pct']:.2f} -> {after_m['trip_energy_mape_pct']:.2f} %)"
            )
        by_vehicle = by_vehicle_of.get(id(grp), {})
        if carried := _carried_by_note(by_vehicle, grp.vehicles is not None):
            explanation += "; " + carried
        findings.append(
            Finding(
                effect=term.effect, rank=rank, explanation=explanation, parameters=_round(params_), intervals=intervals,
                share_pct=round(share, 1), where=_where(term, th, params_), trips=top, before=before_m, after=after_m,
                null_gain_pct=round(gain_null, 2), gain_pct=round(gain, 2), p_value=float(f"{pval:.3g}"), alternatives=alternatives,
                by_vehicle=by_vehicle,
            )
        )

    final_metrics = metrics(sc_folds.pred)
    inertia_item = next((item for item in accepted if item[0].effect == "rotational_inertia"), None)
    inertia_finding = next((f for f in findings if f.effect == "rotational_inertia"), None)
    mass_noted = inertia_item is not None and inertia_finding is not None and _note_curb_mass_alternative(
        inertia_finding, inertia_item[2], current, st, blocks, block_cols, sc_folds, n_trips, bveh
    )
    moving_dt = dt_s[np.isfinite(dt_s) & (dt_s > 0) & (v > 0.5)]
    moving_v = v[np.isfinite(v) & (v > 0.5)]
    _note_mass_signature(findings, float(np.median(moving_dt)) if moving_dt.size else 1.0, float(moving_v.mean()) if moving_v.size else 10.0, mass_noted)

    # unexplained: structure left that no catalogue term accounts for
    from pipeline.diagnose.unexplained import FEATURES as UFEATURES
    from pipeline.diagnose.unexplained import find_unexplained

    Xu = block_cols(np.column_stack([num(c) for c in UFEATURES]))
    remaining = y - np.nan_to_num(sc_folds.pred)
    un = find_unexplained(Xu, UFEATURES, remaining, blocks, n_trips, seed)
    from pipeline.diagnose.locate import residual_locations

    # "after" is the diagnosed model's residual: with no finding that is the baseline itself (oof
    # still holds the base re-fit, which only serves to judge candidates fairly)
    oof = sc_folds.pred
    found = bool(findings)  # catalogue findings: `unexplained` below models nothing
    after_corr = oof[of_sample] if found else np.zeros(samples.height)
    locations = residual_locations(samples, p_meas - base, dt_fit, sc_pred_samples=after_corr, of_sample=of_sample, blocks_dur=blocks.dur)
    if un is not None:
        corr = ", ".join(f"{k} (r = {v:+.2f})" for k, v in un["correlates_with"].items())
        resid_trip = np.bincount(btrip, weights=np.abs(np.nan_to_num(remaining)) * blocks.dur, minlength=n_trips)
        top = [trip_keys[i] for i in np.argsort(-resid_trip)[:5] if resid_trip[i] > 0]
        findings.append(
            Finding(
                effect="unexplained", rank=len(findings) + 1,
                explanation=f"residual structure that no catalogue effect explains remains; it correlates with {corr or 'none of the logged conditions'}" + _unexplained_hint(un["correlates_with"]),
                parameters={"correlates_with": un["correlates_with"]}, intervals={}, share_pct=round(un["gain_pct"], 1),
                where=_remaining_where(locations), trips=top,
                before=final_metrics if found else baseline_metrics, after=final_metrics if found else baseline_metrics,
                null_gain_pct=round(un["null_gain_pct"], 2), gain_pct=round(un["gain_pct"], 2), p_value=float(f"{un['p_value']:.3g}"),
            )
        )
    # predictions: out of fold for battery trips, final coefficients for trips without battery data
    corr_all_no_trip = X_all @ coef_pred if current else np.zeros(nb)  # per-trip unknowns at their vehicle's (or the fleet's) mean
    e_oof = np.bincount(btrip, weights=np.where(np.isfinite(oof), oof, 0.0) * blocks.dur, minlength=n_trips) / 3.6e6
    e_full = np.bincount(btrip, weights=corr_all_no_trip * dur_all, minlength=n_trips) / 3.6e6
    e_base_fit = np.bincount(trip_s, weights=np.nan_to_num(base) * dt_fit, minlength=n_trips) / 3.6e6
    trip_rows = []
    for i in range(len(trip_keys)):
        vid, tid = str(trip_vehicle[i]), trip_ids[i]
        measured = None if not np.isfinite(e_meas[i]) else float(e_meas[i])
        # With no finding the diagnosed model is the baseline itself: the base re-fit
        # only exists to judge candidates fairly, not to change the prediction.
        if fold_t[i] >= 0:
            pred_b = float(e_base_fit[i])
            pred_d = float(e_base_fit[i] + e_oof[i])
        else:
            pred_b = float(e_base[i])
            pred_d = float(e_base[i] + e_full[i])
        if not found:  # nothing added: the diagnosed model is the stored baseline itself
            pred_d = float(e_stored[i]) if e_stored is not None and np.isfinite(e_stored[i]) else pred_b
        trip_rows.append({"vehicle_id": vid, "trip_id": tid, "model": "diagnosed", "energy_kwh_measured": measured, "energy_kwh_predicted": pred_d, "heldout": True})
        trip_rows.append({"vehicle_id": vid, "trip_id": tid, "model": "baseline", "energy_kwh_measured": measured, "energy_kwh_predicted": pred_b, "heldout": True})

    # Per-sample diagnosed power: the baseline plus the findings' correction of the sample's
    # block, exactly the terms summed into the trip energies above, so it integrates to the
    # trip's 'diagnosed' energy (battery trips over the samples with measured power, dt_fit;
    # the others over every sample, dt_s).
    corr_block = np.zeros(nb)
    if found:
        corr_block = np.where(fold_t[btrip] >= 0, np.where(np.isfinite(oof) & (blocks.dur > 0), oof, 0.0), corr_all_no_trip)
    sample_power = pl.DataFrame({
        "vehicle_id": samples["vehicle_id"], "trip_id": samples["trip_id"], "sample_index": samples["sample_index"],
        "power_diagnosed_w": base + corr_block[of_sample],
    })

    return Diagnosis(
        dataset=dataset or ingested_from, n_trips=n_trips, baseline=baseline_metrics if not found else findings[0].before, findings=findings,
        final=final_metrics if found else baseline_metrics, locations=locations, trip_rows=trip_rows, sample_power=sample_power,
        near_misses=near_misses, parameter_sources=_parameter_sources(params), fit_id=fit_id, refit_identified=refit_kept,
        untestable=untestable,
    )


def _parameter_sources(params: pl.DataFrame) -> dict[str, list[str]]:
    """Per vehicle, its parameters not from the vehicle table: ``name value (source)``."""
    if params.is_empty():
        return {}
    out: dict[str, list[str]] = {}
    for r in params.filter(pl.col("source") != "vehicle_table").sort("vehicle_id", "parameter").iter_rows(named=True):
        # identified at a bound: the baseline could not explain the data with a physical value, and
        # an effect of the same shape may be inside it (said, as `fit` says it)
        at_bound = f"{r['parameter']} stopped at its bound" in (r.get("warnings") or "")
        out.setdefault(r["vehicle_id"], []).append(f"{r['parameter']} {_plain(r['value'])} ({r['source']}{', at its bound' if at_bound else ''})")
    return out


def _plain(x: float) -> str:
    """A value as a person reads it: 4 significant digits, and 0 for what is zero but for rounding (1.6e-13 W)."""
    return "0" if abs(x) < 1e-9 else f"{x:.4g}"


def _trip_bounds(trip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop index of each run of one trip code (samples are in trip order)."""
    starts = np.flatnonzero(np.r_[True, trip[1:] != trip[:-1]])
    return starts, np.r_[starts[1:], trip.size]


def _roll_within_trips(x: np.ndarray, trip: np.ndarray, rng) -> np.ndarray:
    """``x`` (per sample, 1-D or rows of a matrix) circularly shifted inside each trip by a
    random 20-80 % of the trip's length; trips of 5 samples or fewer are left as they are."""
    out = np.array(x, copy=True)
    for a, b in zip(*_trip_bounds(trip), strict=True):
        n = b - a
        if n > 5:
            out[a:b] = np.roll(out[a:b], int(rng.integers(n // 5, n - n // 5)), axis=0)
    return out


def _shifted_columns_group(term, st: State, th, rng, block_cols):
    """Null of a term whose columns mix several covariates: the columns themselves,
    circularly shifted in time within each trip (same values, same sign, no alignment)."""
    Xs = _roll_within_trips((term.null_columns or term.columns)(st, th), st.trip, rng)
    lo = np.array([bb[0] for bb in term.bounds])
    hi = np.array([bb[1] for bb in term.bounds])
    return sel.Group(term.effect, block_cols(Xs), lo, hi)


def _context(vp: dict[str, VehicleParameters], st: State) -> dict:
    """Fleet figures the terms' parameters are stated at: mean aux power and Cr, median altitude."""
    z = st.altitude_m[np.isfinite(st.altitude_m)] if st.altitude_m is not None else np.zeros(0)
    return {
        "aux_w": float(np.mean([p.auxiliary_power_w for p in vp.values()])) if vp else 0.0,
        # the fleet mean above is no vehicle's load where they differ (an outside fleet: 900 / 350 / 500 W)
        "aux_w_by_vehicle": {vid: float(p.auxiliary_power_w) for vid, p in sorted(vp.items())},
        "cr": float(np.mean([p.rolling_coefficient for p in vp.values()])) if vp else 0.0,
        "cr_by_vehicle": {vid: float(p.rolling_coefficient) for vid, p in sorted(vp.items())},
        "altitude_m": float(np.median(z)) if z.size else 0.0,
    }


def gain_by_vehicle(before: sel.Score, after: sel.Score, trip_vehicle: np.ndarray) -> dict:
    """Per vehicle, a finding's held-out gain on its trips: % of its own squared error, and its share of the fleet's gain [%].

    The fleet's squared error is a sum over vehicles, and one vehicle's 10 s power error can be
    several times another's (an outside fleet's 13 t city bus, about 7 kW, beside a car's 1-2
    kW): a fleet-wide term is then accepted on what it does for that vehicle. These figures say
    so. Empty for a one-vehicle fleet; a vehicle with no held-out battery trip is left out.

    >>> s = lambda t: sel.Score(float(t.sum()), np.asarray(t, float), np.zeros(0))
    >>> gain_by_vehicle(s(np.array([100.0, 100.0, 4.0])), s(np.array([60.0, 80.0, 4.0])), np.array(["bus", "bus", "car"]))
    {'bus': {'improvement_pct': 30.0, 'share_of_improvement_pct': 100.0}, 'car': {'improvement_pct': 0.0, 'share_of_improvement_pct': 0.0}}
    """
    vehicles = np.unique(trip_vehicle)
    if vehicles.size < 2:
        return {}
    total = before.sse - after.sse
    out = {}
    for vid in vehicles.tolist():
        mine = trip_vehicle == vid
        b, a = float(before.trip_sse[mine].sum()), float(after.trip_sse[mine].sum())
        if b <= 0:
            continue
        out[vid] = {"improvement_pct": round(100.0 * (b - a) / b, 2), "share_of_improvement_pct": round(100.0 * (b - a) / total, 1) if total > 0 else None}
    return out


CARRIED_BY_SHARE_PCT = 80.0
"""A finding whose held-out gain comes this much from one vehicle says so (``_carried_by_note``)."""
OWN_GAIN_NONE_PCT = 0.5
"""A vehicle whose own squared error the finding cuts by less than this shows no sign of it."""


def _carried_by_note(by_vehicle: dict, per_vehicle: bool) -> str:
    """The sentence for a fleet-wide finding that rests on one vehicle, naming those that show nothing of it.

    A per-vehicle term has its own coefficients for every vehicle (``_by_vehicle_note`` speaks
    for them); a fleet-wide one gives every vehicle the parameters fitted mostly on one.
    """
    if per_vehicle or len(by_vehicle) < 2:
        return ""
    top, fig = max(by_vehicle.items(), key=lambda kv: kv[1]["share_of_improvement_pct"] or 0.0)
    if (fig["share_of_improvement_pct"] or 0.0) < CARRIED_BY_SHARE_PCT:
        return ""
    quiet = [vid for vid, f in by_vehicle.items() if vid != top and f["improvement_pct"] < OWN_GAIN_NONE_PCT]
    text = f"{fig['share_of_improvement_pct']:.0f} % of the held-out gain is on {top}'s trips ({fig['improvement_pct']:.1f} % of its own error)"
    if quiet:
        text += f"; on {', '.join(quiet)} it improves the held-out error by under {OWN_GAIN_NONE_PCT:g} %, so the parameters are {top}'s and the data do not show whether {'these vehicles share' if len(quiet) > 1 else 'that vehicle shares'} them"
    return text


def _scheme(groups) -> str:
    """Held-out scheme for a model: folds by trip, or alternating halves of every trip when the
    model has per-trip unknowns (payload, wind), which no fit can know for an unseen trip."""
    return "halves" if any(g.per_trip for g in groups) else "folds"


def _scheme_for(term, groups) -> str:
    """The scheme a term is judged on beside ``groups``: halves for a per-trip term or a model with one."""
    return "halves" if term.per_trip else _scheme(groups)




# Effects that act through a logged signal: without it, their terms are constant or empty.
NEEDS_SIGNAL = (
    ("ambient_temp_c", ("auxiliary_load", "rolling_temperature", "air_density"), lambda st: np.isfinite(st.temp_c)),
    ("road_surface", ("rolling_surface",), lambda st: st.surface != ""),
    ("road_condition", ("wheel_slip",), lambda st: st.condition != ""),
    ("soc_pct", ("regen_soc_limit",), lambda st: np.isfinite(st.soc_pct)),
)


def _untestable(st: State, battery: np.ndarray) -> list[str]:
    """The effects whose signal no sample with battery data logs: "not found" would say nothing of them.

    A trial blanked the ambient temperature of a fleet with a 1.5 kW heater below 10 degC:
    trips 17-26 % over their prediction, and the report said nothing was missing.
    """
    out = []
    for column, effects, logged in NEEDS_SIGNAL:
        if battery.any() and not (logged(st) & battery).any():
            names = ", ".join(f"`{e}`" for e in effects)
            out.append(f"{names}: no sample with battery data logs `{column}`, so the data cannot show {'them' if len(effects) > 1 else 'it'}")
    return out


def _rival(term, gain: float, r, standstill_evidence: dict) -> bool:
    """Candidate result ``r`` is confusable with the finding ``term`` and explains almost as much (``gain``)."""
    return (
        frozenset({term.effect, r[0].effect}) in CONFUSABLE and r[4] > 0.85 * gain
        and not (term.effect in standstill_evidence and r[0].effect == "auxiliary_load")  # told apart where the vehicle stands
    )


def _beat_the_stored_baseline(current: list, sc_final, accepted: list, dropped: list, blocks, n_trips: int, metrics) -> tuple[list, object, bool]:
    """The findings must improve on the baseline as stored, not only on the base model.

    Each candidate is judged beside the base model, which re-fits the parameters
    identified from the data; where that re-fit itself loses on held-out trips,
    a finding could gain on the base model and still leave the diagnosed model
    worse than the stored baseline (a trial: a regen cutoff accepted at p 0.005,
    held-out MAPE 1.70 -> 1.74 %, power RMSE 2218 -> 2226 W). The findings then
    stand without the re-fit if they beat the stored baseline so; else none is
    established, each said as a near miss. Mutates ``accepted`` and ``dropped``;
    the flag says whether the re-fit stays.
    """
    scheme = _scheme(current)  # (the base groups are never per trip: the same without them)
    sc_empty = sel.score([], blocks, scheme, n_trips)
    gain = sel.gain_pct(sc_empty, sc_final)
    if gain > sel.MIN_MARGIN_PCT:
        return current, sc_final, True
    no_base = [gg for gg in current if not gg.name.startswith("base:")]
    sc_no_base = sel.score(no_base, blocks, scheme, n_trips)
    gain_no_base = sel.gain_pct(sc_empty, sc_no_base)
    log.info("findings beside the re-fitted identified parameters: held-out gain over the stored baseline %.2f %%; without the re-fit %.2f %%", gain, gain_no_base)
    if gain_no_base > sel.MIN_MARGIN_PCT:
        return no_base, sc_no_base, False
    before, after = metrics(sc_empty.pred), metrics(sc_final.pred)
    why = (
        f"beat its null beside the re-fitted parameters identified from the data, but the model with it did not improve on the stored baseline on held-out trips "
        f"(MAPE {before['trip_energy_mape_pct']:.2f} -> {after['trip_energy_mape_pct']:.2f} %, power RMSE {before['power_rmse_w']:.0f} -> {after['power_rmse_w']:.0f} W; "
        f"without the re-fit: gain {gain_no_base:.2f} %)"
    )
    for item in accepted:
        dropped.append(_dropped_entry(item, item[3], item[4], why))
    accepted.clear()
    base = [gg for gg in current if gg.name.startswith("base:")]
    return base, sel.score(base, blocks, "folds", n_trips), True


def _dropped_entry(item, gain: float, null: float | None, why: str) -> dict:
    """A near-miss entry for a term the backward pass dropped: its figures beside the others
    (``null`` None: a term made redundant, whose null was not measured)."""
    edge = _grid_edge_note(item[0], item[1])
    return {
        "effect": item[0].effect, "improvement_pct": round(gain, 2), "null_improvement_pct": None if null is None else round(null, 2),
        "p_value": None, "why_not": why + (f"; {edge}" if edge else ""), "parameters_if_accepted": {},
    }


def _offset_miss_entry(result, added_w: float, resid_w: float, standing_w: float) -> dict:
    """A near-miss entry for a regen cutoff whose residual is there at a standstill too (``_cutoff_is_an_offset``)."""
    return _rejected_entry(
        result,
        f"the residual it would take on braking below {result[1]:g} km/h ({resid_w:.0f} W where it adds {added_w:.0f} W) is there where the same trips stand too "
        f"({standing_w:.0f} W): an offset the model still misses (a load, a heater), not lost regeneration",
    )


def _rejected_entry(result, why: str) -> dict:
    """A near-miss entry for a candidate a rule of the round turned away, with its threshold."""
    term, th, _grp, _after, gain, gain_null, pval = result
    return {
        "effect": term.effect, "improvement_pct": round(gain, 2), "null_improvement_pct": round(gain_null, 2), "p_value": float(f"{pval:.3g}"),
        "why_not": why, "parameters_if_accepted": {term.threshold_name: th} if term.threshold_name and isinstance(th, float) else {},
    }


CUTOFF_BRAKING_SHARE = 0.5
"""Of what a regen cutoff adds on its braking blocks, at least this much must be residual there beyond
the residual where the same trips stand."""


def _cutoff_is_an_offset(result, judged_against, blocks, block_v: np.ndarray) -> tuple[float, float, float] | None:
    """(W added, residual there, residual standing) when a regen cutoff candidate takes an offset, else None.

    Lost regeneration below a speed shows only where the vehicle brakes below it; an offset the
    model still misses (a heater drawing more on one vehicle than the fleet-wide term gives) is
    there in every phase, where the vehicle stands too. On the blocks where the candidate adds
    power (held-out: its prediction less the model's without it) the residual of the model
    without it must exceed the standing residual of the same trips by ``CUTOFF_BRAKING_SHARE`` of
    what it adds, over at least ``HEATER_STANDSTILL_MIN_S`` of standing on three trips. An outside
    fleet's midibus, whose heater drew twice the fleet's: the cutoff added 1131 W on its blocks,
    the residual there was 688 W and 591 W where the same trips stood (a false 18 km/h cutoff);
    true cutoffs on four fleets: 473-2026 W there against 6-49 W standing.
    """
    added, resid, ok = _added_and_residual(result, judged_against, blocks)
    act = ok & (added > 50.0)
    if not act.any():
        return None
    stand = ok & (block_v < STANDING_BLOCK_MPS) & np.isin(blocks.trip, np.unique(blocks.trip[act]))
    if blocks.dur[stand].sum() < HEATER_STANDSTILL_MIN_S or np.unique(blocks.trip[stand]).size < 3:
        return None
    added_w = float(np.average(added[act], weights=blocks.dur[act]))
    resid_w = float(np.average(resid[act], weights=blocks.dur[act]))
    standing_w = float(np.average(resid[stand], weights=blocks.dur[stand]))
    log.info("%-24s adds %.0f W on its blocks; the residual there is %.0f W, %.0f W where its trips stand", result[0].effect, added_w, resid_w, standing_w)
    if resid_w - standing_w < CUTOFF_BRAKING_SHARE * added_w:
        return added_w, resid_w, standing_w
    return None


def _energy_miss_entry(result, mape_before: float, mape_after: float) -> dict:
    """A near-miss entry for a candidate the trip-energy check (ENERGY_CHECK_P) turned away."""
    edge = _grid_edge_note(result[0], result[1])
    return _rejected_entry(
        result,
        f"beats its null at p = {result[6]:.2g} only, and would make the held-out trip energies worse (MAPE {mape_before:.2f} -> {mape_after:.2f} %)" + (f"; {edge}" if edge else ""),
    )


def _near_misses(results, current, rows, blocks, ctx: dict, n_active: dict, aux_col: dict, top: int = 3) -> list[dict]:
    """The last round's candidates that beat their null but failed the acceptance rule, best first.

    Small data sets (a handful of trips) cannot reach the trip-level
    significance the rule asks for however large the gain; the report then
    says which effects came closest, why they were not accepted and what
    their parameters would be, instead of either guessing or staying silent.
    """
    out = []
    for term, th, grp, _after, gain, gain_null, pval in sorted(results, key=lambda r: r[4], reverse=True):
        null = max(gain_null, 0.0)
        n_trips_acting = n_active.get(term.effect, 0)
        # listed only where more trips could decide: few trips, or nearly significant already
        if gain - null <= sel.MIN_MARGIN_PCT or gain <= sel.NULL_FACTOR * null or not (n_trips_acting < NEAR_MISS_FEW_TRIPS or pval < 0.05):
            continue
        reasons = []
        if pval >= sel.MAX_P:
            reasons.append(f"p = {pval:.3g} over the {n_trips_acting} battery trips where it acts (needs < {sel.MAX_P:g})")
        if edge := _grid_edge_note(term, th):
            reasons.append(edge)
        params_ = {}
        if not term.per_trip and rows.size:
            coef_all = sel.fit_groups([*current, grp], rows, blocks)
            coef, _ = sel.pooled_coefficients(grp, coef_all[-grp.X.shape[1] :], rows, blocks)
            params_ = term.parameters(dict(zip(term.names, coef.tolist(), strict=True)), th, ctx)
            if term.effect == "auxiliary_load":
                offsets = sel.column_offsets(current)
                params_ |= _constant_aux(current, [coef_all[offsets[i] : offsets[i + 1]] for i in range(len(current))], aux_col)
                _add_total_aux(params_, {})
            params_ = _round(params_)
        out.append({"effect": term.effect, "improvement_pct": round(gain, 2), "null_improvement_pct": round(gain_null, 2), "p_value": float(f"{pval:.3g}"), "why_not": "; ".join(reasons) or "not accepted", "parameters_if_accepted": params_})
        if len(out) >= top:
            break
    return out


def _unexplained_hint(correlates: dict[str, float]) -> str:
    """What the strongest correlate of what is left points at, where the catalogue says.

    Grade first: the residual following the road grade is the signature of GPS altitude
    errors (catalogue `grade_bias`, which has no term of its own here). An outside fleet with
    2.5 m of altitude noise left r = -0.3 with grade after its heater, and without the hint the
    reader was pointed at nothing.
    """
    if not correlates:
        return ""
    top, r = max(correlates.items(), key=lambda kv: abs(kv[1]))
    if top == "grade_pct" and abs(r) >= 0.1:
        return (
            "; a residual that follows the road grade is the signature of GPS altitude errors (`grade_bias`: grade from noisy or"
            " drifting altitude, most in hills and where fixes were lost), which no term here models"
        )
    return ""


def _grid_edge_note(term, th, skip: tuple[str, ...] | list[str] = ()) -> str:
    """A note when a profiled threshold is the first or last of its grid: a bound, not an estimate
    (a near miss's 5 kW regen cap on an outside fleet, at the foot of its 5-100 kW grid, read as a value).

    ``skip``: thresholds reported as null (an onset no data supports), which need no note. The
    second threshold (cooling) is searched above the first only, so its lowest is the first above.
    """
    if not term.grid or th is None:
        return ""
    if isinstance(th, ByVehicle):
        at = [f"{vid} {t:g}" for vid, t in th.measured().items() if t in (term.grid[0], term.grid[-1])]  # (not a vehicle with no battery trip: it keeps the fleet-wide start)
        return f"{term.threshold_name} at an end of the values searched ({term.grid[0]:g} to {term.grid[-1]:g}) for {', '.join(at)}: a bound of the search, not an estimate" if at else ""
    notes = []
    first = th[0] if isinstance(th, tuple) else th
    grid2 = tuple(c for c in term.grid2 if c > first) if isinstance(th, tuple) else ()
    for name, grid, value in ((term.threshold_name, term.grid, first), (term.threshold2_name, grid2, th[1] if isinstance(th, tuple) else None)):
        if name in skip:
            continue
        if grid and value is not None and value in (grid[0], grid[-1]):
            end = "lowest" if value == grid[0] else "highest"
            notes.append(f"{name} = {value:g} is the {end} value searched ({grid[0]:g} to {grid[-1]:g}): a bound of the search, not an estimate")
    return "; ".join(notes)


def _wide_threshold_note(term, span: tuple[float, float] | None) -> str:
    """A note when a threshold's profile interval covers more than half its grid (an outside
    0.5 Hz fleet's cutoff: 9.0 km/h, interval 3.5 to 25.5 of the 4-25 km/h searched)."""
    if not span or not term.grid or span[1] - span[0] <= 0.5 * (term.grid[-1] - term.grid[0]):
        return ""
    return f"the data hardly place `{term.threshold_name}`: its interval {span[0]:g} to {span[1]:g} spans most of the range searched"


def _ends_and_middle(values: list) -> list:
    """The first, middle and last of ``values``: where a coefficient that trades off against a
    threshold reaches its extremes, at a fraction of refitting every grid point."""
    return list(dict.fromkeys([values[0], values[len(values) // 2], values[-1]])) if values else []


def _parameter_spans(term, ci: np.ndarray, th, ctx: dict, params_: dict) -> dict[str, tuple[float, float]]:
    """(low, high) of each scalar parameter from the coefficients' interval ``ci`` (k x 2) at threshold ``th``.

    The parameters at the lower and at the upper coefficients, and the point value,
    so the span always holds the estimate; thresholds themselves are left out
    (their interval is the profile's).
    """
    lo_p = term.parameters(dict(zip(term.names, ci[:, 0].tolist(), strict=True)), th, ctx)
    hi_p = term.parameters(dict(zip(term.names, ci[:, 1].tolist(), strict=True)), th, ctx)
    out = {}
    for name_p, val in params_.items():
        a, b = lo_p.get(name_p), hi_p.get(name_p)
        if isinstance(val, float | int) and isinstance(a, float | int) and isinstance(b, float | int) and name_p not in (term.threshold_name, term.threshold2_name) and a != b:
            out[name_p] = (min(a, b, val), max(a, b, val))
    return out


def _empty_columns(X: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per column of ``X``: no fitted row (``rows``) has data in it, so its coefficient is 0 by default."""
    return ~(X[rows] != 0).any(axis=0) if rows.size else np.ones(X.shape[1], bool)


def _clip_to_bounds(term, ci: np.ndarray) -> np.ndarray:
    """A coefficient interval (k x 2) inside the term's bounds: the estimate is bounded (no negative heater), so is its interval."""
    return np.clip(ci, np.array([b[0] for b in term.bounds])[:, None], np.array([b[1] for b in term.bounds])[:, None])


REPORTED_AS = {"share_lost": "share_of_regen_lost"}
"""Coefficient names as the report's parameters call them (for messages that name a coefficient)."""


def _unidentified_parameters(term, th, names: list[str]) -> list[str]:
    """The reported parameters that rest on coefficients ``names`` with no fitted data."""
    if not names:
        return []
    if term.effect == "auxiliary_load":
        heat_c, cool_c = th
        out = []
        if "heating_w_per_k" in names:
            out += ["heating_w_per_k", "aux_power_w_at_0c"] + (["aux_power_w_at_20c"] if heat_c > 20.0 else [])
        if "cooling_w_per_k" in names:
            out += ["cooling_w_per_k", "aux_power_w_at_30c"] + (["aux_power_w_at_20c"] if cool_c < 20.0 else [])
        if "warmup_w_per_k" in names:
            out += ["warmup_w_per_k", "warmup_extra_w_at_0c"]
        return list(dict.fromkeys(out))
    if term.effect == "rolling_surface":
        # a surface no battery trip drove on: its factor is the default 1, not a measurement
        # (a trial's gravel fleet reported factor_cobblestone = 1 without a cobblestone sample)
        return [f"factor_{n.removeprefix('extra_')}" for n in names if n.startswith("extra_")]
    return []


def _unidentified_thresholds(term, unknown: list[str]) -> list[str]:
    """The onsets of slopes that no data supports: with no sample beyond it, an onset is not measured either."""
    if term.effect != "auxiliary_load":
        return []
    return [n for n, slope in (("heating_below_c", "heating_w_per_k"), ("cooling_above_c", "cooling_w_per_k")) if slope in unknown]


def _unidentified_note(term, th, unknown: list[str], temp_c: np.ndarray) -> str:
    t = temp_c[np.isfinite(temp_c)]
    if term.effect == "auxiliary_load" and "cooling_w_per_k" in unknown:
        warm = f"the warmest sample with battery data is {t.max():.1f} degC" if t.size else "no sample with battery data logs a temperature"
        return f"no trip with battery data was warm enough for the cabin to be cooled ({warm}), so the cooling load and its onset cannot be estimated: {', '.join(unknown)} and cooling_above_c are null"
    if term.effect == "auxiliary_load" and "heating_w_per_k" in unknown:
        cold = f"the coldest sample with battery data is {t.min():.1f} degC" if t.size else "no sample with battery data logs a temperature"
        return f"no trip with battery data was cold enough for the cabin to be heated ({cold}), so the heating load and its onset cannot be estimated: {', '.join(unknown)} and heating_below_c are null"
    if term.effect == "rolling_surface":
        names = ", ".join(n.removeprefix("factor_") for n in unknown)
        return f"no trip with battery data drove on {names}, so {'its factor is' if len(unknown) == 1 else 'their factors are'} null"
    return f"{', '.join(unknown)} {'rests' if len(unknown) == 1 else 'rest'} on no fitted data and {'is' if len(unknown) == 1 else 'are'} null"


def _refit_at_threshold(term, th, grp, current, rows, blocks, st, candidate_groups, unsupported=None):
    """(coefficients, k x 2 interval) of ``term`` refitted at threshold ``th`` with the rest of the model, or None.

    None too where a column that has data at the chosen threshold has none at ``th`` (its
    coefficient would sit at 0 by default and pull the union of intervals to 0)."""
    i = next((j for j, gg in enumerate(current) if gg is grp), None)
    if i is None:
        return None
    groups = list(current)
    groups[i], _ = candidate_groups(term, st, th)
    coef = sel.fit_groups(groups, rows, blocks)
    se = sel.clustered_se(groups, rows, blocks)
    if se is None:
        return None
    offsets = sel.column_offsets(groups)
    c, s_ = coef[offsets[i] : offsets[i + 1]], se[offsets[i] : offsets[i + 1]]
    s_ = np.where(_empty_columns(groups[i].X, rows), 0.0, s_)  # a column with no data: its parameters are null
    c, ci = sel.pooled_coefficients(groups[i], c, rows, blocks, np.column_stack([c - 1.96 * s_, c + 1.96 * s_]))
    if unsupported is not None and (_pooled_empty(groups[i], rows) & ~unsupported).any():
        return None
    if not np.isfinite(ci).all():
        return None
    return c, ci


def _at_bound(term, coefs: np.ndarray, of: str = "") -> list[str]:
    """A note per coefficient held at a bound other than "absent" (0)."""
    return [
        f"{REPORTED_AS.get(n, n)}{of} at its bound {v:g}"
        for n, v, (lo_b, hi_b) in zip(term.names, coefs.tolist(), term.bounds, strict=True)
        for b_ in (lo_b, hi_b) if b_ != 0.0 and abs(v - b_) <= 1e-6 * max(abs(b_), 1.0)
    ]


def _pooled_empty(grp, rows: np.ndarray) -> np.ndarray:
    """Per coefficient of the term (k): no fitted data in its column, or in any vehicle's of a per-vehicle group."""
    empty = _empty_columns(grp.X, rows)
    return empty if grp.vehicles is None else empty.reshape(len(grp.vehicles), -1).all(axis=0)


def _by_vehicle_parameters(term, c_group: np.ndarray, grp, th, ctx: dict, rows: np.ndarray) -> dict:
    """``<parameter>_by_vehicle`` for each scalar parameter of a term fitted per vehicle.

    A vehicle's parameter is left out where a coefficient it rests on has no fitted data
    for that vehicle (its value would be the solver's default, not a measurement)."""
    nv = len(grp.vehicles)
    per = c_group.reshape(nv, -1)
    empty = _empty_columns(grp.X, rows).reshape(nv, -1)
    skip = {term.threshold_name, term.threshold2_name}
    out: dict[str, dict] = {}
    for iv, vid in enumerate(grp.vehicles):
        if empty[iv].all():
            continue
        p = term.parameters(dict(zip(term.names, per[iv].tolist(), strict=True)), th, ctx)
        unknown = set(_unidentified_parameters(term, th, [n for n, e in zip(term.names, empty[iv], strict=True) if e]))
        for name_p, val in p.items():
            if isinstance(val, float | int) and not isinstance(val, bool) and name_p not in skip and not name_p.startswith("constant_") and name_p not in unknown:
                out.setdefault(f"{name_p}_by_vehicle", {})[vid] = float(val)
    return out


def _by_vehicle_note(term, params_: dict) -> str:
    """What the report says of a term fitted per vehicle: that it was, and its first parameter vehicle by vehicle."""
    key = next((k for k in params_ if k.endswith("_by_vehicle") and not k.startswith("constant_")), None)
    per = params_.get(key) or {}
    shown = ", ".join(f"{vid} {val:.0f}" if abs(val) >= 100 else f"{vid} {val:.3g}" for vid, val in sorted(per.items()))
    return (
        "fitted per vehicle, as one fleet-wide term predicted the held-out trips worse (the vehicles' own hardware differs); "
        "the fleet figures are the vehicles' weighted by their fitted time" + (f"; {key.removesuffix('_by_vehicle')}: {shown}" if shown else "")
    )


def _constant_aux(groups, coefs, aux_col: dict) -> dict:
    """The constant auxiliary load as re-fitted jointly with the climate term [W], fleet mean and per vehicle.

    Where the constant was identified from data it absorbed the mean heater
    power before the diagnosis (diagnosis_notes.md, traps); the climate load
    of a trip is the term *plus* the change of that constant, so both are
    reported. Empty when every vehicle's constant came from its table.
    """
    refit = {g.name.removeprefix("base:"): aux_col[g.name][1] + float(c[aux_col[g.name][0]]) for g, c in zip(groups, coefs, strict=True) if g.name in aux_col}
    if not refit:
        return {}
    return {"constant_aux_power_w_refit": float(np.mean(list(refit.values()))), "constant_aux_power_w_refit_by_vehicle": refit}


def _add_total_aux(params: dict, intervals: dict) -> None:
    """``total_aux_power_w_at_0c`` / ``_at_20c`` (and ``_by_vehicle``): the whole auxiliary draw, constant plus climate load.

    ``aux_power_w_at_*`` are the climate load the baseline left out; a reader of the whole draw
    (an outside trial's answer key) wants the sum. The constant is the one re-fitted beside the
    climate term where it was identified from data (it had absorbed the mean heater power,
    ``_constant_aux``), else the vehicle table's, each vehicle its own. Its interval is the climate
    load's shifted by the constant (the constant taken as known); null where the climate load is.
    """
    fleet_const = params.get("constant_aux_power_w_refit", params.get("constant_aux_power_w"))
    const_by = {**params.get("constant_aux_power_w_by_vehicle", {}), **params.get("constant_aux_power_w_refit_by_vehicle", {})}
    for t in ("0c", "20c"):
        climate = params.get(f"aux_power_w_at_{t}")
        name = f"total_aux_power_w_at_{t}"
        ok = climate is not None and fleet_const is not None and np.isfinite(climate) and np.isfinite(fleet_const)
        params[name] = float(fleet_const + climate) if ok else None
        if ok and f"aux_power_w_at_{t}" in intervals:
            lo, hi = intervals[f"aux_power_w_at_{t}"]
            intervals[name] = [float(f"{fleet_const + lo:.4g}"), float(f"{fleet_const + hi:.4g}")]
        per = params.get(f"aux_power_w_at_{t}_by_vehicle")
        if per:
            params[f"{name}_by_vehicle"] = {vid: float(const_by[vid] + w) for vid, w in per.items() if vid in const_by and w is not None}


STANDING_BLOCK_MPS = 0.2
HEATER_STANDSTILL_MIN_S = 300.0
HEATER_STANDSTILL_SHARE = 0.3


def _added_and_residual(result, judged_against, blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per block, held out: the power a candidate adds (its prediction less the model's without
    it), the residual of the model without it, and where both are known on a fitted block."""
    before = judged_against(result[0])[1]
    added = result[3].pred - before.pred
    ok = np.isfinite(blocks.y) & (blocks.fold >= 0) & np.isfinite(added) & np.isfinite(before.pred)
    return added, blocks.y - before.pred, ok


def _heater_absent_at_standstill(eligible: list, judged_against, blocks, block_v: np.ndarray) -> tuple[float, float] | None:
    """Name a cold rolling loss before a heater that the standing vehicle does not draw.

    A heater runs when the vehicle stands (the catalogue's signature: an offset per unit time,
    present at a standstill); a cold rolling loss does not. On blocks where the vehicle stands
    and the heater candidate adds power (held-out: its prediction less the model's without it),
    the residual of the model without it should carry about that power. Where it carries less
    than ``HEATER_STANDSTILL_SHARE`` of it, over at least ``HEATER_STANDSTILL_MIN_S`` of standing
    on three trips, and ``rolling_temperature`` is eligible too, the rolling loss goes first (the
    heater is judged again beside it); returns (heater W, residual W) at a standstill then, else None. Standing blocks have no grade or speed noise, so this holds
    where the moving blocks' power fit cannot tell the two apart: an outside van fleet with cold
    rolling resistance and wandering GPS altitude, standstill residual -6 W below 5 degC against
    +1169 W moving, where the heater led by 0.49 % of held-out gain to 0.31 %.
    """
    if not eligible or eligible[0][0].effect != "auxiliary_load":
        return None
    rival = next((r for r in eligible[1:] if r[0].effect == "rolling_temperature"), None)
    if rival is None:
        return None
    added, resid, ok = _added_and_residual(eligible[0], judged_against, blocks)
    use = ok & (block_v < STANDING_BLOCK_MPS) & (added > 50.0)
    if blocks.dur[use].sum() < HEATER_STANDSTILL_MIN_S or np.unique(blocks.trip[use]).size < 3:
        return None
    w = blocks.dur[use]
    heater_w = float(np.average(added[use], weights=w))
    resid_w = float(np.average(resid[use], weights=w))
    log.info("auxiliary_load at standstill: adds %.0f W, the residual there is %.0f W (%.0f s standing)", heater_w, resid_w, w.sum())
    if resid_w < HEATER_STANDSTILL_SHARE * heater_w:
        eligible.remove(rival)
        eligible.insert(0, rival)
        return heater_w, resid_w
    return None


def _plausible_first(eligible: list, current: list, rows: np.ndarray, blocks) -> None:
    """Name first a confusable rival that explains almost as much when the round's first candidate
    is fitted at a value its physics cannot have (``eligible`` reordered in place).

    An outside trial with the vehicle table blank (Cr and CdA identified from the same trips): a
    rolling resistance rising in the cold came out as an air density moving 1.55 times as much
    as p / (R T) allows, with rolling_temperature at 0.97 of its gain; the report then named the
    wrong effect. "Almost as much" is the alternatives' rule (85 % of the gain); the rival must
    itself be plausible, and the implausible term stays a candidate for the next round.
    """
    if not eligible or eligible[0][0].effect not in PLAUSIBLE_SCALE or not rows.size:
        return
    top = eligible[0]

    def scale_of(r) -> float | None:
        if r[0].effect not in PLAUSIBLE_SCALE or r[2].vehicles is not None:
            return None
        coef = sel.fit_groups([*current, r[2]], rows, blocks)
        return float(coef[-r[2].X.shape[1]])

    def plausible(r, sc: float | None) -> bool:
        lo, hi = PLAUSIBLE_SCALE.get(r[0].effect, (-np.inf, np.inf))
        return sc is None or lo <= sc <= hi

    top_scale = scale_of(top)
    if plausible(top, top_scale):
        return
    for r in eligible[1:]:
        if r[0].per_trip or frozenset({top[0].effect, r[0].effect}) not in CONFUSABLE or r[4] <= 0.85 * top[4] or not plausible(r, scale_of(r)):
            continue
        log.info("%s fitted at a scale of %.2f, which its physics cannot have: %s (held-out gain %.2f against %.2f %%) named first", top[0].effect, top_scale, r[0].effect, r[4], top[4])
        eligible.remove(r)
        eligible.insert(0, r)
        return


PLAUSIBLE_SCALE = {"air_density": DENSITY_SCALE_PLAUSIBLE}
"""Per term, the range of its scale coefficient its physics allows (``_plausible_first``)."""


def _confusable_tie(eligible: list, judged_against, metrics, p_tier: float) -> None:
    """Between the round's first candidate and a confusable rival that the power fit cannot tell from
    it, name first the one with the lower held-out trip-energy MAPE (``eligible`` is reordered in place).

    "Cannot tell": the same held-out scheme, evidence as strong (p within ``p_tier``) and held-out
    gains within the selection's margin of each other. (Fitted together, each keeps only what the
    other cannot take, and the own shares differ exactly as the gains alone do, so the joint fit
    adds nothing to this.) The rank goes by trip energies; the finding still says the two cannot be
    told apart. An outside van fleet with cold rolling resistance and 2-4 m of wandering GPS
    altitude: heater 0.94 % and rolling_temperature 0.92 % of held-out gain, trip MAPE 1.94 % with
    the heater, 1.81 % with the rolling loss; the heater, first by 0.02 %, had taken its place.
    """
    if not eligible or eligible[0][0].per_trip:
        return
    top = eligible[0]
    scheme = judged_against(top[0])[0]
    for r in eligible[1:]:
        if r[0].per_trip or frozenset({top[0].effect, r[0].effect}) not in CONFUSABLE or r[6] > p_tier or judged_against(r[0])[0] != scheme:
            continue
        if abs(r[4] - top[4]) >= sel.MIN_MARGIN_PCT:
            return
        m_top, m_r = metrics(top[3].pred)["trip_energy_mape_pct"], metrics(r[3].pred)["trip_energy_mape_pct"]
        log.info("%s and %s tie on held-out gain (%.2f / %.2f %%); trip MAPE %.2f / %.2f %%", top[0].effect, r[0].effect, top[4], r[4], m_top, m_r)
        if m_r < m_top - TIE_MAPE_MARGIN_PCT:
            eligible.remove(r)
            eligible.insert(0, r)
        return


def _note_curb_mass_alternative(finding, inertia_group, current: list, st: State, blocks, block_cols, sc_now, n_trips: int, bveh: np.ndarray) -> bool:
    """Say so where a curb mass above the vehicle table's explains the data as well as rotational inertia.

    A table's mass too low (a driver, a battery upgrade, a van's fitted racking left out) raises
    acceleration power as rotational inertia does, and rolling and grade power beside it, which
    inertia does not. The finding's group is replaced by a per-vehicle share of extra mass in the
    rolling and acceleration terms (through the drivetrain), with the rest of the model as it is,
    and both are scored on the same held-out trips. Where the inertia does not predict them better
    by the selection's margin, the data cannot tell the two apart (where `fit` identified Cr, it
    takes the rolling part either way) and the report says so. The grade part is left to the base
    model's grade scale, as in the payload term: GPS grade errors sit in the residual in proportion
    to the grade power, and with it the extra mass lost to the inertia by 3 % of the squared error
    on a fleet whose only fault was the mass. (An outside fleet whose table had every mass 5 % low,
    and nothing concealed, came back as a mass factor of 1.050 with no word of the mass.)
    """
    # the payload term's column (battery power per kg in rolling and acceleration) times the mass: per unit share of it
    per_share = TERM_BY_EFFECT["payload_mass"].columns(st, None) * st.mass_kg[:, None]
    mass_group = sel.expand_by_vehicle(sel.Group("curb_mass_check", block_cols(per_share), np.array([0.0]), np.array([0.3])), bveh)
    alt = [mass_group if gg is inertia_group else gg for gg in current]
    scheme = _scheme(current)
    now = sc_now if scheme == "folds" else sel.score(current, blocks, scheme, n_trips)
    sc_alt = sel.score(alt, blocks, scheme, n_trips)
    margin = sel.gain_pct(sc_alt, now)  # how much better the inertia predicts the held-out trips
    log.info("curb mass check: inertia beats a per-vehicle extra mass by %.2f %%", margin)
    if margin >= sel.MIN_MARGIN_PCT:
        return False
    rows = np.flatnonzero(np.isfinite(blocks.y) & (blocks.fold >= 0))
    coef = sel.fit_groups(alt, rows, blocks)
    offsets = sel.column_offsets(alt)
    k = next(i for i, gg in enumerate(alt) if gg is mass_group)
    empty = _empty_columns(mass_group.X, rows)
    shares = [f"{vid} {100.0 * float(c):+.1f} %" for vid, c, e in zip(mass_group.vehicles, coef[offsets[k] : offsets[k + 1]], empty, strict=True) if not e]
    how = "as well" if margin > -sel.MIN_MARGIN_PCT else f"better (by {-margin:.2f} % of the squared error)"
    finding.explanation += (
        f"; the data cannot tell it apart from a curb mass above the vehicle table's ({', '.join(shares)}), which raises rolling (and "
        f"grade) power as well as acceleration power and predicts the trips held out {how}: check the table's curb_mass_kg before "
        "reading it as rotating parts"
    )
    return True


def _note_mass_signature(findings: list, period_s: float = 1.0, moving_speed_mps: float = 10.0, inertia_noted: bool = False) -> None:
    """Say so where the accepted terms together look like a curb mass the vehicle table has too low.

    A mass above the table's raises rolling power (in proportion to v) and acceleration power
    alike, and the same in every trip, which a per-trip payload's null absorbs: it came back
    from an outside fleet (an 80 kg driver not in curb_mass_kg) as rotational_inertia plus a
    powertrain loss made of its speed term only, or as that speed term alone.
    """
    by = {f.effect: f for f in findings}
    pt, inertia = by.get("powertrain_loss"), by.get("rotational_inertia")
    # "speed alone": idle and copper far below a real powertrain's (seed 001: hundreds of W, ~460 W/kN^2)
    speed_only = pt is not None and pt.parameters.get("speed_w_per_mps", 0.0) > 0.0 and pt.parameters.get("idle_w", 0.0) < 50.0 and pt.parameters.get("copper_w_per_kn2", 0.0) < 25.0
    if speed_only and inertia is not None:
        extra = 100.0 * (inertia.parameters["mass_factor"] - 1.0)
        note = (
            f"; with rotational_inertia ({extra:.1f} % more mass in acceleration) and a powertrain loss in proportion to speed alone, "
            f"this is also the signature of a curb mass about {extra:.0f} % above the vehicle table's (a driver or fixed load left out), "
            "which raises rolling and acceleration power alike: check the table's curb_mass_kg before reading either term as drivetrain physics"
        )
        pt.explanation += note
        if not inertia_noted:  # (``_note_curb_mass_alternative`` has said it on the inertia, with its own test)
            inertia.explanation += note
    elif (
        pt is not None and pt.parameters.get("idle_w", 0.0) > 0.0 and pt.parameters.get("copper_w_per_kn2", 0.0) < 25.0
        and pt.parameters.get("speed_w_per_mps", 0.0) * moving_speed_mps < 0.2 * pt.parameters["idle_w"]
    ):
        # a constant draw alone (its speed part under a fifth of it at the fleet's mean moving speed):
        # the table's auxiliary_power_w 150 W low on a null fleet came back as an idle loss of 142 W with
        # nothing else (a code review's reproduction); an outside fleet's 1.5 kW load switched on and
        # off every few minutes as 559 W idle and 2.3 W per m/s
        pt.explanation += (
            f"; it is mostly its idle part, a constant {pt.parameters['idle_w']:.0f} W drawn moving and standing, which is also what an "
            "auxiliary_power_w too low in the vehicle table, or an auxiliary load the log does not state, would give: check the table "
            "and the vehicle's auxiliaries before reading it as a powertrain loss"
        )
    elif speed_only:
        pt.explanation += (
            "; only its speed term is non-zero, a loss in proportion to v, which is also what a rolling resistance or a curb mass above the "
            "vehicle table's would give: check the table's rolling_resistance_coefficient and curb_mass_kg before reading it as drivetrain physics"
        )
        if period_s > 1.5:
            # 0.5 Hz fleets with a concealed rolling_speed, seeds 1 and 5 of five: rolling_speed first,
            # then a speed-only powertrain loss (p 2e-4) that the same fleets at 1 Hz do not give
            pt.explanation += (
                f"; logged every {period_s:.1f} s, it is also what the speed changes between samples leave unseen (their losses through "
                "the drivetrain grow with speed), so on logs this slow read it with care"
            )
    rs = by.get("rolling_speed")
    if rs is not None and inertia is not None and rs.parameters.get("speed_coefficient_per_kmh", 1.0) < MASS_LIKE_ROLLING_SPEED_PER_KMH:
        # the same mass signature, its rolling part taken by a small speed-dependent Cr instead: once
        # rolling_speed was tested over every trip driven above 30 km/h (not only above 72), the 6 %
        # light table fleet gave rolling_speed 0.0008 per km/h beside an inertia of 1.058
        extra = 100.0 * (inertia.parameters["mass_factor"] - 1.0)
        note = (
            f"; with rotational_inertia ({extra:.1f} % more mass in acceleration) and a rise of Cr with speed a fraction of a tyre's "
            f"(000 eq. (3): 1/160 per km/h), this is also the signature of a curb mass about {extra:.0f} % above the vehicle table's "
            "(a driver or fixed load left out), which raises rolling and acceleration power alike: check the table's curb_mass_kg "
            "before reading either term as tyre or drivetrain physics"
        )
        rs.explanation += note
        if not inertia_noted and note not in inertia.explanation:
            inertia.explanation += note


MASS_LIKE_ROLLING_SPEED_PER_KMH = 0.5 / 160.0
"""A rolling_speed coefficient below half the tyre value of seed 000 eq. (3), beside an inertia, is noted as
a possible curb mass error: a mass 6 % above the table's gave 0.0008 per km/h."""


def _remaining_where(locations: pl.DataFrame) -> str:
    """Where the residual left after the findings concentrates: per condition, the bin holding most of
    |residual| for its share of the samples (bins with at least 5 % of them).

    By share alone the most common bin wins wherever the residual is spread evenly: a 2.2 kW load
    drawn only below 35 % SOC (an outside fleet) read "soc band 20-40 %" only as one bin among
    the others, and the SOC band was not named at all.
    """
    parts = []
    for dim in ("phase", "speed_band", "soc_band", "temperature_band", "surface", "road_condition", "heading"):
        d = locations.filter((pl.col("dimension") == dim) & (pl.col("bin") != "unknown"))
        d = d.with_columns(samples_pct=pl.col("n_samples") / pl.col("n_samples").sum() * 100.0).filter(pl.col("samples_pct") >= 5.0)
        if d.height < 2:  # one bin says nothing about where
            continue
        top = d.with_columns(ratio=pl.col("share_after_pct") / pl.col("samples_pct")).sort("ratio", descending=True).row(0, named=True)
        if top["ratio"] <= 1.0:  # no bin holds more than its share
            continue
        parts.append(f"{dim.replace('_', ' ')} {top['bin']} {top['share_after_pct']:.0f} % on {top['samples_pct']:.0f} % of the samples")
    return "left after the findings, most for its share of the samples in: " + ("; ".join(parts) if parts else "no one condition") + " (of |residual|; diagnosis_locations has every bin)"


def _round(d: dict) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            # kg and W to 0.01; small quantities (a Cr of 0.0113) to 4 significant digits
            # (and a per-trip estimate at its bound of 0 to 0, not 4.6e-18 kg)
            out[k] = {kk: (round(float(vv), 2) if abs(float(vv)) >= 100 else 0.0 if abs(float(vv)) < 1e-6 else float(f"{float(vv):.4g}")) for kk, vv in v.items()}
        elif isinstance(v, float | np.floating):
            # a bounded estimate at its bound of 0 comes back as solver noise (1.8e-11 W)
            out[k] = 0.0 if abs(float(v)) < 1e-6 else float(f"{float(v):.4g}")
        else:
            out[k] = v
    return out


def _aux_where(th, params: dict) -> str:
    """Where a cabin load sits; an onset the data could not estimate (null in the parameters) is not named."""
    if not isinstance(th, tuple):
        return "all samples, standing included"
    # nor is a slope fitted at 0 (a trial's heater-only fleet read "more below 12 degC and above 18 degC")
    def acts(onset: str, slope: str) -> bool:
        return params.get(onset) is not None and (params.get(slope) or 0.0) > 0.0

    parts = [f"below {th[0]} degC" if acts("heating_below_c", "heating_w_per_k") else "", f"above {th[1]} degC" if acts("cooling_above_c", "cooling_w_per_k") else ""]
    parts = [p for p in parts if p]
    return f"all samples, more {' and '.join(parts)}, standing included" if parts else "all samples, standing included"


def _where(term, th, params: dict) -> str:
    if isinstance(th, ByVehicle):
        return {
            "regen_low_speed_cutoff": f"braking samples below each vehicle's cutoff speed ({th} km/h)",
            "regen_power_limit": f"braking samples asking more regeneration than each vehicle's cap ({th} kW)",
        }.get(term.effect, "")
    return {
        "regen_low_speed_cutoff": f"braking samples with speed < {th} km/h",
        "regen_soc_limit": f"braking samples with SOC > {th} %",
        "regen_power_limit": f"braking samples asking more than {th} kW of regeneration",
        "auxiliary_load": _aux_where(th, params),
        "air_density": "aerodynamic drag at speed, scaled across trips by temperature",
        "rolling_temperature": "rolling resistance away from 20 degC (mostly in the cold)",
        "rolling_speed": "rolling resistance at high speed",
        "rolling_surface": "rolling resistance on non-highway surfaces",
        "rotational_inertia": "accelerating and braking samples",
        "powertrain_loss": "standstill and high-torque samples",
        "wheel_slip": "strong accelerations on wet, snowy or icy roads",
        "payload_mass": "the mass-proportional rolling and acceleration terms, differing by trip",
        "wind": "aerodynamic drag at speed, differing by trip and heading",
    }.get(term.effect, "")


PAYLOAD_MAX_OF_CURB = 0.75
"""Upper bound of a trip's payload as a share of its vehicle's mass, where that passes the term's own
bound (2000 kg): a 12 t city bus carries 6-8 t of passengers full, a 3.5 t van 1.2-1.5 t, a car
0.4-0.6 t. (At 2000 kg flat an outside 8.6 t midibus's 2400 kg trips ran into the bound.)"""


def _payload_upper_kg(grouping: np.ndarray, block_mass: np.ndarray) -> np.ndarray:
    """Per label of ``grouping`` (``np.unique`` order, as ``select.expand_by`` lays out its columns), the
    heaviest vehicle mass of its blocks times ``PAYLOAD_MAX_OF_CURB``."""
    labels, inv = np.unique(grouping, return_inverse=True)
    top = np.zeros(labels.size)
    np.maximum.at(top, inv, np.nan_to_num(block_mass))
    return PAYLOAD_MAX_OF_CURB * top


def _per_trip_variances(grp, rows: np.ndarray, resid: np.ndarray, blocks, lags: int = 3) -> dict[int, tuple[int, float]]:
    """(column index, variance) of each trip's coefficient of a one-column per-trip term, by trip code.

    Each trip's coefficient is its own weighted least squares on its blocks, the rest of the
    model held at the final fit; the variance is the sandwich of the block scores x w e with a
    Newey-West (Bartlett) correction over ``lags`` neighbouring blocks, because a trip's block
    residuals share grade and filter errors. (3 blocks, 30 s: the payload truth fell inside the
    95 % interval on 94-97 % of trips of three fleets; 6 and 12 blocks gave 88-94 and 82-91 %.)
    Trips never fitted have none.
    """
    out = {}
    btrip = blocks.trip[rows]
    for i, t in enumerate(np.unique(blocks.trip)):
        m = btrip == t
        x, w, e = grp.X[rows[m], i], blocks.dur[rows[m]], resid[m]
        sxx = float(np.sum(w * x * x))
        if sxx <= 0.0:
            continue
        u = w * x * e
        meat = float(u @ u) + 2.0 * sum((1.0 - lag / (lags + 1.0)) * float(u[lag:] @ u[:-lag]) for lag in range(1, min(lags, u.size - 1) + 1))
        out[int(t)] = (i, meat / sxx**2)
    return out


def _per_trip_intervals(term, c: np.ndarray, var: dict[int, tuple[int, float]], trip_keys: list[str], hi: np.ndarray) -> dict[str, dict[str, list[float]]]:
    """95 % intervals of the per-trip payloads [kg], trip key -> [low, high], within each trip's bounds (``hi``: per column).

    (Per-trip headwinds built the same way held the truth on only 76-82 % of trips: the wind takes
    road-load errors a whole trip shares, which no within-trip variance sees. They get none.)
    """
    out = {}
    lo_b = term.bounds[0][0]
    for t, (i, v) in var.items():
        est, se = float(c[i]), float(np.sqrt(max(v, 0.0)))
        out[trip_keys[t]] = [round(float(np.clip(est - 1.96 * se, lo_b, hi[i])), 1), round(float(np.clip(est + 1.96 * se, lo_b, hi[i])), 1)]
    return {"payload_kg_by_trip": out}


def _per_trip_parameters(term, c, btrip, blocks, st, trip_keys, of_sample, block_cols) -> dict:
    trips_present = np.unique(btrip)
    k = len(term.names)
    if term.effect == "payload_mass":
        return {"payload_kg_by_trip": {trip_keys[t]: float(c[i * k]) for i, t in enumerate(trips_present) if np.isfinite(blocks.y[btrip == t]).any()}}
    # wind: mean headwind over the trip's moving samples from the two components
    h = np.radians(np.nan_to_num(st.heading_deg))
    out = {}
    for i, t in enumerate(trips_present):
        if not np.isfinite(blocks.y[btrip == t]).any():
            continue
        wn, we = float(c[i * k]), float(c[i * k + 1])
        m = (st.trip == t) & (st.v > 8.0)
        has_h = np.isfinite(st.heading_deg[m])
        along = np.where(has_h, np.cos(h[m]), 1.0)
        across = np.where(has_h, np.sin(h[m]), 0.0)
        out[trip_keys[t]] = float(np.mean(wn * along + we * across)) if m.any() else 0.0
    return {"headwind_ms_by_trip": out}
