"""Too few trips to accept a finding: the report names the closest candidates, why not, and what they would say."""

from __future__ import annotations

import json

import pytest

from pipeline import run
from pipeline.diagnose.report import markdown_summary
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit
from pipeline.simulate import SimulationConfig, simulate_fleet


@pytest.fixture(scope="module")
def four_trip_heater_fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("near")
    sim = simulate_fleet(root / "fleet", SimulationConfig(seed=4, n_vehicles=1, trips_per_vehicle=4, defects=False, conceal=("auxiliary_load",)))
    db = root / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    truth = json.loads((sim.truth_dir / "concealed.json").read_text())["effects"][0]["parameters"]
    return diagnose(db), truth


def test_heater_on_four_trips_is_a_near_miss_not_a_finding(four_trip_heater_fleet):
    d, truth = four_trip_heater_fleet
    # four trips cannot reach p < 0.01 with a one-sided signed-rank test (its floor is 1/16)
    assert [f.effect for f in d.findings if f.effect != "unexplained"] == []
    names = [m["effect"] for m in d.near_misses]
    assert "auxiliary_load" in names, d.near_misses
    m = d.near_misses[names.index("auxiliary_load")]
    assert "needs < 0.01" in m["why_not"] and m["p_value"] >= 0.01
    got = m["parameters_if_accepted"]["aux_power_w_at_0c"]
    assert got == pytest.approx(truth["aux_power_w_at_0c"], rel=0.35)
    summary = markdown_summary(d)
    assert "No finding is established" in summary and "`auxiliary_load` (not accepted)" in summary
