"""The diagnosis on fleets of a second, independent generator (``independent_fleet.py``).

Our own simulator shares its authors' idea of the physics with the diagnosis; these
fleets do not. Each is generated, ingested, fitted and diagnosed once (about 30 s).
"""

from __future__ import annotations

import json
import re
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
    for vid, t in truth.items():
        assert slope[vid] == pytest.approx(t["heat_w_per_k"], rel=0.2), (vid, slope, t)
    assert max(slope, key=slope.get) == "BUS-04"
    # the generator's heaters draw 25 % more at a trip's start, fading with 300 s: the start-up
    # term takes it, so the steady slopes are not pulled up by it (fleet-wide: 0.25 of the mean slope)
    warm = by["auxiliary_load"].parameters["warmup_w_per_k_by_vehicle"]
    print("warm-up W/K", warm, "steady W/K", slope, "truth", {v: t["heat_w_per_k"] for v, t in truth.items()})
    assert sum(warm.values()) == pytest.approx(0.25 * sum(t["heat_w_per_k"] for t in truth.values()), rel=0.35), warm
    p = by["air_density"].parameters
    pressure = 101325.0 * (1 - 2.25577e-5 * p["at_altitude_m"]) ** 5.25588  # standard atmosphere at the fleet's altitude
    assert p["rho_kg_m3_at_0c"] == pytest.approx(pressure / (287.05 * 273.15), rel=0.02)
    assert d.final["trip_energy_mape_pct"] < 3.0 < d.baseline["trip_energy_mape_pct"]
    assert np.isfinite(d.final["power_rmse_w"])


def test_per_vehicle_idle_losses_and_cold_rolling_are_not_read_as_a_heater(outside):
    """Powertrain losses that differ by vehicle (the bus idles at 786 W, the city car at 189) and
    rolling resistance rising in the cold, nothing else. A heater with its onset at the warmest
    value searched (24 degC) took both in the first round and a rolling_speed the rest; such a
    heater now goes behind the other candidates, and the two real effects are found. (The loss
    comes back as one fleet-wide term here: per vehicle it predicted the held-out trips 0.6 %
    worse beside the unmodelled cold rolling.)"""
    d, key = outside("--seed", "107", "--effects", "powertrain_loss,rolling_temperature")
    by = {f.effect: f for f in d.findings}
    assert set(by) == {"powertrain_loss", "rolling_temperature"}, [(f.effect, f.parameters) for f in d.findings]
    # eq. (8)'s shape with the generator's exponent: Cr(0) / Cr(20) = (f_r(0) / f_r(20)) ** exponent
    f0, f20 = 0.0135, 8.53e-7 * 400 - 1.50e-4 * 20 + 0.0135
    truth_ratio = (f0 / f20) ** key["effect_parameters"]["rolling_temperature"]["shape_exponent"]
    assert by["rolling_temperature"].parameters["cr_ratio_0c_to_20c"] == pytest.approx(truth_ratio, abs=0.05)
    assert d.final["trip_energy_mape_pct"] < 0.5 * d.baseline["trip_energy_mape_pct"]


def test_regen_caps_by_vehicle_beside_rotational_inertia(outside):
    """Regen caps of about 21 (city car) to 86 kW (midibus) and a mass factor per vehicle, at 2 Hz.
    A fleet-wide cap came out 47-53 kW; per vehicle each is near its own, and the inertia is
    found beside them (not a per-vehicle copper loss standing in for the caps)."""
    d, key = outside("--seed", "106", "--rate-hz", "2", "--effects", "regen_power_limit,rotational_inertia")
    by = {f.effect: f for f in d.findings}
    assert set(by) == {"regen_power_limit", "rotational_inertia"}, [(f.effect, f.parameters) for f in d.findings]
    got = by["regen_power_limit"].parameters["max_regen_power_kw_by_vehicle"]
    spans = by["regen_power_limit"].intervals["max_regen_power_kw_by_vehicle"]  # each vehicle's profile interval
    for vid, cap_kw in key["effect_parameters"]["regen_power_limit"]["cap_kw_by_vehicle"].items():
        assert got[vid] == pytest.approx(cap_kw, rel=0.25), (vid, got)
        assert spans[vid][0] <= cap_kw <= spans[vid][1], (vid, cap_kw, spans)
    factors = key["effect_parameters"]["rotational_inertia"]["factor_by_vehicle"].values()
    assert min(factors) - 0.01 <= by["rotational_inertia"].parameters["mass_factor"] <= max(factors) + 0.01


def test_a_midibus_payload_above_two_tonnes_is_not_cut_at_the_bound(outside):
    """Per-trip payloads up to 2400 kg on the 8.5 t midibus (300-900 kg on the cars and van). At a
    flat 2000 kg bound the heaviest trip's interval ended at 2000 with the truth (2096 kg) above it;
    a trip's payload is now bounded by 0.75 x its vehicle's mass where that is higher."""
    d, key = outside("--seed", "108", "--effects", "payload_mass")
    by = {f.effect: f for f in d.findings}
    assert list(by) == ["payload_mass"], list(by)
    est = by["payload_mass"].parameters["payload_kg_by_trip"]
    ci = by["payload_mass"].intervals["payload_kg_by_trip"]
    heavy = [t for t, tr in key["trips"].items() if tr["payload_kg"] > 2000 and t in ci]
    assert heavy, "the seed must give a fitted bus trip above 2000 kg"
    for t in heavy:
        assert ci[t][0] <= key["trips"][t]["payload_kg"] <= ci[t][1], (t, ci[t], key["trips"][t]["payload_kg"])
    assert max(est.values()) > 2000.0, est
    bus = [t for t in ci if t.startswith("BUS")]
    err = [abs(est[t] - key["trips"][t]["payload_kg"]) for t in bus]
    assert np.median(err) < 400.0, err  # (a sixth of the largest payload; 320 kg on this seed)


CURB_MASS_NOTE = "cannot tell it apart from a curb mass above the vehicle table's"


def test_a_vehicle_table_whose_masses_are_5_pct_low_is_named_beside_the_inertia(outside):
    """Nothing concealed; the vehicle table gives every curb mass 5 % low (true mass +5.3 %). The
    acceleration part comes back as rotational inertia (1.05); a per-vehicle extra mass in the
    rolling and acceleration terms predicts the held-out trips as well, and the inertia finding
    now says so, with the extra mass per vehicle (before, it said nothing of the mass)."""
    d, _ = outside("--seed", "105", "--table-error", "mass=-0.05")
    by = {f.effect: f for f in d.findings}
    assert "rotational_inertia" in by, list(by)
    text = by["rotational_inertia"].explanation
    assert CURB_MASS_NOTE in text, text
    shares = {vid: float(x) for vid, x in re.findall(r"(\w+-\d+) \+(\d+\.\d) %", text.split(CURB_MASS_NOTE)[1])}
    assert len(shares) == 4 and all(2.0 < x < 8.0 for x in shares.values()), shares
    assert text.count("curb_mass_kg") == 1, text  # one note on the inertia, not two


def test_real_rotational_inertia_is_not_read_as_a_curb_mass(outside):
    """The control: inertia 1.04-1.07 concealed, the table's masses right. A per-vehicle extra mass
    would raise the rolling power too, and predicts the held-out trips worse: no mass note."""
    d, key = outside("--seed", "105", "--effects", "rotational_inertia")
    by = {f.effect: f for f in d.findings}
    assert list(by)[:1] == ["rotational_inertia"], list(by)
    truth = key["effect_parameters"]["rotational_inertia"]["factor_by_vehicle"].values()
    assert min(truth) - 0.01 < by["rotational_inertia"].parameters["mass_factor"] < max(truth) + 0.01
    assert CURB_MASS_NOTE not in by["rotational_inertia"].explanation


def test_a_heater_offset_left_on_one_vehicle_is_not_read_as_a_regen_cutoff(outside):
    """Heaters and regen caps that differ by vehicle. The heater stays one fleet-wide term (per
    vehicle it is not consistently better on these trips), so the midibus, which heats twice as
    hard, keeps a positive residual in every phase; an 18 km/h "cutoff" took its share on
    braking below 18 km/h (p 1e-4). The residual there (688 W) was no larger than where the same
    trips stand (591 W), which lost regeneration cannot explain: the cutoff is now a near miss
    that says so, and the two real effects stand."""
    d, _ = outside("--seed", "52", "--effects", "auxiliary_load,regen_power_limit")
    assert {f.effect for f in d.findings} == {"auxiliary_load", "regen_power_limit"}, [f.effect for f in d.findings]
    why = {m["effect"]: m["why_not"] for m in d.near_misses}
    assert "where the same trips stand too" in why.get("regen_low_speed_cutoff", ""), d.near_misses
