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
from scipy.linalg import get_lapack_funcs

try:  # the non-zero entries of BSpline.design_matrix, without its per-call checks and sparse wrapper
    from scipy.interpolate._dierckx import data_matrix as _bspline_data_matrix
except ImportError:  # another SciPy layout: the public (slower) route gives the same values
    _bspline_data_matrix = None

_GBSV = get_lapack_funcs(("gbsv",), (np.zeros((1, 1)),))[0]
"""LAPACK's banded solver for float64, the routine ``scipy.linalg.solve_banded`` calls for a (2, 2) band."""


def _design_matrix_entries(x: np.ndarray, t: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``BSpline.design_matrix(x, t, 3)[rows, cols]`` as a dense array (0 where the matrix stores nothing).

    Row i of the design matrix holds its k + 1 = 4 non-zero B-splines in
    columns offset[i] .. offset[i] + 3; the values are those SciPy stores, so
    reading them here instead of through the sparse matrix changes no bit.
    """
    if _bspline_data_matrix is None:
        return np.asarray(BSpline.design_matrix(x, t, 3)[rows, cols]).ravel()
    data, offsets, _ = _bspline_data_matrix(x, t, 3, np.ones_like(x), False)
    j = cols - offsets[rows]
    inside = (j >= 0) & (j <= 3)
    return np.where(inside, data[rows, np.clip(j, 0, 3)], 0.0)


def _solve_banded_22(ab: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``scipy.linalg.solve_banded((2, 2), ab, b)`` for float64 ``ab`` (5, n) and ``b`` (n,), n >= 2: the same LAPACK call."""
    if not (np.isfinite(ab).all() and np.isfinite(b).all()):
        raise ValueError("array must not contain infs or NaNs")
    a2 = np.zeros((7, ab.shape[1]))
    a2[2:, :] = ab
    _, _, x, info = _GBSV(2, 2, a2, b, overwrite_ab=True, overwrite_b=False)
    if info > 0:
        raise np.linalg.LinAlgError("singular matrix")
    if info < 0:
        raise ValueError(f"illegal value in {-info}-th argument of internal gbsv")
    return x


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

    t = np.concatenate((np.full(3, x[0]), x, np.full(3, x[-1])))
    # Design matrix in the B-spline basis, read at the entries SciPy reads.
    d = np.arange(n - 4)
    rows = np.concatenate([1 + d, 2 + d, 3 + d, [0, 1, 1, 2, n - 3, n - 2, n - 2, n - 1]])
    cols = np.concatenate([3 + d, 3 + d, 3 + d, [0, 1, 2, 2, n - 1, n - 1, n, n + 1]])
    vals = _design_matrix_entries(x, t, rows, cols)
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

    c = _solve_banded_22(X + lam * wE, y)
    # Back to the B-spline basis, eq. (2.2.10) [Zemlyanoy 2022].
    c_ = np.empty(n + 2)
    c_[0] = c[0] * (t[5] + t[4] - 2 * t[3]) + c[1]
    c_[1] = c[0] * (t[5] - t[3]) + c[1]
    c_[2:-2] = c[1:-1]
    c_[-2] = c[-1] * (t[-4] - t[-6]) + c[-2]
    c_[-1] = c[-1] * (2 * t[-4] - t[-5] - t[-6]) + c[-2]
    return BSpline.construct_fast(t, c_, 3)
