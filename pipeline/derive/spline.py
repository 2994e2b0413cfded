"""Cubic smoothing spline with a given penalty, the linear algebra of scipy's without its per-point loop.

Reference: ``scipy.interpolate.make_smoothing_spline(x, y, w, lam)`` (SciPy
1.17, ``scipy/interpolate/_bsplines.py``), which solves

    min_f  sum_i w_i (y_i - f(x_i))^2 + lam * integral f''(u)^2 du

in the basis of natural cubic splines (Woltring 1986; Zemlyanoy 2022,
eqs. (2.1.7) and (2.2.10)): a pentadiagonal system ``(X + lam W^-1 E) c = y``
solved with ``scipy.linalg.solve_banded``. SciPy fills the penalty band
``W^-1 E`` one 5-point window at a time in Python (``_coeff_of_divided_diff``),
about 7 us per point, which was a quarter of the ingest's derive stage. Here
the same products are taken over all windows at once, in the same order, so
the band, the solve and the spline are bit for bit those of SciPy
(``tests/derive/test_spline.py`` compares them on random, non-uniform inputs).
Only the case used by the pipeline is covered: 1-D ``y`` and a scalar ``lam``
(SciPy's ``lam=None`` runs a GCV search instead).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.interpolate import BSpline
from scipy.linalg import solve_banded


def _divided_difference_coefficients(windows: np.ndarray) -> np.ndarray:
    """Coefficients 1 / prod_{k != i} (x_i - x_k) of the divided difference, per row of ``windows``.

    ``windows`` : array (m, p) of distinct abscissas. The product runs over k in
    increasing order, as in SciPy's ``_coeff_of_divided_diff``, so the
    rounding is the same. For x = (0, 1, 3): (1/3, -1/2, 1/6).
    """
    p = windows.shape[1]
    out = np.empty(windows.shape, dtype=float)
    for i in range(p):
        pp = np.ones(windows.shape[0])
        for k in range(p):
            if k != i:
                pp *= windows[:, i] - windows[:, k]
        out[:, i] = 1.0 / pp
    return out


def smoothing_spline(x: np.ndarray, y: np.ndarray, w: np.ndarray, lam: float) -> BSpline:
    """Cubic smoothing spline through (x, y) with weights ``w`` and penalty ``lam``, as a ``BSpline``.

    Parameters
    ----------
    x : array (n,), strictly increasing, n >= 5 [any unit, e.g. m]
    y : array (n,) [any unit, e.g. m]
    w : array (n,), positive weights (not squared, as in SciPy)
    lam : float >= 0, penalty on the integrated squared second derivative
        [unit of y^2 per unit of x^3]

    Returns the same spline as ``scipy.interpolate.make_smoothing_spline(x,
    y, w=w, lam=lam)``; raises ``ValueError`` on the inputs SciPy rejects.
    """
    x = np.ascontiguousarray(x, dtype=float)
    y = np.ascontiguousarray(y, dtype=float)
    w = np.ascontiguousarray(w, dtype=float)
    if x.ndim != 1 or y.shape != x.shape or w.shape != x.shape:
        raise ValueError(f"x, y and w must be 1-D and of one length ({x.shape}, {y.shape}, {w.shape})")
    if np.any(x[1:] - x[:-1] <= 0):
        raise ValueError("``x`` should be an ascending array")
    if np.any(w <= 0):
        raise ValueError("Invalid vector of weights")
    n = x.shape[0]
    if n <= 4:
        raise ValueError("``x`` and ``y`` length must be at least 5")
    if lam < 0.0:
        raise ValueError("Regularization parameter should be non-negative")

    t = np.r_[[x[0]] * 3, x, [x[-1]] * 3]
    # Design matrix in the B-spline basis, read at the entries SciPy reads.
    X_bspl = BSpline.design_matrix(x, t, 3)
    d = np.arange(n - 4)
    rows = np.concatenate([1 + d, 2 + d, 3 + d, [0, 1, 1, 2, n - 3, n - 2, n - 2, n - 1]])
    cols = np.concatenate([3 + d, 3 + d, 3 + d, [0, 1, 2, 2, n - 1, n - 1, n, n + 1]])
    vals = np.asarray(X_bspl[rows, cols]).ravel()
    m = n - 4
    B1, B2, B3 = vals[:m], vals[m : 2 * m], vals[2 * m : 3 * m]
    # Entries [0, 0], [1, 1], [1, 2], [2, 2], [-3, -3], [-2, -3], [-2, -2], [-1, -1] of SciPy's code.
    b00, b11, b12, b22, bm3m3, bm2m3, bm2m2, bm1m1 = vals[3 * m :]

    # Natural-spline basis, eq. (2.1.7) [Zemlyanoy 2022], as in SciPy.
    X = np.zeros((5, n))
    X[1, 2:-2] = B1
    X[2, 2:-2] = B2
    X[3, 2:-2] = B3
    X[1, 1] = b00
    X[2, :2] = ((x[2] + x[1] - 2 * x[0]) * b00, b11 + b12)
    X[3, :2] = ((x[2] - x[0]) * b11, b22)
    X[1, -2:] = (bm3m3, (x[-1] - x[-3]) * bm2m2)
    X[2, -2:] = (bm2m3 + bm2m2, (2 * x[-1] - x[-2] - x[-3]) * bm1m1)
    X[3, -2] = bm1m1

    # Penalty band divided by the weights, W^-1 E.
    wE = np.zeros((5, n))
    wE[2:, 0] = _divided_difference_coefficients(x[None, :3])[0] / w[:3]
    wE[1:, 1] = _divided_difference_coefficients(x[None, :4])[0] / w[:4]
    xw = sliding_window_view(x, 5)  # windows j-2 .. j+2 for j = 2 .. n-3
    ww = sliding_window_view(w, 5)
    span = (xw[:, 4] - xw[:, 0])[:, None]
    wE[:, 2:-2] = (span * _divided_difference_coefficients(xw) / ww).T
    wE[:-1, -2] = -_divided_difference_coefficients(x[None, -4:])[0] / w[-4:]
    wE[:-2, -1] = _divided_difference_coefficients(x[None, -3:])[0] / w[-3:]
    wE *= 6

    c = solve_banded((2, 2), X + lam * wE, y)
    # Back to the B-spline basis, eq. (2.2.10) [Zemlyanoy 2022].
    c_ = np.r_[
        c[0] * (t[5] + t[4] - 2 * t[3]) + c[1],
        c[0] * (t[5] - t[3]) + c[1],
        c[1:-1],
        c[-1] * (t[-4] - t[-6]) + c[-2],
        c[-1] * (2 * t[-4] - t[-5] - t[-6]) + c[-2],
    ]
    return BSpline.construct_fast(t, c_, 3)
