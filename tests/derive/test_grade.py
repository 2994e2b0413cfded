"""Grade from altitude over distance: function tests at the edges of validity."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.derive.grade import MAX_GRADE_PCT, altitude_noise_m, grade_from_altitude


def test_steady_climb_is_recovered_exactly():
    d = np.arange(0.0, 3000.0, 12.0)
    r = grade_from_altitude(d, 200.0 + 0.06 * d)
    assert r.available
    assert np.allclose(r.grade_pct, 6.0, atol=0.05)
    assert r.elevation_gain_m == pytest.approx(0.06 * d[-1], rel=0.01)
    assert r.elevation_loss_m == pytest.approx(0.0, abs=0.5)


def test_standing_still_does_not_make_a_hill():
    # 300 samples at one place with 3 m noise, then a flat drive: grade stays ~0
    rng = np.random.default_rng(0)
    d = np.concatenate([np.zeros(300), np.arange(1, 2001, 10.0)])
    z = 100.0 + rng.normal(0, 3.0, d.size)
    r = grade_from_altitude(d, z)
    assert np.abs(r.grade_pct).max() < 2.0
    assert np.ptp(r.grade_pct[:300]) == 0.0  # one place, one grade


def test_single_spike_does_not_make_a_hill_after_cleaning_and_nan_is_bridged():
    d = np.arange(0.0, 2000.0, 10.0)
    z = 100.0 + 0.02 * d
    z[50:60] = np.nan  # dropout
    r = grade_from_altitude(d, z)
    assert np.allclose(r.grade_pct, 2.0, atol=0.1)
    assert r.n_bridged == 10


def test_bound_and_unavailable_cases():
    d = np.arange(0.0, 1000.0, 10.0)
    cliff = np.where(d < 500, 0.0, 400.0)
    assert np.abs(grade_from_altitude(d, cliff).grade_pct).max() <= MAX_GRADE_PCT
    flat = grade_from_altitude(d, np.full(d.size, 574.0))
    assert not flat.available and "constant" in flat.reason and (flat.grade_pct == 0).all()
    missing = grade_from_altitude(d, np.full(d.size, np.nan))
    assert not missing.available and "altitude samples" in missing.reason


def test_noise_estimate_follows_the_noise():
    rng = np.random.default_rng(1)
    d = np.arange(0.0, 5000.0, 15.0)
    for sd in (2.0, 5.0):
        z = 300 + 10 * np.sin(d / 800) + rng.normal(0, sd, d.size)
        assert altitude_noise_m(d, z) == pytest.approx(sd, rel=0.15)
    assert altitude_noise_m(d, np.round(300 + 0.01 * d)) == 1.0  # quantised: the floor


def test_gap_does_not_make_a_cliff():
    from pipeline.derive.grade import grade_by_segment

    # 2 km at +2 %, a gap in which the car climbed 40 m unseen, then 2 km at +2 % again
    d1 = np.arange(0.0, 2000.0, 10.0)
    d = np.concatenate([d1, d1[-1] + d1])  # distance does not advance across the gap
    z = np.concatenate([100 + 0.02 * d1, 100 + 0.02 * d1[-1] + 40 + 0.02 * d1])
    seg = np.repeat([0, 1], d1.size)
    r = grade_by_segment(d, z, seg)
    assert np.allclose(r.grade_pct, 2.0, atol=0.1)
    assert r.elevation_gain_m == pytest.approx(2 * 0.02 * d1[-1] + 40, rel=0.02)


def test_a_segment_that_ends_or_begins_without_altitude_is_held_flat():
    """A logger dropout inside a tunnel: the segment before ends, and the one after begins, with
    no altitude. There is nothing to bridge to there, and the spline's cubic ends, evaluated past
    the last fix, ran to -6150 m and 4176 m on an outside fleet (grade pinned at 25 %, elevation
    gain 6965 m on a trip that climbed 120 m). Held at the end values, grade 0."""
    from pipeline.derive.grade import grade_by_segment

    rng = np.random.default_rng(4)
    d1 = np.arange(0.0, 3000.0, 10.0)
    true_z = 500 + 20 * np.sin(d1 / 500.0)
    z1, z2 = true_z + rng.normal(0, 2.0, d1.size), true_z[::-1] + rng.normal(0, 2.0, d1.size)
    z1[-80:] = np.nan  # into the tunnel, then the dropout
    z2[:60] = np.nan  # still in the tunnel after it
    d = np.concatenate([d1, d1[-1] + 50.0 + d1])
    z = np.concatenate([z1, z2])
    r = grade_by_segment(d, z, np.repeat([0, 1], d1.size))
    assert np.nanmin(r.altitude_smooth_m) > 475 and np.nanmax(r.altitude_smooth_m) < 525
    assert np.abs(r.grade_pct).max() < 6.0  # the road's own grades reach 4 %
    assert np.all(r.grade_pct[d1.size - 80 : d1.size + 60] == 0.0)
    assert r.elevation_gain_m < 100  # the profile climbs about 40 m, and again after the gap
    assert r.n_bridged == 140


def _route_with_stops(rng, noise, n_stops=8, stop_s=40, leg_m=1500.0, v=10.0):
    """1 Hz: legs at 10 m/s between stops of ``stop_s`` s; hills of 1-2.5 km (grades to 6 %); altitude + ``noise(n)``."""
    d_parts, pos = [], 0.0
    for _ in range(n_stops):
        d_parts.append(pos + np.arange(0.0, leg_m, v))
        pos += leg_m
        d_parts.append(np.full(stop_s, pos))
    d = np.concatenate(d_parts)
    true_z = 200 + 15 * np.sin(d / 400.0) + 4 * np.sin(d / 170.0)
    true_grade = 100 * (15 / 400.0 * np.cos(d / 400.0) + 4 / 170.0 * np.cos(d / 170.0))
    return d, true_z + noise(d.size), true_grade


def _ou(rng, n, tau_s=12.0, sd=3.0):
    a = np.exp(-1.0 / tau_s)
    x = np.zeros(n)
    e = rng.normal(0.0, sd * np.sqrt(1 - a * a), n)
    for i in range(1, n):
        x[i] = a * x[i - 1] + e[i]
    return x


def test_wandering_gps_altitude_is_measured_at_stops_and_smoothed_harder():
    """GPS altitude that wanders (12 s correlation, 3 m) shows a third of its noise between
    consecutive samples; at the stops it shows its correlation, and the grade is smoothed at the
    noise's white-equivalent level: its error falls well below what the consecutive-sample
    estimate alone gives. White noise of the same size measures no correlation and keeps it."""
    from pipeline.derive.grade import grade_by_segment, noise_correlation, white_equivalent_factor

    rng = np.random.default_rng(3)
    d, z, g_true = _route_with_stops(rng, lambda n: _ou(rng, n))
    seg = np.zeros(d.size, int)
    moving = np.concatenate(([True], np.diff(d) > 0))
    rho = noise_correlation(d, z, seg)
    assert rho > 0.8
    with_fix = grade_by_segment(d, z, seg).grade_pct
    without = grade_from_altitude(d, z).grade_pct  # (the same spline, no correlation measured)
    rmse = lambda g: float(np.sqrt(np.mean((g - g_true)[moving] ** 2)))  # noqa: E731
    assert rmse(with_fix) < 0.7 * rmse(without), (rmse(with_fix), rmse(without))

    d, z, _ = _route_with_stops(rng, lambda n: rng.normal(0.0, 3.0, n))
    assert white_equivalent_factor(noise_correlation(d, z, seg)) == 1.0


def test_one_short_stop_measures_no_correlation_and_the_factor_is_bounded():
    """Ten lag pairs of one 31-sample stop are no measurement (white noise read 0.5 or more on
    2.5 % of trips); and however correlated, the noise is raised at most 32-fold."""
    from pipeline.derive.grade import (
        MAX_WHITE_EQUIVALENT_FACTOR,
        noise_correlation,
        white_equivalent_factor,
    )

    rng = np.random.default_rng(0)
    d = np.concatenate([np.arange(100) * 10.0, np.full(31, 1000.0), 1000 + np.arange(1, 100) * 10.0])
    assert noise_correlation(d, rng.normal(0, 3, d.size)) is None
    assert white_equivalent_factor(0.98) == MAX_WHITE_EQUIVALENT_FACTOR
    assert white_equivalent_factor(0.4) == 1.0 and white_equivalent_factor(None) == 1.0


def test_gps_speed_scale_across_the_antimeridian():
    """Longitude wraps at +-180 deg: unwrapped, one window's chord was the Earth's width (a
    review: the trip's speed would have been multiplied by 4326)."""
    from pipeline.derive.kinematics import gps_speed_scale

    t = np.arange(600.0)
    lon = (179.97 + 15 * t / (111_195 * np.cos(np.radians(-17))) + 180) % 360 - 180
    r, n = gps_speed_scale(t, np.full(600, 15.0), np.full(600, -17.0), lon, np.zeros(600, int))
    assert r == pytest.approx(1.0, abs=0.002) and n >= 50
