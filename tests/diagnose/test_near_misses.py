"""Too few trips to accept a finding: the report names the closest candidates, why not, and what they would say."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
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


def test_a_threshold_at_the_end_of_its_grid_is_called_a_bound():
    """An outside fleet's near miss read "max_regen_power_kw = 5": the foot of the 5-100 kW grid,
    where the profile stopped, not a cap anyone measured. The report says so; inside the grid it
    says nothing, and for the heater it names whichever of its two thresholds sits at an end."""
    from pipeline.diagnose.run import _grid_edge_note
    from pipeline.diagnose.terms import TERMS

    term = {t.effect: t for t in TERMS}
    cap = _grid_edge_note(term["regen_power_limit"], 5.0)
    assert "max_regen_power_kw = 5 is the lowest value searched (5 to 100)" in cap and "not an estimate" in cap
    assert "highest value searched" in _grid_edge_note(term["regen_low_speed_cutoff"], 25.0)
    assert _grid_edge_note(term["regen_power_limit"], 41.0) == ""
    assert _grid_edge_note(term["rotational_inertia"], None) == ""
    heater = _grid_edge_note(term["auxiliary_load"], (24.0, 30.0))
    assert heater.startswith("heating_below_c = 24 is the highest") and "cooling_above_c" not in heater


def test_a_threshold_the_data_hardly_place_is_said_to_be_so():
    from pipeline.diagnose.run import _wide_threshold_note
    from pipeline.diagnose.terms import TERMS

    cutoff = next(t for t in TERMS if t.effect == "regen_low_speed_cutoff")
    assert "hardly place `cutoff_speed_kmh`: its interval 3.5 to 25.5" in _wide_threshold_note(cutoff, (3.5, 25.5))
    assert _wide_threshold_note(cutoff, (8.0, 17.5)) == ""  # the matrix's seed 1: 9.5 of the 21 km/h searched
    assert _wide_threshold_note(cutoff, None) == ""


def test_a_finding_never_leaves_the_held_out_fit_worse_than_the_stored_baseline(tmp_path):
    """A trial's fleet (the CLI's `simulate --seed 3 --vehicles 3 --trips 6 --conceal regen_low_speed_cutoff`):
    the cutoff beat its null beside the base model, which re-fits EV03's identified aux, Cr and
    CdA and loses on held-out trips doing so (MAPE 1.70 -> 1.86 %), and was reported as a finding
    that took the held-out figures from 1.70 % / 2218 W to 1.74 % / 2226 W. It now stands without
    that re-fit, and improves both."""
    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=3, n_vehicles=3, trips_per_vehicle=6, conceal=("regen_low_speed_cutoff",)))
    db = tmp_path / "fleet.duckdb"
    run.ingest(sim.out_dir, db, progress=False)
    fit(db)
    d = diagnose(db)
    assert [f.effect for f in d.findings] == ["regen_low_speed_cutoff"]
    assert d.final["trip_energy_mape_pct"] < d.baseline["trip_energy_mape_pct"] and d.final["power_rmse_w"] <= d.baseline["power_rmse_w"], (d.baseline, d.final)
    assert not d.refit_identified and "they stand without that re-fit" in markdown_summary(d)


def test_a_fleet_without_ambient_temperature_says_which_effects_it_cannot_test(tmp_path):
    """A trial blanked `ambient_temp_c` of a fleet with a heater: trips 17-26 % over their
    prediction, and the report said "Nothing is missing ... the baseline explains the data"."""
    from pipeline.ingest import native

    sim = simulate_fleet(tmp_path / "fleet", SimulationConfig(seed=5, n_vehicles=2, trips_per_vehicle=6, defects=False, conceal=("auxiliary_load",)))
    src = tmp_path / "blank"
    src.mkdir()
    (src / "vehicles.csv").write_bytes((sim.out_dir / "vehicles.csv").read_bytes())
    for i, f in enumerate(sorted(p for p in sim.out_dir.rglob("*") if p.is_file() and p.name != "vehicles.csv")):
        frame, _ = native.read_file(f)
        frame.with_columns(ambient_temp_c=pl.lit(None, pl.Float64)).write_parquet(src / f"log{i:02d}.parquet")
    db = tmp_path / "fleet.duckdb"
    run.ingest(src, db, progress=False)
    fit(db)
    d = diagnose(db)
    assert "auxiliary_load" not in [f.effect for f in d.findings]
    assert d.untestable and "`auxiliary_load`, `rolling_temperature`, `air_density`: no sample with battery data logs `ambient_temp_c`" in d.untestable[0]
    md = markdown_summary(d)
    assert "Nothing is missing" not in md and "## Not testable with these data" in md and "ambient_temp_c" in md


def test_a_surface_no_battery_trip_drove_on_has_a_null_factor():
    """A trial's gravel fleet reported `factor_cobblestone = 1` with no cobblestone sample."""
    from pipeline.diagnose.run import _unidentified_note, _unidentified_parameters
    from pipeline.diagnose.terms import TERM_BY_EFFECT

    term = TERM_BY_EFFECT["rolling_surface"]
    unknown = _unidentified_parameters(term, None, ["extra_cobblestone"])
    assert unknown == ["factor_cobblestone"]
    params = term.parameters({n: 0.3 if n == "extra_rural_coarse" else 0.0 for n in term.names}, None, {}) | dict.fromkeys(unknown)
    assert "cobblestone" not in term.explanation(params) and "rural_coarse x1.30" in term.explanation(params)
    assert _unidentified_note(term, None, unknown, np.array([10.0])) == "no trip with battery data drove on cobblestone, so its factor is null"


def test_a_heater_without_cooling_is_not_said_to_act_in_the_heat():
    from pipeline.diagnose.run import _aux_where

    params = {"heating_below_c": 12.0, "cooling_above_c": 18.0, "heating_w_per_k": 120.0, "cooling_w_per_k": 0.0}
    assert _aux_where((12.0, 18.0), params) == "all samples, more below 12.0 degC, standing included"
    assert _aux_where((12.0, 18.0), params | {"cooling_w_per_k": 40.0}) == "all samples, more below 12.0 degC and above 18.0 degC, standing included"
