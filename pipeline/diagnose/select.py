"""Selection of left-out physics: forward, against a null of the same shape, then backward.

The residual (measured - baseline battery power) is averaged on blocks of
``BLOCK_S`` seconds (diagnosis_notes.md: noise and filter lag average out,
thresholds still show). A model is a set of column groups fitted together by
bounded least squares (``scipy.optimize.lsq_linear``); it is always judged on
blocks of trips it was not fitted on (folds by trip). Per-trip unknowns
(payload, wind) are judged on alternating halves of every trip instead, since
no model can know them for an unseen trip.

A candidate is accepted when its held-out gain beats the gain of its own null
(the same term with its covariate scrambled) by ``MIN_MARGIN_PCT`` and by
a quarter of the null's own size (``NULL_FACTOR``), and the per-trip improvements are significant
(one-sided Wilcoxon signed-rank over trips, ``MAX_P``). The margins are small
on purpose: GPS grade noise dominates the block residual, so a real
threshold effect (regen cutoff) may cut the residual by well under 1 % and
still be unmistakable trip by trip. The
loop stops when nothing beats its null. A backward pass then drops any
accepted term that the others have made redundant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear
from scipy.stats import wilcoxon

BLOCK_S = 10.0
MIN_MARGIN_PCT = 0.1
MAX_P = 0.01
NULL_FACTOR = 1.25
HALF_CHUNK_S = 60.0


@dataclass
class Blocks:
    """Block-level data: residual, duration, trip, fold, half, and the per-sample map."""

    y: np.ndarray  # block mean residual [W] (NaN: no battery data)
    dur: np.ndarray
    trip: np.ndarray
    vehicle: np.ndarray
    fold: np.ndarray  # -1: not used for fitting
    half: np.ndarray  # 0/1 alternating chunks of HALF_CHUNK_S
    of_sample: np.ndarray  # block index per sample
    dt: np.ndarray  # per sample

    def mean(self, x: np.ndarray) -> np.ndarray:
        """Time-weighted block means of a per-sample array (n,) or matrix (n, k)."""
        x = np.asarray(x, float)
        if x.ndim == 1:
            return np.bincount(self.of_sample, weights=np.nan_to_num(x) * self.dt, minlength=self.dur.size) / np.maximum(self.dur, 1e-9)
        return np.column_stack([self.mean(x[:, j]) for j in range(x.shape[1])])


@dataclass
class Group:
    """A column group: a term (or the base) with its block columns and bounds."""

    name: str
    X: np.ndarray  # (blocks, k)
    lo: np.ndarray
    hi: np.ndarray
    per_trip: bool = False
    # Fitted per vehicle: the term's k columns repeated for each of these vehicles, zero outside
    # its blocks, coefficients vehicle by vehicle (``expand_by_vehicle``); None: one fleet-wide set.
    vehicles: tuple[str, ...] | None = None


def expand_by(X: np.ndarray, label: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The columns of ``X`` repeated once per distinct ``label`` (per block: a trip, a vehicle), in
    ``np.unique`` order, each zero outside its label's blocks; the bounds repeated alike."""
    labels = np.unique(label)
    cols, los, his = [], [], []
    for t in labels:
        m = (label == t)[:, None]
        cols.append(X * m)
        los.append(lo)
        his.append(hi)
    return np.hstack(cols), np.concatenate(los), np.concatenate(his)


def expand_by_vehicle(g: Group, vehicle: np.ndarray) -> Group:
    """``g`` with its columns fitted separately per vehicle (``vehicle``: per block; vehicles in sorted order)."""
    X, lo, hi = expand_by(g.X, vehicle, g.lo, g.hi)
    return Group(g.name, X, lo, hi, g.per_trip, tuple(np.unique(vehicle).tolist()))


def pooled_coefficients(g: Group, c: np.ndarray, rows: np.ndarray, b: Blocks, ci: np.ndarray | None = None):
    """(k coefficients, k x 2 interval or None) of a per-vehicle group as one fleet figure.

    Each vehicle's coefficient weighted by the fitted time its column has data in (a
    vehicle never driven in the cold adds nothing to a heating slope), the interval from
    the vehicles' standard errors as if independent. A fleet-wide group is returned as it is.
    """
    if g.vehicles is None:
        return c, ci
    nv = len(g.vehicles)
    k = c.size // nv
    has = (g.X[rows] != 0) * b.dur[rows][:, None]
    w = has.sum(axis=0).reshape(nv, k)
    tot = w.sum(axis=0)
    share = w / np.where(tot > 0, tot, 1.0)
    cp = (share * c.reshape(nv, k)).sum(axis=0)
    if ci is None:
        return cp, None
    se = (ci[:, 1] - ci[:, 0]).reshape(nv, k) / (2 * 1.96)
    var = np.where(share > 0, np.nan_to_num(se, nan=np.inf) ** 2, 0.0)  # a vehicle with no interval leaves the fleet none
    sp = np.sqrt((share**2 * var).sum(axis=0))
    return cp, np.column_stack([cp - 1.96 * sp, cp + 1.96 * sp])


def column_offsets(groups: list[Group]) -> np.ndarray:
    """Where each group's coefficients start in the stacked coefficient vector (and the end)."""
    return np.cumsum([0] + [g.X.shape[1] for g in groups])


def fit_groups(groups: list[Group], rows: np.ndarray, b: Blocks) -> np.ndarray:
    """Bounded least squares of the block residual on the groups' columns, weighted by duration."""
    X = np.hstack([g.X for g in groups])
    lo = np.concatenate([g.lo for g in groups])
    hi = np.concatenate([g.hi for g in groups])
    w = np.sqrt(b.dur[rows])
    A = X[rows] * w[:, None]
    scale = np.sqrt(np.mean(A**2, axis=0))
    live = scale > 0  # a column with no data here (a per-trip column of another trip) stays at 0
    coef = np.zeros(X.shape[1])
    if not live.any():
        return coef
    sc = scale[live]
    A, y = A[:, live] / sc, b.y[rows] * w
    if A.shape[0] > 2 * A.shape[1]:
        # The same problem on the triangle of one QR of [A y]: ||A x - y|| = ||R x - Q'y|| + const,
        # so the bounded solver iterates on k x k instead of n x k (a fleet's per-trip wind term,
        # 7000 blocks x 90 columns: 740 -> 75 ms a fit, the solution the same to 1e-15)
        R = np.linalg.qr(np.column_stack([A, y]), mode="r")
        A, y = R[:, :-1], R[:, -1]
    res = lsq_linear(A, y, bounds=(lo[live] * sc, hi[live] * sc), method="bvls" if live.sum() <= 40 else "trf", lsmr_tol="auto")
    coef[live] = res.x / sc
    return coef


def heldout_predictions(groups: list[Group], b: Blocks, scheme: str) -> np.ndarray:
    """Block predictions from fits that never saw the predicted blocks (scheme: folds | halves)."""
    pred = np.full(b.y.size, np.nan)
    usable = np.isfinite(b.y) & (b.fold >= 0)
    if not groups:
        pred[usable] = 0.0
        return pred
    if scheme == "folds":
        parts = [(usable & (b.fold != f), usable & (b.fold == f)) for f in np.unique(b.fold[usable])]
    else:
        parts = [(usable & (b.half != h), usable & (b.half == h)) for h in (0, 1)]
    X = np.hstack([g.X for g in groups])
    for train, test in parts:
        if train.sum() < X.shape[1] + 5 or not test.any():
            continue
        coef = fit_groups(groups, np.flatnonzero(train), b)
        pred[test] = X[test] @ coef
    return pred


@dataclass(frozen=True)
class Score:
    sse: float
    trip_sse: np.ndarray  # per trip code
    pred: np.ndarray


def score(groups: list[Group], b: Blocks, scheme: str, n_trips: int) -> Score:
    pred = heldout_predictions(groups, b, scheme)
    ok = np.isfinite(pred) & np.isfinite(b.y)
    err2 = np.where(ok, (b.y - np.nan_to_num(pred)) ** 2 * b.dur, 0.0)
    return Score(float(err2.sum()), np.bincount(b.trip, weights=err2, minlength=n_trips), pred)


def accepted(gain: float, null_gain: float, p: float, per_trip: bool = False) -> bool:
    """The acceptance rule of the module docstring.

    A per-trip term's null (the same number of per-trip coefficients on
    pseudo-trips mixed from 5-minute pieces of one vehicle's trips) keeps
    whatever the trips share, so for such terms only the margin counts, not
    the factor of two: the margin is the evidence for per-trip variation.
    """
    null = max(null_gain, 0.0)
    factor_ok = per_trip or gain > NULL_FACTOR * null
    return gain - null > MIN_MARGIN_PCT and factor_ok and p < MAX_P


def gain_pct(before: Score, after: Score) -> float:
    return 100.0 * (before.sse - after.sse) / before.sse if before.sse > 0 else 0.0


def p_value(before: Score, after: Score, trips: np.ndarray | None = None) -> float:
    """One-sided Wilcoxon signed-rank p of the per-trip held-out SSE change (``trips``: the trips to test)."""
    d = after.trip_sse - before.trip_sse
    keep = (before.trip_sse > 0) & (d != 0)
    if trips is not None:
        keep &= trips
    d = d[keep]
    if d.size < 3:
        return 1.0
    try:
        return float(wilcoxon(d, alternative="less").pvalue)
    except ValueError:
        return 1.0


def _ols(groups: list[Group], rows: np.ndarray, b: Blocks):
    """Duration-weighted OLS of the block residual on the groups' live columns (statsmodels)."""
    import warnings

    from statsmodels.regression.linear_model import OLS  # not statsmodels.api: 1 s of imports
    from statsmodels.tools.sm_exceptions import SingularMatrixWarning

    X = np.hstack([g.X for g in groups])[rows]
    w = np.sqrt(b.dur[rows])
    live = np.sqrt(np.mean((X * w[:, None]) ** 2, axis=0)) > 0 if rows.size else np.zeros(X.shape[1], bool)
    if not live.any():
        return None, live  # no column has data on these rows (a vehicle's base with no battery block): nothing to estimate
    with warnings.catch_warnings():
        # per-trip columns of a few trips can be collinear with a vehicle's base columns; the
        # pseudo-inverse then spreads the shared part, and the report's intervals say how wide
        warnings.simplefilter("ignore", SingularMatrixWarning)
        return OLS(b.y[rows] * w, X[:, live] * w[:, None]).fit(), live


def clustered_se(groups: list[Group], rows: np.ndarray, b: Blocks) -> np.ndarray | None:
    """Standard errors of every coefficient, clustered by trip (NaN for a column with no data).

    None when the design is too ill-conditioned for an inverse: the finding then
    goes without intervals rather than with wrong ones.
    """
    try:
        ols, live = _ols(groups, rows, b)
        if ols is None:
            return np.full(live.size, np.nan)
        robust = ols.get_robustcov_results(cov_type="cluster", groups=b.trip[rows])
    except (np.linalg.LinAlgError, ValueError) as exc:
        import logging

        logging.getLogger(__name__).warning("no coefficient intervals: %s", exc)
        return None
    se = np.full(live.size, np.nan)
    se[live] = robust.bse
    return se


def design_effect(groups: list[Group], rows: np.ndarray, b: Blocks) -> float:
    """Trip-clustered over naive variance of the last group's coefficients (mean, at least 1)."""
    k = groups[-1].X.shape[1]
    try:
        ols, live = _ols(groups, rows, b)
        if ols is None:
            return 1.0
        robust = ols.get_robustcov_results(cov_type="cluster", groups=b.trip[rows])
    except (np.linalg.LinAlgError, ValueError):
        return 1.0
    mine = live[-k:].sum()
    if mine == 0:
        return 1.0
    naive, clustered = np.asarray(ols.bse)[-mine:], np.asarray(robust.bse)[-mine:]
    ok = naive > 0
    return float(max(1.0, np.mean((clustered[ok] / naive[ok]) ** 2))) if ok.any() else 1.0
