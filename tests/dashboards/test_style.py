"""Consumption vs driving style: classes, the calmer-style saving against a known slope, and a real browser."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.bench_dashboard_analysis import TRUTH, generate_trip_summaries
from dashboards.analysis import (
    StyleThresholds,
    calmer_style_saving,
    classify_style,
    style_pke_bounds,
)
from dashboards.app import create_app
from dashboards.pages.style import style_outputs
from pipeline.store.query import run_query

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="module")
def synthetic_db(tmp_path_factory):
    db = tmp_path_factory.mktemp("style") / "fleet.duckdb"
    generate_trip_summaries(db, n_vehicles=20, days=365, seed=6)
    return db


def test_classes_and_bounds_agree():
    th = StyleThresholds(0.2, 0.3, 0.15)
    pke = np.array([0.1, 0.2, 0.25, 0.3, 0.31, np.nan])
    assert classify_style(pke, th).tolist() == [
        "calm",
        "calm",
        "normal",
        "normal",
        "aggressive",
        "unrated",
    ]
    for cls in ("calm", "normal", "aggressive"):
        low, high = style_pke_bounds(th, cls)
        inside = (pke > (low if low is not None else -np.inf)) & (
            pke <= (high if high is not None else np.inf)
        )
        assert (classify_style(pke[inside], th) == cls).all()


def test_saving_by_hand():
    # slope 15 exactly (no noise); one 100 km trip at PKE 0.4, target 0.2: 15 * 0.2 = 3 kWh on 200 km total -> 1.5 kWh/100 km
    rng = np.random.default_rng(2)
    n = 200
    pke = rng.uniform(0.1, 0.5, n)
    speed, temp, climb = rng.uniform(20, 100, n), rng.uniform(-5, 30, n), rng.uniform(0, 20, n)
    y = 10 + 15 * pke + 0.001 * speed**2 + 0.2 * climb
    dist = np.full(n, 10.0)
    s = calmer_style_saving(y, pke, speed, temp, climb, dist, np.linspace(0, 364, n), 0.2)
    assert abs(s.slope_kwh_per_100km_per_mps2 - 15) < 1e-6
    expected_kwh = 15 * np.clip(pke - 0.2, 0, None).sum() * 10 / 100
    assert abs(s.saving_kwh_per_100km - 100 * expected_kwh / dist.sum()) < 1e-6
    assert abs(s.saving_kwh_per_year - expected_kwh * 365.25 / 365) < 1e-6


def test_outputs_on_a_fleet_with_a_known_slope(synthetic_db):
    text, scatter, bars = style_outputs(synthetic_db, "", None, None, "pke_mps2")
    thresholds = run_query(
        synthetic_db,
        "select quantile_cont(pke_mps2, 1/3) a, quantile_cont(pke_mps2, 2/3) b from trips",
    ).row(0)
    main = text[0].children
    assert main.startswith("A calmer style would save")
    saving = float(main.split("save ")[1].split(" kWh/100 km")[0])
    assert saving > 0.3  # the sign and size: PKE costs TRUTH.pke_kwh_per_100km_per_mps2 here
    slope = float(text[1].children.split("slope ")[1].split(" kWh")[0])
    assert abs(slope - TRUTH.pke_kwh_per_100km_per_mps2) < 1.5
    assert (
        f"calm ≤ {thresholds[0]:.2f}" in text[1].children
        and f"normal ≤ {thresholds[1]:.2f}" in text[1].children
    )
    per_class = dict(zip(bars.data[0].x, bars.data[0].y, strict=True))
    assert per_class["calm"] < per_class["normal"] < per_class["aggressive"]
    assert scatter.layout.xaxis.title.text.endswith("[m/s²]")
    _, scatter_brake, _ = style_outputs(synthetic_db, "", None, None, "hard_brake_share_pct")
    assert scatter_brake.layout.xaxis.title.text.endswith("[%]")


def test_empty_states(analysed_db, tmp_path):
    text, *_ = style_outputs(tmp_path / "none.duckdb", "", None, None)
    assert "No data yet" in text[0].children
    text, *_ = style_outputs(analysed_db, "", "2030-01-01", None)
    assert "No trips" in text[0].children


@pytest.mark.browser
def test_style_in_a_real_browser(dash_duo, analysed_db):
    dash_duo.start_server(create_app(analysed_db), host="127.0.0.1")
    dash_duo.driver.get(dash_duo.server_url + "/style")
    dash_duo.wait_for_text_to_equal("h2", "Consumption vs driving style", timeout=20)
    dash_duo.wait_for_contains_text("#style-saving", "calmer style would save", timeout=20)
    dash_duo.wait_for_contains_text("#style-scatter", "PKE", timeout=20)
    dash_duo.select_dcc_dropdown("#style-metric", index=2)  # hard-braking share
    dash_duo.wait_for_contains_text("#style-scatter", "hard-braking share", timeout=20)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "style.png"))
    assert [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"] == []
