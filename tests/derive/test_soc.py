"""SOC between the steps of a quantised signal: against a known true SOC."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.derive.soc import dequantised_soc_by_trip, dequantised_soc_pct, quantisation_step_pct


def _trip(seconds=900, rate_hz=1.0, seed=0):
    # a drive that discharges 2 % with regeneration bumps, as a short urban trip does
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    true = 91.3 - 2.0 * t / seconds + 0.15 * np.sin(t / 37.0) + np.cumsum(rng.normal(0, 0.002, t.size))
    return t, true


@pytest.mark.parametrize("step", [1.0, 0.5])
def test_rounded_soc_is_recovered_to_a_fraction_of_a_step(step):
    t, true = _trip()
    logged = np.round(true / step) * step
    assert quantisation_step_pct(logged) == pytest.approx(step)
    got = dequantised_soc_pct(t, logged)
    raw_err = np.abs(logged - true)
    err = np.abs(got - true)
    assert raw_err.mean() > 0.2 * step  # the logged value is off by a quarter step on average
    assert err.mean() < 0.5 * raw_err.mean()
    # both lie inside the band the logged level allows
    assert np.all(np.abs(got - logged) <= 0.5 * step + 1e-9) and err.max() <= step + 1e-9


def test_a_threshold_gate_opens_when_the_true_soc_crosses_it():
    # the regeneration limit above 90 %: with 1 % steps the logged gate closes up to half a
    # percent of charge early; the interpolated one within a few seconds of the truth
    t, true = _trip()
    logged = np.round(true)
    truth_s = float(np.mean(true > 90.0) * t[-1])
    raw_s = float(np.mean(logged > 90.0) * t[-1])
    got_s = float(np.mean(dequantised_soc_pct(t, logged) > 90.0) * t[-1])
    assert abs(raw_s - truth_s) > 60.0
    assert abs(got_s - truth_s) < 20.0


def test_continuous_and_short_signals_are_left_alone():
    t, true = _trip()
    assert quantisation_step_pct(true) is None
    assert np.array_equal(dequantised_soc_pct(t, true), true)
    one_step = np.r_[np.full(10, 91.0), np.full(10, 90.0)]  # a step gives a time, not a rate
    assert np.array_equal(dequantised_soc_pct(np.arange(20.0), one_step), one_step)
    flat = np.full(30, 80.0)
    assert np.array_equal(dequantised_soc_pct(np.arange(30.0), flat), flat)


def test_missing_values_stay_missing_and_trips_are_done_one_by_one():
    t, true = _trip(seconds=600)
    logged = np.round(true)
    logged[100:130] = np.nan
    other = np.round(true[::-1] - 30.0)  # a second trip at another charge, charging
    soc = np.r_[logged, other]
    trip = np.r_[np.zeros(t.size, int), np.ones(t.size, int)]
    got = dequantised_soc_by_trip(np.r_[t, t], soc, trip)
    assert np.isnan(got[100:130]).all() and np.isfinite(np.delete(got, np.s_[100:130])).all()
    for part, truth, log in ((got[: t.size], true, logged), (got[t.size :], true[::-1] - 30.0, other)):
        ok = np.isfinite(log)
        assert np.abs(part[ok] - truth[ok]).mean() < 0.6 * np.abs(log[ok] - truth[ok]).mean()
