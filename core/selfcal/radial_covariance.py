"""The distortion centre's covariance (docs/algorithms.md §9.4): the centre search's
profile likelihood with the effective number of independent observations.

The transfer score's χ²(c) = 2 N s(c)² / s_min² (:func:`~.radial_centre.profile_covariance`)
treats the N matches' residual components as independent with one variance. They are
not: every matched point is a measurement with isotropic noise σ per coordinate
(:func:`~.radial_refine.point_noise` estimates it from the residuals), a transfer
residual carries the noise of both its points (amplified by the transfer), and a point
used by several matches — a corner of view j matched into view j − 1 and into view
j + 1, which arrive with identical coordinates — puts the same noise into all of them.
The design effect κ measures what that costs the centre, locally and to first order
(where both covariances are exact for their noise models): the centre's covariance
under that noise, by a Monte-Carlo propagation — every distinct point moved by fresh
noise of σ̂, shared points once, the centre's Gauss–Newton response at the solution
(:func:`~.radial_refine.centre_response`) — against its covariance under the score's
independent-residual model; κ = √(det / det), the ratio of their areas. The centre's
covariance is the grid's profile-likelihood covariance times κ (N / κ effective
observations): the grid's envelope (16 px steps over ±32 px) keeps the score's actual,
non-quadratic and, with noisy short arcs, multimodal shape (local minima ≈ 1 px apart;
at 1 px noise the score is nearly flat over 30 px), which no local propagation or local
refit sees.
"""
from __future__ import annotations

import numpy as np

from .radial_refine import RefinedCentral, centre_response, point_noise

#: Draws of the propagation: κ's Monte-Carlo error is ≈ 1 / √(2 · 64) ≈ 9 % per axis' variance.
DRAWS = 64


def noise_covariance(ref: RefinedCentral, aspect: float = 1.0, draws: int = DRAWS,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray] | None:
    """((2, 2) px²: the first-order covariance of the free-centre fit ``ref``'s centre
    under the points' noise (see the module docstring), (2, 2) px²: that of independent
    residuals of one variance, :func:`~.radial_refine.centre_response`). None when the
    noise cannot be estimated or the fit's normal matrix is singular."""
    sigma = point_noise(ref, aspect)
    if not np.isfinite(sigma):
        return None
    m = ref.data
    n = len(m.pair)
    _, ids = np.unique(np.vstack([m.first, m.second]), axis=0, return_inverse=True)
    ids = ids.ravel()
    rng = np.random.default_rng(seed)
    moves = []
    for _ in range(draws):
        move = sigma * rng.standard_normal((ids.max() + 1, 2))[ids]
        moves.append((move[:n], move[n:]))
    out = centre_response(ref, moves, aspect)
    if out is None:
        return None
    shifts, naive = out
    return shifts.T @ shifts / draws, naive


def design_effect(ref: RefinedCentral, aspect: float = 1.0) -> float | None:
    """κ = √(det C_noise / det C_independent) (:func:`noise_covariance`): how many
    independent residuals one is worth, inverted. None when either is singular."""
    out = noise_covariance(ref, aspect)
    if out is None:
        return None
    dp, dn = (float(np.linalg.det(c)) for c in out)
    return float(np.sqrt(dp / dn)) if dp > 0 and dn > 0 else None
