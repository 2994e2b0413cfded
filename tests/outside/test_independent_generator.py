"""The diagnosis on fleets of a second, independent generator (``independent_fleet.py``).

Our own simulator shares its authors' idea of the physics with the diagnosis; these
fleets do not. Each is generated, ingested, fitted and diagnosed once (about 30 s).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline import run
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit

GENERATOR = Path(__file__).with_name("independent_fleet.py")


@pytest.fixture(scope="module")
def outside(tmp_path_factory):
    cache: dict[tuple[str, ...], tuple] = {}

    def make(*args: str):
        if args not in cache:
            root = tmp_path_factory.mktemp("outside")
            subprocess.run([sys.executable, str(GENERATOR), str(root / "fleet"), str(root / "key"), *args], check=True, capture_output=True, timeout=600)
            db = root / "fleet.duckdb"
            run.ingest(root / "fleet", db, progress=False)
            fit(db)
            cache[args] = (diagnose(db), json.loads((root / "key" / "key.json").read_text()))
        return cache[args]

    return make


def test_a_null_fleet_with_3_m_of_altitude_noise_gives_no_false_regen_cutoff(outside):
    """No concealed effect, 2 Hz, 3 m of GPS altitude noise: the derived grade and acceleration
    cross the drive / regen kink, and with a cutoff free to lose any share of the recovery, a
    "cutoff" at the 25 km/h end of the grid took a fifth of it (p 1e-5). A cutoff must now lose at
    least half the recovery below it, its null staying free to be absent: nothing is found."""
    d, _ = outside("--seed", "102", "--rate-hz", "2", "--alt-noise", "3")
    assert [f.effect for f in d.findings] == [], [(f.effect, f.parameters) for f in d.findings]


def test_air_density_beside_heaters_that_differ_by_vehicle(outside):
    """The midibus heats 3.2 times as hard as the cars. One fleet-wide heater (onset at the 12 degC
    end of its grid) left trip MAPE at 10.4 % and air density unfound; fitted per vehicle, each
    heating slope comes out near its vehicle's, and air density is found beside it."""
    d, key = outside("--seed", "105", "--effects", "air_density,auxiliary_load")
    by = {f.effect: f for f in d.findings}
    assert list(by)[:2] == ["auxiliary_load", "air_density"], list(by)
    slope = by["auxiliary_load"].parameters["heating_w_per_k_by_vehicle"]
    truth = key["effect_parameters"]["auxiliary_load"]["by_vehicle"]
    for vid, t in truth.items():  # (the generator's warm-up boost makes the first minutes' heating 25 % higher)
        assert slope[vid] == pytest.approx(t["heat_w_per_k"], rel=0.2), (vid, slope, t)
    assert max(slope, key=slope.get) == "BUS-04"
    p = by["air_density"].parameters
    pressure = 101325.0 * (1 - 2.25577e-5 * p["at_altitude_m"]) ** 5.25588  # standard atmosphere at the fleet's altitude
    assert p["rho_kg_m3_at_0c"] == pytest.approx(pressure / (287.05 * 273.15), rel=0.02)
    assert d.final["trip_energy_mape_pct"] < 3.0 < d.baseline["trip_energy_mape_pct"]
    assert np.isfinite(d.final["power_rmse_w"])
