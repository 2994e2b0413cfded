"""The diagnosis on a fleet of the ninth outside generator (``ninth_fleet.py``) with its vehicle table blank.

A ride-hailing taxi, a city car at 2 Hz, a delivery van and a 90 km/h-limited 16.5 t truck;
power only as V x I, hourly weather-station temperature, barometric altitude. With
``vehicles.csv`` reduced to ``vehicle_id,model``, `fit` identifies Cr, CdA, aux, mass and regen
efficiency from the very trips being diagnosed (20-40 s in all).
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

from pipeline import run
from pipeline.diagnose.report import markdown_summary
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit

GENERATOR = Path(__file__).with_name("ninth_fleet.py")


def test_cold_rolling_with_a_blank_vehicle_table_is_not_read_as_air_density(tmp_path):
    """Cr x (1 + 0.012 (20 - T)), seed 105. With the table blank, a fleet-wide air density moving
    1.55 times as much as p / (R T) allows came first (held-out gain 27.45 %, rolling_temperature
    27.41 %) and the report named it. A term fitted at a value its physics cannot have now yields
    to a confusable rival as strong: rolling_temperature, held-out MAPE 4.8 -> 1.1 % (it was 2.4
    with the air density), Cr ratio 0 to 20 degC near the true 1.24."""
    fleet = tmp_path / "fleet"
    subprocess.run([sys.executable, str(GENERATOR), str(fleet), str(tmp_path / "key.json"), "--effects", "rolling_temperature", "--seed", "105"], check=True, capture_output=True, timeout=600)
    rows = list(csv.DictReader((fleet / "vehicles.csv").open()))
    with (fleet / "vehicles.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["vehicle_id", "model"])
        w.writerows([r["vehicle_id"], r["model"]] for r in rows)
    db = tmp_path / "fleet.duckdb"
    run.ingest(fleet, db, progress=False)
    fit(db)
    d = diagnose(db)
    assert [f.effect for f in d.findings] == ["rolling_temperature"], [(f.effect, f.parameters) for f in d.findings]
    ratio = d.findings[0].parameters["cr_ratio_0c_to_20c"]
    truth = 1 + 0.012 * 20
    assert abs(ratio - truth) < 0.06 * truth, ratio
    assert d.final["trip_energy_mape_pct"] < 0.4 * d.baseline["trip_energy_mape_pct"]
    # and the report says what the identified road load can hide
    assert "`rolling_speed`, between Cr and CdA" in markdown_summary(d)
    assert json.loads((tmp_path / "key.json").read_text())["effects"] == ["rolling_temperature"]
    assert d.dataset == str(fleet)  # what was ingested (diagnosis_report.md), not the database's path
