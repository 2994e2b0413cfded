"""The diagnosis on fleets of the sixth outside generator (``sixth_fleet.py``): GPS altitude that wanders.

Its altitude noise is an Ornstein-Uhlenbeck process (12 s, 2-4 m), as real GPS altitude wanders,
which consecutive samples understate threefold. Before the grade measured that correlation at
the vehicle's stops, the null fleet's baseline was 2.1 % off on held-out trips, its grade 2.6 %
RMS, and the effects below were missed. Each fleet is generated, ingested, fitted and diagnosed
once (about 30 s).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import run
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit

GENERATOR = Path(__file__).with_name("sixth_fleet.py")


@pytest.fixture(scope="module")
def sixth(tmp_path_factory):
    cache: dict[str, tuple] = {}

    def make(name: str):
        if name not in cache:
            root = tmp_path_factory.mktemp("sixth")
            subprocess.run([sys.executable, str(GENERATOR), name], check=True, capture_output=True, timeout=600, env={**os.environ, "GEN_OUT": str(root)})
            db = root / f"{name}.duckdb"
            run.ingest(root / name, db, progress=False)
            fit(db)
            cache[name] = (diagnose(db), json.loads((root / f"{name}.truth.json").read_text()), db)
        return cache[name]

    return make


def test_the_null_fleet_with_wandering_altitude_gives_nothing_and_a_close_baseline(sixth):
    """Nothing concealed, 2 Hz, four vehicle kinds: no finding (before: none either, but a baseline
    2.1 % off on held-out trips and an `unexplained` correlated with grade on most effect fleets);
    the wandering altitude is measured at the stops, and the baseline is within 1.5 %."""
    d, _, db = sixth("F01_null")
    assert [f.effect for f in d.findings] == [], [(f.effect, f.parameters) for f in d.findings]
    assert d.baseline["trip_energy_mape_pct"] < 1.5, d.baseline


def test_cold_rolling_resistance_is_not_read_as_a_heater(sixth):
    """Cr rising in the cold on a van fleet. On moving blocks the heater led (held-out gain 0.49 %
    against 0.31 %); where the van stands, the residual carries none of the 541 W a heater would
    add, so the rolling loss is named, and says so."""
    d, key, _ = sixth("F03_rolling_temperature")
    assert [f.effect for f in d.findings][:1] == ["rolling_temperature"], [(f.effect, f.parameters) for f in d.findings]
    f = d.findings[0]
    assert "not a cabin heater" in f.explanation, f.explanation
    truth = key["effect_parameters"]["rolling_temperature"]["cr_at_0c"]
    assert f.parameters["cr_at_0c"] == pytest.approx(truth, rel=0.12)
    assert "auxiliary_load" not in [x.effect for x in d.findings]


def test_rolling_resistance_by_surface_is_found_under_wandering_altitude(sixth):
    """Surface factors 1.05 / 1.15 / 1.35 / 1.40 on a quadricycle and a van: missed before (the
    grade error swamped them), found now, each factor within 0.12 of its truth."""
    d, key, _ = sixth("F04_rolling_surface")
    assert [f.effect for f in d.findings][:1] == ["rolling_surface"], [(f.effect, f.parameters) for f in d.findings]
    truth = key["effect_parameters"]["rolling_surface"]["factors"]
    for surface in ("city_smooth", "rural_smooth", "rural_coarse", "cobblestone"):
        assert d.findings[0].parameters[f"factor_{surface}"] == pytest.approx(truth[surface], abs=0.12), (surface, d.findings[0].parameters)
    assert d.final["trip_energy_mape_pct"] < 0.5 * d.baseline["trip_energy_mape_pct"]
