"""The vectorised smoothing spline against its reference, ``scipy.interpolate.make_smoothing_spline``.

``pipeline.derive.spline.smoothing_spline`` performs the same floating-point
operations in the same order as SciPy, so the knots and coefficients are
expected to be bit-identical; the test allows 1e-10 relative (the brief's
bound) so that a SciPy release that reorders a product fails loudly only when
it changes results materially, and reports exact equality separately.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import make_smoothing_spline

from pipeline.derive.spline import _divided_difference_coefficients, smoothing_spline


def _random_case(rng: np.random.Generator, n: int):
    x = np.cumsum(rng.uniform(0.05, 20.0, n)) + rng.uniform(-1e3, 1e3)  # non-uniform, any origin
    y = 100.0 + np.cumsum(rng.normal(0, 2.0, n))
    w = rng.choice([1.0, 2.0, 3.0], n) if rng.random() < 0.7 else rng.uniform(0.1, 5.0, n)
    lam = float(10.0 ** rng.uniform(-3, 9))
    return x, y, w, lam


@pytest.mark.parametrize("seed", range(40))
def test_equals_scipy_make_smoothing_spline(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.choice([5, 6, 7, 9, 20, 137, 1000]))
    x, y, w, lam = _random_case(rng, n)
    ref = make_smoothing_spline(x, y, w=w, lam=lam)
    got = smoothing_spline(x, y, w, lam)
    assert got.k == ref.k == 3
    np.testing.assert_array_equal(got.t, ref.t)
    np.testing.assert_allclose(got.c, ref.c, rtol=1e-10, atol=0)
    xs = np.linspace(x[0], x[-1], 301)
    np.testing.assert_allclose(got(xs), ref(xs), rtol=1e-10, atol=1e-10 * np.abs(ref(xs)).max())
    np.testing.assert_allclose(got.derivative()(xs), ref.derivative()(xs), rtol=1e-10, atol=1e-12)


def test_bit_identical_to_scipy_on_a_grade_like_profile():
    # 5 m bins over 8 km with 3 m noise and capped weights, the shape grade.py fits.
    rng = np.random.default_rng(1)
    x = np.arange(0.0, 8000.0, 5.0) + rng.uniform(-2.4, 2.4, 1600)
    y = 300.0 + 40.0 * np.sin(x / 900.0) + rng.normal(0, 3.0, x.size)
    w = np.minimum(rng.integers(1, 6, x.size), 3).astype(float)
    lam = 80.0**4 * w.sum() / (x[-1] - x[0]) / 3.0
    ref = make_smoothing_spline(x, y, w=w, lam=lam)
    got = smoothing_spline(x, y, w, lam)
    assert np.array_equal(got.c, ref.c) and np.array_equal(got.t, ref.t)


def test_divided_difference_coefficients_by_hand():
    # x = (0, 1, 3): 1/((0-1)(0-3)) = 1/3, 1/((1-0)(1-3)) = -1/2, 1/((3-0)(3-1)) = 1/6
    np.testing.assert_allclose(_divided_difference_coefficients(np.array([[0.0, 1.0, 3.0]]))[0], [1 / 3, -1 / 2, 1 / 6])


@pytest.mark.parametrize(
    ("x", "w", "lam", "message"),
    [
        ([0.0, 1.0, 1.0, 2.0, 3.0], [1.0] * 5, 1.0, "ascending"),
        ([0.0, 1.0, 2.0, 3.0, 4.0], [1.0, 0.0, 1.0, 1.0, 1.0], 1.0, "weights"),
        ([0.0, 1.0, 2.0, 3.0], [1.0] * 4, 1.0, "at least 5"),
        ([0.0, 1.0, 2.0, 3.0, 4.0], [1.0] * 5, -1.0, "non-negative"),
    ],
)
def test_rejects_what_scipy_rejects(x, w, lam, message):
    x, w = np.array(x), np.array(w)
    with pytest.raises(ValueError, match=message):
        smoothing_spline(x, np.arange(x.size, dtype=float), w, lam)
    with pytest.raises(ValueError, match=message):
        make_smoothing_spline(x, np.arange(x.size, dtype=float), w=w, lam=lam)
