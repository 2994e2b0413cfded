"""The vehicle table (``vehicles.csv`` / ``.parquet``): read as a person writes it, and every value it cannot use named."""

from __future__ import annotations

import pytest

from pipeline.ingest.native import read_vehicles


def test_padded_values_are_read_and_unreadable_ones_named(tmp_path):
    """A trial's row "EV02, Mid-size, 1264.1 , 2.2" came back with every number null and no word
    (polars does not cast " 1264.1 "), and a padded id " EV02 " did not match the logs' EV02
    (trimmed there), so the trip lost its table parameters."""
    (tmp_path / "vehicles.csv").write_text(
        "vehicle_id, model, curb_mass_kg, frontal_area_m2\n"
        " EV02 , Mid-size, 1264.1 , 2.2\n"
        "EV03,Van,1341.6kg,\n"
        ",Orphan,1200,2.0\n"
    )
    table, warnings = read_vehicles(tmp_path)
    rows = {r["vehicle_id"]: r for r in table.to_dicts()}
    assert set(rows) == {"EV02", "EV03"}
    assert rows["EV02"]["curb_mass_kg"] == pytest.approx(1264.1) and rows["EV02"]["frontal_area_m2"] == pytest.approx(2.2)
    assert rows["EV02"]["model"] == "Mid-size"
    assert rows["EV03"]["curb_mass_kg"] is None and rows["EV03"]["frontal_area_m2"] is None  # blank is blank, no warning
    assert [w.split(": ", 1)[1] for w in warnings] == [
        "vehicle_table_value_unreadable: curb_mass_kg is not a number (EV03: '1341.6kg'); left blank, so the models identify it or take a default",
        "vehicle_table_invalid: 1 row without a vehicle_id, ignored",
    ]


def test_a_vehicle_listed_twice_is_said_and_the_last_row_kept(tmp_path):
    (tmp_path / "depot").mkdir()
    (tmp_path / "depot" / "vehicles.csv").write_text("vehicle_id,curb_mass_kg\nEV01,1500\n")
    (tmp_path / "vehicles.csv").write_text("vehicle_id,curb_mass_kg\nEV01,1600\nEV01,1650\nEV02,1400\n")
    table, warnings = read_vehicles(tmp_path)
    assert dict(table.select("vehicle_id", "curb_mass_kg").rows()) == {"EV01": 1650.0, "EV02": 1400.0}
    assert any("vehicle_table_duplicate: EV01 listed more than once; the last row kept" in w for w in warnings), warnings
    assert any(w.endswith(f"vehicle_table_duplicate: EV01 also in {tmp_path / 'depot' / 'vehicles.csv'}; this file's row kept") for w in warnings), warnings
