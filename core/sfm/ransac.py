"""RANSAC with local optimisation for solvers that return several candidate models.

    model, inliers = ransac(n, size, fit, residuals, threshold, seed=0)

``fit(indices) -> list of models`` (a minimal solver may give up to 8, a refit one);
a solver raising :class:`~core.errors.RaycalError` or ``LinAlgError`` marks a degenerate
sample. ``residuals(model) -> (n,)`` in the threshold's units (non-finite: outlier). Models
are scored by MSAC, Σ min(r², threshold²); each new best is refitted on its inliers
(``lo_rounds`` times at most, while the score drops). The iteration count adapts to the
inlier ratio at the given confidence.
"""
from __future__ import annotations

import math

import numpy as np

from core.errors import RaycalError

from .errors import SfmError


def _score(model, residuals, th2: float):
    r = np.asarray(residuals(model), float)
    r2 = np.where(np.isfinite(r), r * r, np.inf)
    return float(np.minimum(r2, th2).sum()), r2 < th2


def _best_of(models, residuals, th2):
    """(score, inliers, model) of the best-scoring candidate, or None."""
    best = None
    for m in models:
        cost, inl = _score(m, residuals, th2)
        if best is None or cost < best[0]:
            best = (cost, inl, m)
    return best


def _local(best, size, fit, residuals, th2, rounds, polish):
    for _ in range(rounds):
        if best[1].sum() <= size:
            break
        idx = np.flatnonzero(best[1])
        try:
            cand = _best_of([polish(best[2], idx)] if polish else fit(idx), residuals, th2)
        except (RaycalError, np.linalg.LinAlgError):
            break
        if cand is None or cand[0] >= best[0]:
            break
        best = cand
    return best


def ransac(n: int, size: int, fit, residuals, threshold: float, seed: int = 0,
           max_iters: int = 2000, confidence: float = 0.999, min_inliers: int | None = None,
           lo_rounds: int = 4, polish=None):
    """(best model, inliers (n,) bool) over n items with minimal samples of ``size`` items.

    polish(model, indices) -> model: the local optimisation's refit from the current model
    (default: ``fit`` on the inliers). Raises SfmError when n < size or no model reaches
    ``min_inliers`` (default size + 1).
    """
    if n < size:
        raise SfmError(f"RANSAC: {n} correspondences, at least {size} needed")
    rng = np.random.default_rng(seed)
    th2 = float(threshold) ** 2
    best, it, limit = None, 0, max_iters
    while it < limit:
        it += 1
        try:
            cand = _best_of(fit(rng.choice(n, size, replace=False)), residuals, th2)
        except (RaycalError, np.linalg.LinAlgError):
            continue
        if cand is None or (best is not None and cand[0] >= best[0]):
            continue
        best = _local(cand, size, fit, residuals, th2, lo_rounds, polish)
        w = best[1].mean()
        if w >= 1.0:
            break
        p_good = w ** size
        if p_good > 0:
            limit = min(limit, max(1, math.ceil(math.log(1 - confidence) / math.log1p(-p_good))))
    need = size + 1 if min_inliers is None else min_inliers
    if best is None or best[1].sum() < need:
        got = 0 if best is None else int(best[1].sum())
        raise SfmError(f"RANSAC: no model with at least {need} inliers (best {got} of {n})")
    return best[2], best[1]
