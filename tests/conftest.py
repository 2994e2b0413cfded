"""Shared fixtures: where the real data is, and a small fleet of hand-made files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def real_data_dir() -> Path | None:
    env = os.environ.get("EVPIPE_REAL_DATA")
    path = Path(env) if env else REPO.parent / "shared" / "real_data"
    return path if path.is_dir() else None


@pytest.fixture
def real_data() -> Path:
    path = real_data_dir()
    if path is None:
        pytest.skip("real data not found: set EVPIPE_REAL_DATA or place ../shared/real_data beside the repository")
    return path


def pytest_collection_modifyitems(config, items):
    """Keep what must not run side by side on one worker when the suite runs on pytest-xdist.

    `make test` runs a worker per core (``-n auto --dist loadgroup``): most tests spend their
    time in single-threaded Python, so one process left a core idle. A module's tests stay
    together (their module- and session-scoped fleets are built once, not once a worker),
    and every browser test goes to one worker: ``dash_duo`` serves on port 8050.
    """
    for item in items:
        path = item.path.relative_to(REPO).as_posix() if item.path.is_relative_to(REPO) else item.path.as_posix()
        group = "browser" if path.startswith("tests/dashboards/") else path
        if path == "tests/diagnose/test_concealed.py" and item.originalname in CONCEALED_OWN_FLEETS:
            group = path + "::own-fleets"
        item.add_marker(pytest.mark.xdist_group(group))


CONCEALED_OWN_FLEETS = frozenset(
    {
        "test_null_fleet_yields_no_findings",
        "test_two_effects_both_found",
        "test_rank_one_holds_most_of_the_energy_mismatch",
        "test_gale_winds_are_held_at_the_bound_and_flagged",
        "test_report_numbers_are_the_ones_sql_gives",
        "test_a_winter_fleet_reports_the_heater_and_says_cooling_cannot_be_known",
        "test_an_idle_loss_beside_a_heater_is_found_with_the_heater_thresholds_re_profiled",
        "test_payload_beside_rotational_inertia_says_their_common_level_cannot_be_told_apart",
        "test_a_curb_mass_too_low_in_the_table_is_named_as_such",
        "test_an_auxiliary_power_too_low_in_the_table_is_named_as_such",
        "test_a_regen_limit_that_a_regen_efficiency_error_explains_is_not_a_finding",
        "test_a_summer_fleet_without_heating_data_explains_itself_instead_of_crashing",
        "test_unexplained_alone_leaves_the_diagnosed_model_the_baseline",
        "test_report_wording_of_cutoff_trade_off_rolling_per_vehicle_and_unexplained_location",
        "test_a_term_taken_first_that_a_later_finding_replaces_is_dropped",
        "test_marginal_evidence_must_not_cost_trip_energy",
        "test_a_heater_three_times_larger_on_one_vehicle_is_fitted_per_vehicle",
        "test_powertrain_losses_that_differ_by_vehicle_are_fitted_per_vehicle",
        "test_regen_caps_that_differ_by_vehicle_are_found_per_vehicle",
        "test_a_vehicle_without_battery_trips_gets_the_median_of_the_per_vehicle_heaters",
    }
)
"""The tests of ``tests/diagnose/test_concealed.py`` whose fleets no other test of it uses (the null
fleet, pairs, fleets of their own configuration or folder): a group of their own, so that the
module, the suite's longest (about 8 of its 11 minutes on one worker), is split over two workers
without building a single-effect fleet twice (the fixture caches per worker)."""
