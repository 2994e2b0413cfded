"""`evpipe diagnose` after scheduled ingestion: it must never diagnose against a fit of other trips."""

from __future__ import annotations

import shutil
import subprocess
import sys

import polars as pl
import pytest

from pipeline import run
from pipeline.diagnose.run import diagnose
from pipeline.ingest import native
from pipeline.models.fit import fit
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.store.query import run_query


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("stale")
    sim = simulate_fleet(root / "fleet", SimulationConfig(seed=4, n_vehicles=3, trips_per_vehicle=6, trip_minutes=(8.0, 15.0)))
    return root, sim


def test_a_vehicle_ingested_after_the_fit_is_fitted_before_the_diagnosis(fleet, tmp_path):
    """The first night brings EV01 and EV02, the second EV03: the second diagnosis used to crash
    (KeyError: 'EV03') on the first night's fit, and new trips of known vehicles were diagnosed
    with no stored baseline."""
    _, sim = fleet
    src = tmp_path / "inbox"
    src.mkdir()
    shutil.copy(sim.out_dir / "vehicles.csv", src / "vehicles.csv")
    for vid in ("EV01", "EV02"):
        shutil.copytree(sim.out_dir / vid, src / vid)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    first = diagnose(db)  # never fitted: fits first
    assert {r["vehicle_id"] for r in first.trip_rows} == {"EV01", "EV02"}

    shutil.copytree(sim.out_dir / "EV03", src / "EV03")
    run.ingest(src, db, progress=False)
    second = diagnose(db)
    n_trips = run_query(db, "select count(*) from trips").item()
    assert second.n_trips == n_trips == 18
    counts = dict(run_query(db, "select model, count(*) from trip_predictions group by model").rows())
    assert counts["baseline"] == counts["regression"] == counts["physics_residual"] == n_trips
    assert run_query(db, "select count(*) from fit_runs").item() == 2
    rows = pl.DataFrame(second.trip_rows)
    assert rows.filter(pl.col("model") == "diagnosed").height == n_trips

    # nothing new: the stored fit stands, no third fit
    diagnose(db)
    assert run_query(db, "select count(*) from fit_runs").item() == 2


def test_a_database_without_battery_data_is_refused_with_a_reason(fleet, tmp_path):
    _, sim = fleet
    src = tmp_path / "nobattery"
    src.mkdir()
    shutil.copy(sim.out_dir / "vehicles.csv", src / "vehicles.csv")
    for f in sorted(p for p in (sim.out_dir / "EV01").rglob("*") if p.is_file())[:2]:
        frame, _ = native.read_file(f)
        frame.with_columns(battery_voltage_v=pl.lit(None, pl.Float64), battery_current_a=pl.lit(None, pl.Float64)).write_parquet(src / f"{f.name.split('.')[0]}.parquet")
    db = tmp_path / "cycles.duckdb"
    run.ingest(src, db, progress=False)
    fit(db)
    with pytest.raises(ValueError, match="no trip has battery voltage and current"):
        diagnose(db)
    r = subprocess.run([sys.executable, "-m", "pipeline.cli", "diagnose", "--db", str(db)], capture_output=True, text=True)
    assert r.returncode == 1 and "nothing to diagnose" in r.stderr and "Traceback" not in r.stderr


def test_a_changed_vehicle_table_makes_the_fit_stale(fleet, tmp_path):
    """A corrected curb mass in vehicles.csv: ingest stores it, and the next diagnosis re-fits
    with it (it used to diagnose against the fit of the old mass, unremarked)."""
    from pipeline.models.fit import stale_fit_reason
    from pipeline.store.db import connect_readonly

    _, sim = fleet
    src = tmp_path / "inbox"
    shutil.copytree(sim.out_dir, src)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    fit(db)
    table = pl.read_csv(src / "vehicles.csv", infer_schema_length=0)
    old = float(table.filter(pl.col("vehicle_id") == "EV02")["curb_mass_kg"].item())
    table.with_columns(pl.when(pl.col("vehicle_id") == "EV02").then(pl.lit(str(old - 400.0))).otherwise(pl.col("curb_mass_kg")).alias("curb_mass_kg")).write_csv(src / "vehicles.csv")
    assert run.ingest(src, db, progress=False).files_ingested == 0  # no log changed
    con = connect_readonly(db)
    try:
        reason = stale_fit_reason(con)
    finally:
        con.close()
    assert reason is not None and f"EV02 mass_kg {old:g} -> {old - 400:g}" in reason, reason
    diagnose(db)
    assert run_query(db, "select count(*) from fit_runs").item() == 2
    used = run_query(db, "select value from vehicle_parameters where vehicle_id = 'EV02' and parameter = 'mass_kg' and fit_id = 2").item()
    assert used == pytest.approx(old - 400.0)


def test_a_trip_replaced_while_the_diagnosis_runs_is_not_overwritten_with_its_old_rows(fleet, tmp_path):
    """The diagnosis reads without the lock; a trial's ingest replaced a trip while it ran, and the
    report it stored afterwards brought back a 'diagnosed' row of the old content (and no
    baseline row). The store now refuses a diagnosis whose fit no longer describes the trips,
    and `evpipe diagnose` diagnoses again once."""
    from pipeline.diagnose.report import DiagnosisStale, markdown_summary, report_dict, store_report

    _, sim = fleet
    src = tmp_path / "inbox"
    shutil.copytree(sim.out_dir, src)
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    d = diagnose(db)  # fits first
    # a trip with battery data (the fleet also logs some without)
    f, frame = next((p, fr) for p in sorted((src / "EV01").rglob("*.csv*")) if (fr := native.read_file(p)[0])["battery_current_a"].null_count() == 0)
    frame.with_columns(pl.col("battery_current_a") * 1.3).write_parquet(f.with_name(f.name.split(".")[0] + ".parquet"))
    f.unlink()
    assert run.ingest(src, db, progress=False).trips_replaced == 1  # meanwhile
    with pytest.raises(DiagnosisStale, match="changed while diagnosing .*ingested after the last fit"):
        store_report(db, d, report_dict(d), markdown_summary(d))
    assert run_query(db, "select count(*) from trip_predictions where model = 'diagnosed'").item() == 0
    assert run_query(db, "select count(*) from diagnosis_runs").item() == 0
    # a new fit in between is refused too
    fit(db)
    with pytest.raises(DiagnosisStale, match="fit 2 replaced fit 1"):
        store_report(db, d, report_dict(d), markdown_summary(d))
    r = subprocess.run([sys.executable, "-m", "pipeline.cli", "diagnose", "--db", str(db)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert run_query(db, "select count(*) from trip_predictions where model = 'diagnosed'").item() == run_query(db, "select count(*) from trips").item()
    # a plain re-fit afterwards clears the 'diagnosed' rows: it says so, and the page's query knows
    assert any("the stored diagnosis" in w and "run `evpipe diagnose` again" in w for w in fit(db).warnings)
    assert run_query(db, "select count(*) from trip_predictions where model = 'diagnosed'").item() == 0
    from pipeline.store.paths import sql_files

    page_sql = next(f for f in sql_files("dashboard") if f.stem == "diagnosis_run").read_text()
    assert run_query(db, page_sql)["fits_after"].item() == 1
