"""The diagnosis on fleets of the eighth outside generator (``eighth_fleet.py``): a city bus beside a van and a car.

A 13.2 t city bus at 1 Hz never faster than about 60 km/h, a delivery van at 2 Hz, a compact
car at 5 Hz on hills; speed rounded to 1 km/h, SOC to 0.5 %. Each fleet is generated, ingested,
fitted and diagnosed once (10-40 s).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline import run
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit

GENERATOR = Path(__file__).with_name("eighth_fleet.py")


@pytest.fixture(scope="module")
def eighth(tmp_path_factory):
    cache: dict[tuple, tuple] = {}

    def make(name: str, env: dict | None = None, only_vehicle: str | None = None):
        key = (name, tuple(sorted((env or {}).items())), only_vehicle)
        if key not in cache:
            root = tmp_path_factory.mktemp("eighth")
            import os

            subprocess.run([sys.executable, str(GENERATOR), str(root), "--only", name], check=True, capture_output=True, timeout=600, env={**os.environ, **(env or {})})
            fleet = root / "fleets" / name
            if only_vehicle:  # one vehicle's folder and the vehicle table
                sub = root / "subset"
                sub.mkdir()
                shutil.copytree(fleet / only_vehicle, sub / only_vehicle)
                shutil.copy(fleet / "vehicles.csv", sub / "vehicles.csv")
                fleet = sub
            db = root / "fleet.duckdb"
            run.ingest(fleet, db, progress=False)
            fit(db)
            cache[key] = (diagnose(db), json.loads((root / "keys" / f"{name}.json").read_text()))
        return cache[key]

    return make


def test_a_strong_wind_gives_wind_and_no_soc_limit(eighth):
    """Per-trip winds twice the generator's default: wind was found, and beside it a "regen SOC
    limit" losing 5 % of the recovery above 94.5 % SOC (its threshold's interval 79.5-95.5 %,
    accepted on 6 trips). A limit now loses at least half of the recovery above its threshold,
    as a cutoff does below its own: only the wind is found."""
    d, _ = eighth("wind", env={"GEN8_WIND_SCALE": "2"})
    assert [f.effect for f in d.findings] == ["wind"], [(f.effect, f.parameters) for f in d.findings]
    # each finding's held-out gain by vehicle, in the JSON and the Markdown (the bus's 7 kW block
    # error beside the car's 1-2 kW: the split says whose trips the gain is on)
    from pipeline.diagnose.report import markdown_summary, report_dict

    by_vehicle = report_dict(d)["findings"][0]["evidence"]["improvement_by_vehicle"]
    assert set(by_vehicle) == {"BUS1", "VAN1", "CAR1"} and by_vehicle == d.findings[0].by_vehicle
    assert abs(sum(v["share_of_improvement_pct"] for v in by_vehicle.values()) - 100.0) < 0.5, by_vehicle
    assert "- by vehicle, held-out gain on its own trips" in markdown_summary(d)


def test_a_city_bus_rolling_speed_is_tested_on_its_own_trips(eighth):
    """Cr rising with speed (1/160 per km/h) on the city bus alone, which never reaches 72 km/h:
    the candidate's consistency was taken over the trips with samples above 20 m/s, none, and it
    was turned down with "p = 1 over the 0 battery trips where it acts" at a 3.8 % held-out gain.
    It acts wherever the bus rolls: it is tested over the bus's battery trips, and its
    coefficient (near miss or finding) is within 15 % of the truth."""
    d, key = eighth("rollspeed", only_vehicle="bus")
    found = {f.effect: f.parameters for f in d.findings}
    near = {m["effect"]: m for m in d.near_misses}
    assert "rolling_speed" in found or "rolling_speed" in near, ([f.effect for f in d.findings], list(near))
    if "rolling_speed" in near:
        assert "over the 0 battery trips" not in near["rolling_speed"]["why_not"], near["rolling_speed"]["why_not"]
        coef = near["rolling_speed"]["parameters_if_accepted"]["speed_coefficient_per_kmh"]
    else:
        coef = found["rolling_speed"]["speed_coefficient_per_kmh"]
    assert coef == pytest.approx(1.0 / 160.0, rel=0.15), coef

