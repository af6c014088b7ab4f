"""The distortion centre's covariance from the noise of the matched points (docs/algorithms.md §9.4).

First-order propagation of the measurement noise through the free-centre joint
refinement (:mod:`.radial_refine`): every matched point is a measurement with isotropic
noise of one unknown variance σ² per coordinate, and the fitted parameters move by
δx = -(Jᵀ W J)⁻¹ Jᵀ W δf for a change δf of the residuals (J their Jacobian, W the
soft-L1 loss's curvature ψ'(f) = (1 + f²)^-3/2 at the solution, f in units of the loss
scale), for a change δψ = V δf of the loss's influence ψ(f) = f (1 + f²)^-1/2, δf = D δp
for a change δp of the points. V: the influence's secant ψ(f) / f = (1 + f²)^-1/2 (as
Huber's sandwich, whose meat is E ψ² and bread E ψ': where the residuals reach the
loss's scale, the slope ψ' understates how much of their noise passes through ψ).
Hence cov(centre) = σ² (A D)(A D)ᵀ with A the centre rows of (Jᵀ W J)⁻¹ Jᵀ V.

Why not σ² (Jᵀ J)⁻¹ (the least-squares Hessian): the transfer residual of a match carries
the noise of both its points (its first point's through the transfer), so residuals
differ in variance, and a point used by two matches — a corner of view j matched into
view j - 1 and into view j + 1 — puts the same noise into both, correlating them. On
simulated boards (12 views, consecutive pairs) both together make the true covariance
1.3–1.5× the Hessian's in σ. Points with identical coordinates are taken as one
measurement (that is how a corner shared by two pairs arrives); distinct matches of a
dense pixel lattice of two images would be merged the same way where their coordinates
coincide.

σ is estimated from the residuals, each standardised by its predicted standard deviation
(the norm of its row of D), by the median absolute deviation (robust to the outliers the
loss discounts) corrected for the fitted parameters.

It is first order: where the fit is not linear over the centre's uncertainty (noisy
short arcs) it is too small, so the centre search reports the grid's profile likelihood
instead (:func:`~.radial_centre.profile_covariance`); measured in docs/algorithms.md §9.4.
"""
from __future__ import annotations

import numpy as np

#: Median |N(0, 1)| → σ.
MAD_TO_SIGMA = 1.4826


def centre_covariance(residuals, jacobian, n_data: int, dof_params: int, point_derivatives,
                      points, loss_scale: float) -> np.ndarray | None:
    """(2, 2) px²: the covariance of the parameters 0 and 1 (the centre) of a robust
    least-squares fit.

    residuals (R,) at the solution, its first ``n_data`` rows the data (the others
    noise-free priors); jacobian (R, P), dense or sparse; dof_params: parameters the
    data determine (P less the gauges the priors fix); point_derivatives
    (n_data, Q): each data residual's derivative by each coordinate of the points it
    depends on, points (n_data, Q // 2, 2) px those points (identical coordinates are
    one measurement); loss_scale px: soft-L1's. None when the normal matrix is singular
    or too few data rows remain."""
    f = np.asarray(residuals, float)
    J = jacobian.toarray() if hasattr(jacobian, "toarray") else np.asarray(jacobian, float)
    z = 1.0 + (f / loss_scale) ** 2
    N = J.T @ (z[:, None] ** -1.5 * J)
    try:
        Y = np.linalg.solve(N, np.eye(len(N))[:, :2])                        # (P, 2)
    except np.linalg.LinAlgError:
        return None
    A = (J[:n_data] @ Y).T * z[:n_data] ** -0.5                                # (2, n_data)
    Dv = np.asarray(point_derivatives, float)
    pts = np.asarray(points, float).reshape(n_data * (Dv.shape[1] // 2), 2)
    _, ids = np.unique(pts, axis=0, return_inverse=True)
    ids = ids.reshape(n_data, -1)
    AD = np.zeros((2, 2 * (ids.max() + 1)))
    for k in range(ids.shape[1]):                                              # point k of each row
        for ax in range(2):
            np.add.at(AD, (slice(None), 2 * ids[:, k] + ax), A * Dv[:, 2 * k + ax])
    sd = np.linalg.norm(Dv, axis=1)
    ok = sd > 0
    free = n_data - dof_params
    if ok.sum() < 2 or free <= 0:
        return None
    sigma = MAD_TO_SIGMA * np.median(np.abs(f[:n_data][ok] / sd[ok])) / np.sqrt(free / n_data)
    return sigma ** 2 * (AD @ AD.T)
