"""The distortion centre's covariance by a perturbation bootstrap of the joint refinement
(docs/algorithms.md §9.4).

Every matched point is a measurement with isotropic noise of one unknown σ per
coordinate (:func:`~.radial_refine.point_noise` estimates it from the residuals). Each
draw moves every point by fresh noise of that σ — a point used by several matches (a
corner of view j matched into view j − 1 and into view j + 1, which arrive with identical
coordinates) moves once, the same in all of them — and refits the free-centre
refinement on the moved points, started from the found solution
(:func:`~.radial_refine.refit_displaced`). The covariance is that of the draws' centres
about a control refit on the unmoved points under the same evaluation budget (the
optimiser's own unfinished step cancels).

Why a bootstrap, not a propagation to first order or the curvature of the score: the
fit is not linear over the centre's uncertainty — with short noisy arcs the cost has
local minima about 1 px apart, and the centre of the converged fit scatters 1.25× more
than the first-order prediction — and the transfer residuals are correlated (shared
points) and unevenly noisy (each carries both points' noise). Refitting moved points
follows the non-linear fit, minima included, and carries the noise into the residuals
through the model itself, so neither needs modelling (docs/algorithms.md §9.4 measures
the coverage).
"""
from __future__ import annotations

import numpy as np

from .radial_refine import RefinedCentral, independent_covariance, point_noise, refit_displaced

#: Draws of the bootstrap: its σ has a relative standard error of 1/√(2 · 24) ≈ 14 %, and a
#: ±2σ interval with σ from 24 draws covers 94.3 % (Student's t, 23 dof) against 95.4 %.
DRAWS = 24
#: Evaluations of each draw's refit from the found solution (it converges in a few
#: Gauss–Newton steps: the points move by their noise only).
DRAW_NFEV = 25


def bootstrap_covariance(ref: RefinedCentral, aspect: float = 1.0, draws: int = DRAWS, max_nfev: int = DRAW_NFEV,
                      seed: int = 0, step=None) -> np.ndarray | None:
    """(2, 2) px²: the covariance of the free-centre refinement ``ref``'s centre (see the
    module docstring); ``step()`` is called after each refit (progress and cancel).
    None when the points' noise cannot be estimated (too few residuals for the
    parameters)."""
    sigma = point_noise(ref, aspect)
    if not np.isfinite(sigma):
        return None
    m = ref.data
    n = len(m.pair)
    _, ids = np.unique(np.vstack([m.first, m.second]), axis=0, return_inverse=True)
    ids = ids.ravel()
    rng = np.random.default_rng(seed)
    control = refit_displaced(ref, m.first, m.second, aspect, max_nfev)
    dev = []
    for _ in range(draws):
        if step is not None:
            step()
        move = sigma * rng.standard_normal((ids.max() + 1, 2))[ids]
        dev.append(refit_displaced(ref, m.first + move[:n], m.second + move[n:], aspect, max_nfev) - control)
    dev = np.array(dev)
    return dev.T @ dev / draws


def design_effect(ref: RefinedCentral, boot: np.ndarray, aspect: float = 1.0) -> float | None:
    """The design effect of the centre: √(det boot / det naive), the area of the
    bootstrap's covariance ``boot`` (2, 2) px² over that of
    :func:`~.radial_refine.independent_covariance` (the residuals taken as independent
    and equally noisy), both local at ``ref``'s solution: how much less the matches
    inform the centre than as many independent residuals would. None when either is
    singular."""
    naive = independent_covariance(ref, aspect)
    if naive is None:
        return None
    dn, db = np.linalg.det(naive), np.linalg.det(boot)
    return float(np.sqrt(db / dn)) if dn > 0 and db > 0 else None
