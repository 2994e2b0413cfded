"""``unexplained``: structure beyond the catalogue is reported, noise is not."""

from __future__ import annotations

import numpy as np

from pipeline.diagnose import select as sel
from pipeline.diagnose.unexplained import FEATURES, find_unexplained


def _blocks(n_trips=30, per_trip=80, seed=0):
    rng = np.random.default_rng(seed)
    n = n_trips * per_trip
    trip = np.repeat(np.arange(n_trips), per_trip)
    X = np.column_stack([rng.uniform(0, 35, n), rng.normal(0, 0.5, n), rng.normal(0, 2, n), np.repeat(rng.uniform(-5, 30, n_trips), per_trip), rng.uniform(20, 90, n), rng.uniform(0, 360, n)])
    b = sel.Blocks(y=np.zeros(n), dur=np.full(n, 10.0), trip=trip, vehicle=np.zeros(n), fold=trip % 5, half=np.arange(n) % 2, of_sample=np.arange(n), dt=np.ones(n))
    return X, b, rng


def test_structure_no_catalogue_term_has_is_reported_with_its_covariate():
    X, b, rng = _blocks()
    # a bump in power between 15 and 25 m/s that no catalogue term has the shape of
    remaining = 1500.0 * np.exp(-(((X[:, 0] - 20.0) / 3.0) ** 2)) + rng.normal(0, 500, X.shape[0])
    out = find_unexplained(X, FEATURES, remaining, b, 30)
    assert out is not None and out["gain_pct"] > out["null_gain_pct"] + 1
    assert "speed_mps" in out["correlates_with"] or out["gain_pct"] > 10


def test_noise_is_not_reported():
    X, b, rng = _blocks(seed=1)
    assert find_unexplained(X, FEATURES, rng.normal(0, 800, X.shape[0]), b, 30) is None


def test_unexplained_following_the_grade_points_at_gps_altitude():
    from pipeline.diagnose.run import _unexplained_hint

    assert "`grade_bias`" in _unexplained_hint({"grade_pct": -0.3, "ambient_temp_c": -0.11})
    assert _unexplained_hint({"speed_mps": 0.4, "grade_pct": -0.2}) == ""  # grade is not what it follows most
    assert _unexplained_hint({"grade_pct": 0.05}) == "" and _unexplained_hint({}) == ""
