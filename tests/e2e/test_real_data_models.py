"""The energy models on every real data set: held-out accuracy must not get worse than recorded.

The recorded figures (docs/model_accuracy.md) come from `evpipe fit` with
parameters identified from the data alone (only the mass of the BMW and the
Peugeot comes from their spec sheets, and the BMW's is replaced by an
identified one when it drives an efficiency to its bound). Margins are 2 points: the fit is
deterministic, so a larger change is a change in the models.
"""

from __future__ import annotations

import pytest

from pipeline import run
from pipeline.models.fit import fit
from pipeline.store.query import run_query

pytestmark = pytest.mark.real_data

# adapter, folder, recorded held-out MAPE of physics_residual [%], of baseline [%], recorded max abs error of physics_residual [%]
RECORDED = [
    ("bmw-i3-tum", "bmw_i3_tum", 2.5, 19.2, 5.0),
    # 4.7 / 6.4 / 22.2 before the grade allowed for wandering GPS altitude; 4.3 / 4.8 / 10.1 before
    # the speed signal was put on GPS distance (it reads 1.4-1.6 % short on every road trip);
    # 3.7 / 4.5 / 8.4 while the correction's use was decided on one random third of the training
    # trips: held out one by one (group k-fold), it makes them worse and is not used (nor on the Peugeot, 19.6 before)
    ("motives-gecr", "motives_lab_gecr", 4.5, 4.5, 10.1),
    ("peugeot-e208-carscanner", "peugeot_e208_carscanner", 22.3, 22.3, 51.8),
]
MARGIN_PCT = 2.0


@pytest.mark.parametrize("adapter, folder, physics_residual_mape, baseline_mape, physics_residual_max", RECORDED, ids=[r[0] for r in RECORDED])
def test_heldout_accuracy_on_real_data(real_data, tmp_path, adapter, folder, physics_residual_mape, baseline_mape, physics_residual_max):
    db = tmp_path / "real.duckdb"
    run.ingest(real_data / folder, db, source=adapter, progress=False)
    fit(db)
    summary = dict(run_query(db, "select model, trip_energy_mape_pct from model_summary where vehicle_id is null").rows())
    worst = dict(run_query(db, "select model, max_abs_error_pct from model_summary where vehicle_id is null").rows())
    print(adapter, {k: round(v, 2) for k, v in summary.items()}, "max", {k: round(v, 2) for k, v in worst.items()})
    assert summary["physics_residual"] <= physics_residual_mape + MARGIN_PCT
    assert worst["physics_residual"] <= physics_residual_max + MARGIN_PCT
    assert summary["baseline"] <= baseline_mape + MARGIN_PCT
    assert summary["physics_residual"] <= summary["baseline"] + 1e-9
    rows = run_query(db, "select heldout from trip_predictions").to_series().to_list()
    assert all(rows)


def test_motives_speed_signal_is_put_on_gps_distance(real_data, tmp_path):
    """The MOTIVES car's logged speed covers 1.4-1.6 % less distance than its GPS on each of the
    three road trips (straight 10 s windows), so the ingest scales it; the chassis-dyno runs
    have no GPS and keep the speed as logged."""
    db = tmp_path / "m.duckdb"
    run.ingest(real_data / "motives_lab_gecr", db, source="motives-gecr", progress=False)
    rows = run_query(db, "select trip_id, detail from cleaning_events where rule = 'speed_scale_corrected' order by trip_id").rows()
    assert [t for t, _ in rows] == ["rw_011", "rw_026", "rw_090"], rows
    for _, detail in rows:
        assert 1.012 <= float(detail.rsplit("scaled by ", 1)[1]) <= 1.018, detail
