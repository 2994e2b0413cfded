"""`evpipe ingest --source ...` on every real data set in ../shared/real_data."""

from __future__ import annotations

import subprocess
import sys

import pytest

from pipeline.store.query import run_checks, run_query

pytestmark = pytest.mark.real_data

# (adapter, folder, trips, {trip_id: (distance_km, energy_kwh or None)}) from each SOURCE.md
CASES = [
    ("bmw-i3-tum", "bmw_i3_tum", 7, {"TripA07": (44.34, 6.55)}),
    ("motives-gecr", "motives_lab_gecr", 8, {"rw_011": (8.02, 1.42), "rw_090": (19.9, 2.77)}),
    ("peugeot-e208-carscanner", "peugeot_e208_carscanner", 5, {"2024-02-26_18-40-37": (9.5, 1.15)}),
    ("drive-cycles-fastsim", "drive_cycles_fastsim", 7, {"udds": (11.99, None), "hwfet": (16.51, None)}),
]


@pytest.mark.parametrize("adapter, folder, n_trips, expected", CASES, ids=[c[0] for c in CASES])
def test_real_data_set_ingests_end_to_end(real_data, tmp_path, adapter, folder, n_trips, expected):
    db = tmp_path / "real.duckdb"
    res = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "ingest", str(real_data / folder), "--source", adapter, "--db", str(db)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert f"{n_trips} new" in res.stdout
    assert run_query(db, "select count(*) from trips").item() == n_trips
    assert all(v == 0 for v in run_checks(db).values())
    for trip_id, (km, kwh) in expected.items():
        dist, energy = run_query(db, "select distance_km, energy_kwh_measured from trips where trip_id = ?", params=[trip_id]).row(0)
        # SOURCE.md's distance is the logged speed's; where GPS says the speed reads off, the
        # stored distance is GPS's (MOTIVES road trips: 1.4-1.6 % further)
        scaled = run_query(db, "select detail from cleaning_events where rule = 'speed_scale_corrected' and trip_id = ?", params=[trip_id]).rows()
        if scaled:
            km *= float(scaled[0][0].rsplit("scaled by ", 1)[1])
        assert dist == pytest.approx(km, rel=0.01)
        if kwh is None:
            assert energy is None
        else:
            # 2 %: SOURCE.md figures are rounded, and Peugeot's is the car's own counter
            assert energy == pytest.approx(kwh, rel=0.02)
    # grade is derived wherever the source logs altitude
    if adapter in ("motives-gecr",):
        assert run_query(db, "select count(*) from trips where grade_available and trip_id like 'rw_%'").item() == 3
