"""``unexplained``: residual structure that no catalogue term accounts for.

After the catalogue terms are chosen, a generic learner (gradient-boosted
trees, ``sklearn.ensemble.HistGradientBoostingRegressor``) tries to predict
the remaining block residual from the block's conditions, on trips held out
(folds by trip). Its gain is compared with the same learner trained on the
residual circularly shifted within each trip (structure in time destroyed,
distribution kept). When it wins by the same margins as a catalogue term
must, the report names ``unexplained``, says where the remaining residual
sits and what it correlates with; otherwise nothing is reported.
"""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor
from threadpoolctl import threadpool_limits

from pipeline.diagnose import select as sel

FEATURES = ("speed_mps", "accel_mps2", "grade_pct", "ambient_temp_c", "soc_pct", "heading_deg")


def _learner(seed: int) -> HistGradientBoostingRegressor:
    return HistGradientBoostingRegressor(max_iter=100, learning_rate=0.05, max_leaf_nodes=15, min_samples_leaf=60, l2_regularization=1.0, random_state=seed)


def _heldout(X, r, fold, seed):
    pred = np.full(r.size, np.nan)
    # One OpenMP thread: on a few thousand blocks the threads gain little, and on a busy
    # machine their spin-waits made each fit 20-50x slower (60 s instead of 2 s per diagnosis).
    with threadpool_limits(limits=1, user_api="openmp"):
        for f in np.unique(fold[fold >= 0]):
            train, test = (fold >= 0) & (fold != f), fold == f
            if train.sum() < 100 or not test.any():
                continue
            pred[test] = _learner(seed).fit(X[train], r[train]).predict(X[test])
    return pred


def find_unexplained(X: np.ndarray, names: tuple[str, ...], remaining: np.ndarray, blocks: sel.Blocks, n_trips: int, seed: int = 0) -> dict | None:
    """A finding dict (gain, null gain, p, correlates) or None when nothing beats the null."""
    use = np.isfinite(remaining) & (blocks.fold >= 0)
    if use.sum() < 200:
        return None
    r = np.where(use, remaining, np.nan)
    fold = np.where(use, blocks.fold, -1)
    rng = np.random.default_rng(seed)
    shifted = r.copy()
    for t in np.unique(blocks.trip[use]):
        m = np.flatnonzero(use & (blocks.trip == t))
        if m.size > 5:
            shifted[m] = np.roll(r[m], int(rng.integers(m.size // 5, m.size - m.size // 5)))

    def score(target, pred):
        ok = np.isfinite(pred) & np.isfinite(target)
        err = np.where(ok, (target - np.nan_to_num(pred)) ** 2 * blocks.dur, 0.0)
        base = np.where(ok, target**2 * blocks.dur, 0.0)
        return sel.Score(float(base.sum()), np.bincount(blocks.trip, weights=base, minlength=n_trips), pred), sel.Score(float(err.sum()), np.bincount(blocks.trip, weights=err, minlength=n_trips), pred)

    Xf = np.nan_to_num(X, nan=np.nan)
    before, after = score(r, _heldout(Xf, np.nan_to_num(r), fold, seed))
    nb, na = score(shifted, _heldout(Xf, np.nan_to_num(shifted), fold, seed))
    gain, null_gain = sel.gain_pct(before, after), sel.gain_pct(nb, na)
    p = sel.p_value(before, after)
    if not sel.accepted(gain, null_gain, p):
        return None
    corr = {}
    for j, n in enumerate(names):
        x = X[use, j]
        ok = np.isfinite(x)
        if ok.sum() > 20 and np.std(x[ok]) > 0:
            corr[n] = float(np.corrcoef(x[ok], r[use][ok])[0, 1])
    top = sorted(corr.items(), key=lambda kv: -abs(kv[1]))[:3]
    return {"gain_pct": gain, "null_gain_pct": null_gain, "p_value": p, "correlates_with": {k: round(v, 2) for k, v in top}, "pred": after.pred}
