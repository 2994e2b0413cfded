"""Fleets with concealed physics, ingested, fitted and diagnosed once per effect."""

from __future__ import annotations

import json

import pytest

from pipeline import run
from pipeline.diagnose.report import report_dict
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit
from pipeline.simulate import SimulationConfig, simulate_fleet


class Case:
    def __init__(self, sim, db, diagnosis):
        self.sim, self.db, self.diagnosis = sim, db, diagnosis
        self.report = report_dict(diagnosis)
        self.key = json.loads((sim.truth_dir / "concealed.json").read_text())["effects"]
        # every report: a finding is never "indistinguishable" from another finding of the same
        # report (the matrix's air_density + rolling_temperature, seed 2, said so of both)
        for f in self.report["findings"]:
            assert not set(f["evidence"]["indistinguishable_from"]) & set(self.names), (f["effect"], f["evidence"]["indistinguishable_from"], self.names)

    @property
    def names(self) -> list[str]:
        return [f["effect"] for f in self.report["findings"]]

    def finding(self, effect: str) -> dict:
        return next(f for f in self.report["findings"] if f["effect"] == effect)

    def truth(self, effect: str) -> dict:
        return next(e for e in self.key if e["effect"] == effect)["parameters"]


@pytest.fixture(scope="session")
def concealed(tmp_path_factory):
    cache: dict[tuple, Case] = {}

    def make(conceal: tuple[str, ...], seed: int = 1, **cfg) -> Case:
        k = (conceal, seed, tuple(sorted(cfg.items())))
        if k not in cache:
            root = tmp_path_factory.mktemp("diag")
            sim = simulate_fleet(root / "fleet", SimulationConfig(seed=seed, n_vehicles=4, trips_per_vehicle=10, conceal=conceal, **cfg))
            db = root / "fleet.duckdb"
            run.ingest(sim.out_dir, db, progress=False)
            fit(db)
            cache[k] = Case(sim, db, diagnose(db))
        return cache[k]

    return make
