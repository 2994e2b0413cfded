"""The diagnosis on fleets of the tenth outside generator (``tenth_fleet.py``), a trial's, written from the spec alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from pipeline import run
from pipeline.diagnose.report import markdown_summary
from pipeline.diagnose.run import diagnose
from pipeline.models.fit import fit

GENERATOR = Path(__file__).with_name("tenth_fleet.py")


def _diagnosed(tmp_path: Path, *args: str):
    fleet = tmp_path / "fleet"
    subprocess.run([sys.executable, str(GENERATOR), str(fleet), *args], check=True, capture_output=True, timeout=600)
    db = tmp_path / "fleet.duckdb"
    run.ingest(fleet, db, progress=False)
    fit(db)
    return diagnose(db)


def test_a_heater_on_one_van_is_named_or_said_to_be_indistinguishable(tmp_path):
    """8 trips of a 3.1 t van at 2 Hz, 3 of them below the heater's 10 degC. rolling_temperature
    came first at a permutation p of 0.02 over the 5 trips it acts on, and the report did not
    say that the heater, which gained more (12.6 % against 10.0 %) at p 0.09, could explain it."""
    d = _diagnosed(tmp_path, "--effect", "heater", "--seed", "22", "--fleet", "VAN1", "--rate", "2", "--trips", "8")
    first = d.findings[0]
    assert first.effect in ("auxiliary_load", "rolling_temperature"), [f.effect for f in d.findings]
    if first.effect == "rolling_temperature":
        assert "auxiliary_load" in first.alternatives
        assert "cannot tell it apart from auxiliary_load" in markdown_summary(d)


def test_a_regen_cutoff_beside_a_regen_scale_does_not_call_the_vehicle_table_wrong(tmp_path):
    """A 15 km/h cutoff on the mixed fleet, seed 13: dropped beside a scale of each vehicle's
    regenerated power, the report said "read it as the table's regen efficiency being off" of a
    table that was exactly the generator's."""
    d = _diagnosed(tmp_path, "--effect", "cutoff", "--seed", "13")
    md = markdown_summary(d)
    assert "being off" not in md
    cutoff = [f for f in d.findings if f.effect == "regen_low_speed_cutoff"]
    missed = {m["effect"]: m["why_not"] for m in d.near_misses}
    assert cutoff or "cannot tell this limit from a regen efficiency" in missed.get("regen_low_speed_cutoff", ""), (md, missed)
