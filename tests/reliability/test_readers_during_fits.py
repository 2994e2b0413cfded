"""Readers on the state before a fit or a diagnosis keep their per-sample files; old generations still go.

`evpipe fit` writes ``<db>.predictions/fit_<N>/`` and `evpipe diagnose`
``<db>.predictions/diagnosed/run_<stamp>/`` before publishing the database
that names them. A reader that attached the database before the publish
still reads the previous generation's files: deleting those right after the
publish made its query fail ('Cannot open file') or return no rows (a trial:
2 of 4 fits during a query loop, and a dashboard request spanning a fit).
"""

from __future__ import annotations

from types import SimpleNamespace

import polars as pl
import pytest

from pipeline import run
from pipeline.diagnose.report import store_report
from pipeline.models.fit import fit
from pipeline.store.db import connect_readonly
from pipeline.store.paths import diagnosed_dir, predictions_dir
from tests.reliability.helpers import large_fleet, q


@pytest.fixture
def fitted_db(tmp_path):
    db = tmp_path / "fleet.duckdb"
    run.ingest(large_fleet(tmp_path / "logs", n_files=3, n_rows=300), db, progress=False)
    fit(db, folds=2)
    return db


def _fit_folders(db) -> list[str]:
    return sorted(p.name for p in predictions_dir(db).glob("fit_*"))


def test_a_reader_attached_before_a_fit_still_reads_its_predictions(fitted_db):
    con = connect_readonly(fitted_db)  # one dashboard request, attached before the nightly fit publishes
    try:
        before = con.sql("select count(*), round(sum(power_baseline_w), 3) from sample_predictions").fetchall()
        assert before[0][0] == q(fitted_db, "select count(*) from samples")[0][0]
        fit(fitted_db, folds=2)
        assert con.sql("select count(*), round(sum(power_baseline_w), 3) from sample_predictions").fetchall() == before
    finally:
        con.close()
    assert q(fitted_db, "select max(fit_id), count(*) from sample_predictions") == [(2, before[0][0])]


def test_after_three_fits_two_generations_remain(fitted_db):
    (predictions_dir(fitted_db) / "fit_99").mkdir()  # a fit killed before it published
    for _ in range(2):
        fit(fitted_db, folds=2)
    assert _fit_folders(fitted_db) == ["fit_2", "fit_3"]  # the current fit and the one it replaced


def _stand_in_diagnosis(db, offset_w: float) -> SimpleNamespace:
    """A diagnosis of the stored fit (baseline power + ``offset_w``), enough for ``store_report``."""
    power = q(db, "select vehicle_id, trip_id, sample_index, power_baseline_w from sample_predictions")
    trips = q(db, "select vehicle_id, trip_id, energy_kwh_measured, energy_kwh_predicted from trip_predictions where model = 'baseline'")
    return SimpleNamespace(
        dataset="stand-in", n_trips=len(trips), findings=[], locations=pl.DataFrame(),
        trip_rows=[{"vehicle_id": v, "trip_id": t, "model": "diagnosed", "energy_kwh_measured": m, "energy_kwh_predicted": p, "heldout": True} for v, t, m, p in trips],
        sample_power=pl.DataFrame(power, schema=["vehicle_id", "trip_id", "sample_index", "power_diagnosed_w"], orient="row").with_columns(pl.col("power_diagnosed_w") + offset_w),
        fit_id=q(db, "select max(fit_id) from fit_runs")[0][0],
    )  # fmt: skip


def test_a_reader_attached_before_a_diagnosis_still_reads_the_one_before(fitted_db):
    store_report(fitted_db, _stand_in_diagnosis(fitted_db, 1000.0), {}, "")
    con = connect_readonly(fitted_db)
    try:
        before = con.sql("select count(*), round(sum(power_diagnosed_w), 3) from sample_diagnosed").fetchall()
        assert before[0][0] > 0
        store_report(fitted_db, _stand_in_diagnosis(fitted_db, 2000.0), {}, "")
        assert con.sql("select count(*), round(sum(power_diagnosed_w), 3) from sample_diagnosed").fetchall() == before
    finally:
        con.close()
    store_report(fitted_db, _stand_in_diagnosis(fitted_db, 3000.0), {}, "")
    assert len(list(diagnosed_dir(fitted_db).glob("run_*"))) == 2  # the third diagnosis removed the first's files
    n, total = q(fitted_db, "select count(*), sum(power_diagnosed_w) from sample_diagnosed")[0]
    assert n == before[0][0] and total == pytest.approx(before[0][1] + 2000.0 * n)
