"""Consumption vs temperature: the curve against independent fits, the page's outputs, and a real browser."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import statsmodels.api as sm

from benchmarks.bench_dashboard_analysis import TRUTH, generate_trip_summaries
from dashboards.analysis import _temperature_design, fit_temperature_curve, spline_knots
from dashboards.app import create_app
from dashboards.pages.temperature import temperature_outputs

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="module")
def synthetic_db(tmp_path_factory):
    """30 vehicles x 120 days of synthetic trips whose temperature term is known (TRUTH)."""
    db = tmp_path_factory.mktemp("temp") / "fleet.duckdb"
    generate_trip_summaries(db, n_vehicles=30, days=365, seed=4)
    return db


def test_curve_matches_statsmodels_and_a_cubic_polyfit():
    rng = np.random.default_rng(0)
    t = rng.uniform(-15, 35, 3000)
    y = 14 + TRUTH.temperature_term(t) + rng.normal(0, 1.0, t.size)
    curve = fit_temperature_curve(t, y)
    # same model through statsmodels (the independent implementation of OLS and its bands)
    knots = spline_knots(t, 5)
    res = sm.OLS(y, _temperature_design(t, knots)).fit()
    pred = res.get_prediction(_temperature_design(curve.temp_c, knots)).summary_frame(alpha=0.05)
    np.testing.assert_allclose(curve.kwh_per_100km, pred["mean"], rtol=1e-9)
    np.testing.assert_allclose(curve.mean_low, pred["mean_ci_lower"], rtol=1e-9)
    np.testing.assert_allclose(curve.obs_high, pred["obs_ci_upper"], rtol=1e-9)
    # a plain cubic polynomial (numpy) agrees within 0.5 kWh/100 km inside the data, and the U is there
    poly = np.poly1d(np.polyfit(t, y, 3))
    for temp in (-10.0, 0.0, 20.0, 30.0):
        assert abs(float(curve.at(temp)) - poly(temp)) < 0.5
        assert abs(float(curve.at(temp)) - (14 + TRUTH.temperature_term(temp))) < 0.5
    assert 12 <= curve.minimum_temp_c <= 26
    assert curve.at(-10.0) > curve.at(20.0) + 5 and curve.at(34.0) > curve.at(20.0) + 1


def test_outputs_show_the_u_and_follow_the_selectors(synthetic_db):
    fig, summary = temperature_outputs(synthetic_db, "", None, None, "surface", "mean", ["speed"])
    names = [d.name or "" for d in fig.data]
    assert "highway" in names and any(n.startswith("fitted curve") for n in names)
    curve = next(d for d in fig.data if (d.name or "").startswith("fitted curve"))
    y = np.asarray(curve.y)
    x = np.asarray(curve.x)
    assert y[0] > y.min() + 3 and y[-1] > y.min() + 0.5  # cold and hot both cost more
    assert 12 <= x[np.argmin(y)] <= 26 and "lowest consumption at" in summary
    markers = sum(len(d.x) for d in fig.data if d.type == "scattergl")
    assert 3000 < markers < 5000  # a sample of ~4000, not every trip
    assert all(
        t.startswith("EV") and "/" in t for d in fig.data if d.type == "scattergl" for t in d.text
    )
    fig_style, _ = temperature_outputs(synthetic_db, "", None, None, "style", "prediction", [])
    assert {"calm", "normal", "aggressive"} <= {d.name for d in fig_style.data}
    band_mean = next(d for d in fig.data if (d.name or "").startswith("95 %"))
    band_obs = next(d for d in fig_style.data if (d.name or "").startswith("95 %"))
    assert "prediction" in band_obs.name and "mean" in band_mean.name
    assert fig.layout.xaxis.title.text.endswith("[°C]") and fig.layout.yaxis.title.text.endswith(
        "[kWh/100 km]"
    )


def test_empty_states(analysed_db, tmp_path):
    fig, msg = temperature_outputs(tmp_path / "none.duckdb", "", None, None)
    assert "No data yet" in msg and "No data yet" in fig.layout.annotations[0].text
    fig, msg = temperature_outputs(analysed_db, "", "2030-01-01", "2030-02-01")
    assert "No trips" in msg
    fig, msg = temperature_outputs(analysed_db, "", None, None)
    assert "Fit over" in msg


@pytest.mark.browser
def test_temperature_in_a_real_browser(dash_duo, analysed_db):
    dash_duo.start_server(create_app(analysed_db), host="127.0.0.1")
    dash_duo.driver.get(dash_duo.server_url + "/temperature")
    dash_duo.wait_for_text_to_equal("h2", "Consumption vs temperature", timeout=20)
    dash_duo.wait_for_element("#temperature-scatter .main-svg", timeout=20)
    dash_duo.wait_for_contains_text("#temperature-scatter", "main road surface", timeout=20)
    # switch the colouring to driving style: the legend follows
    dash_duo.find_elements("#temperature-colour input")[1].click()
    dash_duo.wait_for_contains_text("#temperature-scatter", "driving style", timeout=20)
    assert "Fit over" in dash_duo.find_element("#temperature-summary").text
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "temperature.png"))
    assert [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"] == []
