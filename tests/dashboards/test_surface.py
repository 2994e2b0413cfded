"""Consumption vs road surface: normalised effects against a fleet with known surface costs, and a real browser."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import statsmodels.api as sm

from benchmarks.bench_dashboard_analysis import TRUTH, generate_trip_summaries
from dashboards.analysis import ols
from dashboards.app import create_app
from dashboards.pages.surface import surface_outputs

ARTIFACTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"


@pytest.fixture(scope="module")
def synthetic_db(tmp_path_factory):
    """40 vehicles x a year of synthetic trips with known surface and condition costs (TRUTH)."""
    db = tmp_path_factory.mktemp("surface") / "fleet.duckdb"
    generate_trip_summaries(db, n_vehicles=40, days=365, seed=5)
    return db


def test_ols_hc1_matches_statsmodels():
    rng = np.random.default_rng(1)
    x = np.column_stack([np.ones(500), rng.normal(size=500), rng.uniform(0, 100, 500) ** 2])
    y = x @ [1.0, 2.0, 1e-3] + rng.normal(size=500) * (1 + np.abs(x[:, 1]))
    mine = ols(y, x, robust=True)
    ref = sm.OLS(y, x).fit(cov_type="HC1", use_t=True)
    np.testing.assert_allclose(mine.params, ref.params, rtol=1e-8)
    np.testing.assert_allclose(np.column_stack(mine.conf_int()), ref.conf_int(), rtol=1e-7)
    assert ols(y, np.column_stack([x, 2 * x[:, 1]])) is None  # collinear: refused, not a pinv guess


def test_normalised_effects_recover_the_known_costs(synthetic_db):
    dist, surf, cond, summary = surface_outputs(synthetic_db, "", None, None, "surface")
    raw, adjusted = (dict(zip(d.x, d.y, strict=True)) for d in surf.data)
    lo_hi = {n: c for n, c in zip(surf.data[1].x, surf.data[1].customdata, strict=True)}
    truth = TRUTH.surface_kwh_per_100km
    for name in ("city_smooth", "rural_smooth", "rural_coarse", "cobblestone"):
        effect = adjusted[name] - adjusted["highway"]
        assert abs(effect - truth[name]) < 0.4, (name, effect)
    # cobbles cost more than smooth city streets once speed and style are held fixed
    assert lo_hi["cobblestone"][0] > adjusted["city_smooth"]
    # raw figures are confounded by the routes: city streets look dearer than motorways' slow-speed truth
    assert abs((raw["city_smooth"] - raw["highway"]) - truth["city_smooth"]) > 0.5
    conds = dict(zip(cond.data[1].x, cond.data[1].y, strict=True))
    for name in ("wet", "snow", "ice"):
        assert abs(conds[name] - TRUTH.condition_kwh_per_100km[name]) < 0.4, name
    raw_snow = dict(zip(cond.data[0].x, cond.data[0].y, strict=True))["snow"]
    assert raw_snow > conds["snow"] + 1  # cold weather leaks into the raw snow figure
    assert "relative to highway" in summary
    assert dist.data[0].type == "box" and set(dist.data[0].x) <= {
        "highway",
        "city_smooth",
        "rural_smooth",
        "rural_coarse",
        "cobblestone",
    }
    assert surf.layout.yaxis.title.text.endswith("[kWh/100 km]")


def test_small_fleet_and_empty_states(analysed_db, tmp_path):
    dist, surf, cond, summary = surface_outputs(analysed_db, "", None, None, "condition")
    assert "too few trips" in summary and len(surf.data) == 1  # raw only, said so
    assert set(dist.data[0].x) <= {"dry", "wet", "snow", "ice"}
    *_, msg = surface_outputs(analysed_db, "", "2030-01-01", None)
    assert "No trips" in msg
    *_, msg = surface_outputs(tmp_path / "none.duckdb", "", None, None)
    assert "No data yet" in msg


def test_little_driven_surfaces_are_not_drawn_and_a_fleet_without_surfaces_says_so(analysed_db, tmp_path):
    """A surface with a few km in the selection is named in the subtitle, not drawn as a bar of
    55 +- 100 kWh/100 km; a database whose trips log no surface says that, not "match these filters"."""
    import shutil

    import duckdb

    from dashboards.figures.surface import MIN_EXPOSURE_KM
    from pipeline.store.query import run_query

    _, surf, _, _ = surface_outputs(analysed_db, "", None, None, "surface")
    km = dict(run_query(analysed_db, "select 'highway', sum(distance_km * share_highway_pct) / 100 from trips where has_battery_data union all "
                        "select 'cobblestone', sum(distance_km * share_cobblestone_pct) / 100 from trips where has_battery_data union all "
                        "select 'city_smooth', sum(distance_km * share_city_smooth_pct) / 100 from trips where has_battery_data union all "
                        "select 'rural_smooth', sum(distance_km * share_rural_smooth_pct) / 100 from trips where has_battery_data union all "
                        "select 'rural_coarse', sum(distance_km * share_rural_coarse_pct) / 100 from trips where has_battery_data").rows())
    floor = MIN_EXPOSURE_KM
    drawn = set(surf.data[0].x)
    assert drawn and all(km[name] >= floor for name in drawn)
    assert all(low > 0 for low, _, _ in surf.data[0].customdata)  # no level whose interval reaches 0
    little = {n for n, v in km.items() if v and 0 < v < floor}
    for name in little:
        assert name not in drawn and name in surf.layout.title.text
    assert set(km) - drawn - {n for n, v in km.items() if not v} <= {n for n in km if n in surf.layout.title.text}  # every hidden one is named

    db = tmp_path / "nosurface.duckdb"
    shutil.copy(analysed_db, db)
    con = duckdb.connect(str(db))
    con.execute("update trips set " + ", ".join(f"share_{s}_pct = null" for s in ("highway", "city_smooth", "rural_smooth", "rural_coarse", "cobblestone")))
    con.close()
    dist, surf, cond, summary = surface_outputs(db, "", None, None, "surface")
    assert "logs road_surface" in summary and "match these filters" not in summary
    assert "logs road_surface" in dist.layout.annotations[0].text
    dist_condition, *_ = surface_outputs(db, "", None, None, "condition")
    assert dist_condition.data  # conditions are still logged: their distribution is drawn


@pytest.mark.browser
def test_surface_in_a_real_browser(dash_duo, analysed_db):
    dash_duo.start_server(create_app(analysed_db), host="127.0.0.1")
    dash_duo.driver.get(dash_duo.server_url + "/surface")
    dash_duo.wait_for_text_to_equal("h2", "Consumption vs road surface", timeout=20)
    dash_duo.wait_for_contains_text("#surface-distribution", "main road surface", timeout=20)
    dash_duo.find_elements("#surface-grouping input")[1].click()
    dash_duo.wait_for_contains_text("#surface-distribution", "main road condition", timeout=20)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    dash_duo.driver.save_screenshot(str(ARTIFACTS / "surface.png"))
    assert [e for e in dash_duo.get_logs() or [] if e.get("level") == "SEVERE"] == []


def test_a_surface_driven_for_a_few_km_is_named_not_drawn():
    from dashboards.analysis import Effect, SurfaceEffects
    from dashboards.figures.surface import effects_figure

    surfaces = (
        Effect("highway", 16.0, 15.0, 17.0, 16.2, 15.4, 17.0, 900.0),
        Effect("city_smooth", 14.0, 12.5, 15.5, 14.8, 13.0, 16.6, 300.0),
        Effect("cobblestone", 40.0, 20.0, 60.0, 30.0, 12.0, 48.0, 3.2),  # 3 km: its interval rests on them alone
    )
    conditions = (Effect("dry", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1200.0), Effect("wet", 1.0, 0.2, 1.8, 0.8, 0.1, 1.5, 200.0))
    effects = SurfaceEffects(surfaces, conditions, 120, True, "adjusted", 50.0, 5.0, 10.0, ())
    fig = effects_figure(effects, "surface")
    assert set(fig.data[0].x) == {"highway", "city_smooth"}
    assert "cobblestone (3.2 km)" in fig.layout.title.text.replace("\u00a0", " ")  # name and km kept on one line (non-breaking)
    assert set(effects_figure(effects, "condition").data[0].x) == {"dry", "wet"}
