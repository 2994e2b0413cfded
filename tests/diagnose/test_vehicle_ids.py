"""Vehicle ids holding a ``/`` ("depot/1"): the ingest takes them, so fit, diagnose and the explorer must keep them whole."""

from __future__ import annotations

import polars as pl
import pytest

from dashboards.queries.explorer import resolve_trip_key, trip_data
from pipeline import run
from pipeline.diagnose.report import markdown_summary, report_dict, store_report
from pipeline.diagnose.run import diagnose
from pipeline.ingest import native
from pipeline.simulate import SimulationConfig, simulate_fleet
from pipeline.store.query import run_query

RENAME = {"EV01": "depot/1", "EV02": "depot/2"}


def test_vehicles_depot_1_and_depot_2_stay_two_vehicles(tmp_path):
    """Trip keys are ``vehicle/trip``; fit and diagnose took a trip's vehicle as the key's part
    before its first ``/``, so "depot/1" and "depot/2" were one vehicle "depot" (a KeyError in
    `fit`), and the explorer looked a trip up as vehicle "depot", trip "1/..."."""
    sim = simulate_fleet(tmp_path / "sim", SimulationConfig(seed=4, n_vehicles=2, trips_per_vehicle=5, trip_minutes=(8.0, 12.0)))
    src = tmp_path / "inbox"
    src.mkdir()
    vehicles = pl.read_csv(sim.out_dir / "vehicles.csv")
    vehicles.with_columns(pl.col("vehicle_id").replace(RENAME)).write_csv(src / "vehicles.csv")
    for f in sorted(p for p in sim.out_dir.rglob("*") if p.is_file() and p.name != "vehicles.csv"):
        frame, _ = native.read_file(f)
        frame.with_columns(pl.col("vehicle_id").replace(RENAME)).write_parquet(src / f"{f.parent.name}_{f.name.split('.')[0]}.parquet")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    d = diagnose(db)  # fits first
    store_report(db, d, report_dict(d), markdown_summary(d))

    assert sorted(run_query(db, "select distinct vehicle_id from vehicle_parameters")["vehicle_id"].to_list()) == ["depot/1", "depot/2"]
    per_vehicle = run_query(db, "select vehicle_id, model from model_summary where vehicle_id is not null and model = 'baseline'")
    assert sorted(per_vehicle["vehicle_id"].to_list()) == ["depot/1", "depot/2"]
    stored = run_query(db, "select vehicle_id, trip_id from trip_predictions where model = 'diagnosed' order by 1, 2")
    assert stored.rows() == run_query(db, "select vehicle_id, trip_id from trips order by 1, 2").rows()
    assert {r["vehicle_id"] for r in d.trip_rows} == {"depot/1", "depot/2"}

    trip_id = run_query(db, "select trip_id from trips where vehicle_id = 'depot/2' order by trip_id limit 1").item()
    assert resolve_trip_key(db, f"depot/2/{trip_id}") == ("depot/2", trip_id)
    data = trip_data(db, f"depot/2/{trip_id}")
    assert data.summary is not None and data.summary["vehicle_id"] == "depot/2"
    assert data.samples.height == data.summary["n_samples"]


def test_two_trips_whose_keys_read_alike_are_refused_by_name():
    """Vehicle "EV/02" trip "T1" and vehicle "EV" trip "02/T1" are both ``EV/02/T1`` in a report:
    the models would have merged them into one trip; `fit` and `diagnose` now stop, naming both."""
    from pipeline.schema import unique_trip_keys

    trips = pl.DataFrame({"vehicle_id": ["EV/02", "EV", "EV"], "trip_id": ["T1", "02/T1", "T2"]})
    with pytest.raises(ValueError, match=r"trip_key_ambiguous: vehicle 'EV/02' trip 'T1' and vehicle 'EV' trip '02/T1'"):
        unique_trip_keys(trips)
    assert unique_trip_keys(trips[1:]) == ["EV/02/T1", "EV/T2"]
