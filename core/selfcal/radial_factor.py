"""Factorisation K = L M and its resolution (docs/algorithms.md §9.3 steps 3–5, §9.5).

``K`` stacks, column-wise, one (n, 4) block per directed view pair (circles of the
pair's reference image, rows in a common circle order); all blocks share L, whose rows
are (r_i / d_i, r_i)::

    s = np.linalg.svd(K, compute_uv=False)            # rank: k_rank(s, ...)
    r = central_radii(K)                               # (n,) central: rank 1, up to scale
    cf = central_factor([S_1, S_2, ...])               # central, on the sphere: angles (n,)
    rho, d, motions, rms = refine_noncentral(blocks, U2, motions0, X0)   # rank 2

Non-central resolution (Raycal's, docs/algorithms.md §9.3 step 4). On two views, thesis
eq. 10.2 of one direction leaves L = U₂ X with a 4-dof X undetermined (the thesis's open
question). Using *both* directions of each pair (the reverse pair's motion is the
inverse motion, its circles the same circles) leaves only the two gauges of a radially
symmetric camera: a global scale and a shift of the frame along the axis, which act as
X → X G and keep every ray's slope ρ = r / d. So ρ_i is recovered exactly and the
vertices d_i up to ``d → s d + δ``. The refinement is Levenberg–Marquardt on the
normalised eq. 10.2 residuals of all blocks over X and every pair's (R, t, plane),
started from the thesis's approximate fix (vertices coincide, radii as the central
profile: X of rank one, opened by a small second-vector weight) with each pair's motion
from the central plane homography (:mod:`.radial_pose`).

Central resolution on the sphere (:func:`central_factor`). Dividing every circle's Σ by
its tail (b23, b13) makes K's rows r_i = tan θ_i, infinite at 90° (the tail vanishes
there) and of either sign beyond, where catadioptric cameras see. Instead each circle's
line is kept as a homogeneous pair: a closed form (each direction's lines (ρ_ij, w_ij)
on its common (k) and (b) directions, brought to the first direction's gauge by least
squares and averaged as unoriented lines) starts alternating least squares on
Σ_ij ≈ λ_ij (p_i M_j, q_i B_j) over all circles and directions (the thesis's rank-1 fit
of K, with the per-circle scales λ free instead of divided out by the tails); θ_i ∈ [0, π)
is the angle of the line (p_i, q_i), oriented to increase with the image radius. Every
quantity stays bounded, and 90° is a circle like any other.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .errors import SelfCalibrationError
from .radial_circles import Polar
from .radial_geometry import azimuth_rows, coupled_variables


@dataclass(frozen=True)
class Block:
    """One directed view pair: matches on the circles of its reference image.

    pair: index of the (undirected) view pair; reverse: True when the reference image is
    the pair's second view (its motion is the inverse of the pair's); pol: the matches'
    polar coordinates; label: (m,) circle index of each match; rows (m, 6): Γ's rows.
    """

    pair: int
    reverse: bool
    pol: Polar
    label: np.ndarray
    rows: np.ndarray = field(init=False, repr=False)
    cos_sin_beta: tuple = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "rows", azimuth_rows(self.pol.alpha, self.pol.beta))
        object.__setattr__(self, "cos_sin_beta", (np.cos(self.pol.beta), np.sin(self.pol.beta)))


def central_radii(K: np.ndarray) -> np.ndarray:
    """Cone radii (n,) of a central camera from K (rank 1): the first left singular
    vector, signed so that most radii are positive, scaled to max |r| = 1."""
    u = np.linalg.svd(K, full_matrices=False)[0][:, 0]
    if np.sum(u) < 0:
        u = -u
    return u / np.abs(u).max()


@dataclass(frozen=True)
class CentralFactor:
    """theta (n,) rad in [0, π), up to the central gauge (tan θ ↦ s tan θ), with
    median |tan θ| = 1; K (n, 4 J): the circles' (k21, k22, k11, k12) scaled consistently
    across the J directions (rank 1 for central data; rows bounded); sigma_hat (J, n, 6):
    every Σ rebuilt from the rank-1 model (the centre-search score)."""

    theta: np.ndarray
    K: np.ndarray
    sigma_hat: np.ndarray


def _principal(x: np.ndarray) -> np.ndarray:
    """Unit principal direction of the rows of x (m, k)."""
    return np.linalg.svd(x, full_matrices=False)[2][0]


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def _closed_form(S: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The start of :func:`central_factor`: per direction its common (k) direction m̂_j and
    (b) direction b̂_j, each circle's line (ρ_ij, w_ij) on them, brought to the first
    direction's gauge by γ_j (least squares on ρ_ij w_i1 = γ_j w_ij ρ_i1) and averaged as
    unoriented lines. Returns ψ (n,) rad, M (J, 4) = γ_j m̂_j and B (J, 2) = b̂_j."""
    m_hat = np.array([_principal(x[:, :4]) for x in S])                        # (J, 4)
    b_hat = np.array([_principal(x[:, 4:]) for x in S])                        # (J, 2)
    lines = _unit(np.stack([np.einsum("jnk,jk->jn", S[:, :, :4], m_hat),
                            np.einsum("jnk,jk->jn", S[:, :, 4:], b_hat)], -1))   # (J, n, 2): (ρ, w)
    rho, w = lines[..., 0], lines[..., 1]
    a, b = rho * w[:1], w * rho[:1]
    gamma = np.einsum("jn,jn->j", a, b) / np.maximum(np.einsum("jn,jn->j", b, b), 1e-300)
    if np.any(~np.isfinite(gamma) | (np.abs(gamma) < 1e-12)):
        raise SelfCalibrationError("the circles' cones cannot be brought to one scale: every "
                                   "circle lies on the axis (θ = 0) in some direction")
    g = _unit(np.stack([rho / gamma[:, None], w], -1))
    psi = 0.5 * np.arctan2(np.sum(2 * g[..., 0] * g[..., 1], 0), np.sum(g[..., 1] ** 2 - g[..., 0] ** 2, 0))
    return psi, gamma[:, None] * m_hat, b_hat


def _scales(S: np.ndarray, pq: np.ndarray, M: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The model Σ̂_ij = (p_i M_j, q_i B_j) (J, n, 6) and each data Σ_ij's scale λ_ij (J, n)
    on it (least squares)."""
    model = np.concatenate([pq[None, :, :1] * M[:, None, :], pq[None, :, 1:] * B[:, None, :]], -1)
    lam = np.einsum("jnk,jnk->jn", S, model) / np.maximum(np.einsum("jnk,jnk->jn", model, model), 1e-300)
    return model, lam


def _per_direction(lam: np.ndarray, c: np.ndarray, X: np.ndarray) -> np.ndarray:
    """V (J, k) minimising Σ_i |X_ij - λ_ij c_i V_j|² (lam (J, n), c (n,), X (J, n, k))."""
    den = np.maximum(np.einsum("jn,n->j", lam ** 2, c ** 2), 1e-300)
    return np.einsum("jn,n,jnk->jk", lam, c, X) / den[:, None]


def _per_circle(lam: np.ndarray, X: np.ndarray, V: np.ndarray) -> np.ndarray:
    """c (n,) minimising Σ_j |X_ij - λ_ij c_i V_j|²."""
    den = np.maximum(np.einsum("jn,j->n", lam ** 2, (V ** 2).sum(1)), 1e-300)
    return np.einsum("jn,jnk,jk->n", lam, X, V) / den


def oriented_angles(psi: np.ndarray) -> np.ndarray:
    """Line angles ψ (n,) rad in [0, π) or their reflection π - ψ (the orientation lines
    do not carry): the one increasing outwards, when most steps between circles agree;
    else (angles too noisy to show it) the one with most rays below 90° (the thesis's
    positive radii)."""
    steps = np.sum(np.sign(np.diff(psi)))
    if abs(steps) >= 0.5 * (len(psi) - 1) and steps != 0:
        return psi if steps > 0 else np.pi - psi
    return psi if np.sum(psi < np.pi / 2) >= 0.5 * len(psi) else np.pi - psi


def central_factor(sigmas: list[np.ndarray], iterations: int = 20) -> CentralFactor:
    """The central rank-1 resolution on the sphere (see the module docstring): the closed
    form of :func:`_closed_form`, then ``iterations`` rounds of alternating least squares
    on Σ_ij ≈ λ_ij (p_i M_j, q_i B_j) — per-match-set scales λ, per-circle lines (p, q),
    per-direction M, B — the thesis's rank-1 fit of K without dividing by the tails.

    sigmas: per direction j the circles' Σ (n, 6), any scale, rows in a common circle order.
    """
    S = np.array([_unit(np.asarray(x, float)) for x in sigmas])               # (J, n, 6)
    psi, M, B = _closed_form(S)
    pq = np.column_stack([np.sin(psi), np.cos(psi)])
    k, tails = S[:, :, :4], S[:, :, 4:]
    for _ in range(iterations):
        _, lam = _scales(S, pq, M, B)
        M, B = _per_direction(lam, pq[:, 0], k), _per_direction(lam, pq[:, 1], tails)
        pq = _unit(np.column_stack([_per_circle(lam, k, M), _per_circle(lam, tails, B)]))
    model, lam = _scales(S, pq, M, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        K = np.hstack(list(S[:, :, :4] / lam[..., None]))                     # ≈ p_i M_j: bounded rows
    K[~np.isfinite(K)] = 0.0
    psi = oriented_angles(np.mod(np.arctan2(pq[:, 0], pq[:, 1]), np.pi))
    t = np.abs(np.tan(psi))
    return CentralFactor(np.arctan2(np.sin(psi), np.cos(psi) * np.median(t)), K, model)


def left_basis(K: np.ndarray) -> np.ndarray:
    """U₂ (n, 2): K's two left singular vectors (the column space of L), the first
    signed so that its entries sum to a positive number."""
    u = np.linalg.svd(K, full_matrices=False)[0][:, :2].copy()
    if np.sum(u[:, 0]) < 0:
        u[:, 0] = -u[:, 0]
    return u


def directed_motion(R: np.ndarray, t: np.ndarray, plane: np.ndarray, reverse: bool):
    """(R, t, plane) of a pair, or of its reverse: ``X_ref = Rᵀ (X_other - t)`` and the
    plane in the other camera's frame."""
    if not reverse:
        return R, t, plane
    return R.T, -R.T @ t, R @ plane / (1.0 + plane @ (R.T @ t))


def block_residuals(block: Block, motion, rho: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Normalised eq. 10.2 residuals (m,) of a block: the sine of each match's azimuth
    error, for cones (ρ_i = r_i / d_i, d_i) and the pair's motion (R, t, plane)."""
    R, t, plane = directed_motion(*motion, block.reverse)
    a, b = coupled_variables(R, t, plane)
    lab = block.label
    r = (rho * d)[lab]
    k = rho[lab][:, None] * np.array([a[1, 0], a[1, 1], a[0, 0], a[0, 1]]) \
        + r[:, None] * np.array([b[1, 0], b[1, 1], b[0, 0], b[0, 1]])      # (m, 4)
    rows = block.rows
    num = np.einsum("ij,ij->i", rows[:, :4], k) + rows[:, 4] * b[1, 2] + rows[:, 5] * b[0, 2]
    cb, sb = block.cos_sin_beta
    X = cb * k[:, 2] + sb * k[:, 3] + b[0, 2]
    Y = cb * k[:, 0] + sb * k[:, 1] + b[1, 2]
    return num / np.hypot(X, Y)


def _cones(U2: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slopes ρ and vertices d (n,) of L = U₂ X (rows (ρ_i, r_i), r_i = ρ_i d_i)."""
    L = U2 @ X.reshape(2, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return L[:, 0], L[:, 1] / L[:, 0]


def _unpack(x: np.ndarray, n_pairs: int):
    motions = []
    for k in range(n_pairs):
        p = x[4 + 9 * k:13 + 9 * k]
        motions.append((Rotation.from_rotvec(p[:3]).as_matrix(), p[3:6], p[6:9]))
    return x[:4], motions


def refine_noncentral(blocks: list[Block], U2: np.ndarray, motions: list, X: np.ndarray,
                      max_nfev: int = 200) -> tuple[np.ndarray, np.ndarray, list, float]:
    """Levenberg–Marquardt on all blocks' normalised eq. 10.2 over X and the motions.

    U2: (n, 2) K's two left singular vectors; the cones are L = U₂ X, X (2, 2).
    motions: per pair (R, t, plane) initial. The two gauges (global scale, axial shift)
    are left free (LM's damping handles them; fixing them by penalties stalls it).
    Returns (ρ (n,), d (n,) normalised to d_0 = 1, motions, rms of the residuals).
    """
    n_pairs = len(motions)
    x0 = np.concatenate([np.ravel(X)] + [np.concatenate([Rotation.from_matrix(R).as_rotvec(), t, pl])
                                        for R, t, pl in motions])

    def fun(x):
        Xm, mo = _unpack(x, n_pairs)
        rho, d = _cones(U2, Xm)
        res = np.concatenate([block_residuals(b, mo[b.pair], rho, d) for b in blocks])
        return np.nan_to_num(res, nan=1.0)

    sol = least_squares(fun, x0, method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=max_nfev)
    Xm, mo = _unpack(sol.x, n_pairs)
    rho, d = _cones(U2, Xm)
    return rho, d / d[0], mo, float(np.sqrt(np.mean(sol.fun ** 2)))


def k_rank(s: np.ndarray, rel_tol: float, gap: float) -> int:
    """Rank (1 or 2) of K from its singular values s: 2 when s2/s1 > rel_tol and
    s2 > gap · s3 (a clear step after the second value), else 1."""
    s = np.asarray(s, float) / s[0]
    if len(s) < 2:
        return 1
    s3 = s[2] if len(s) > 2 else 0.0
    return 2 if s[1] > rel_tol and s[1] > gap * s3 else 1


def check_rank(s: np.ndarray, kind: str, rel_tol: float, gap: float) -> str | None:
    """A warning (§10.4 item 13) when K's rank contradicts a central ``kind``, else None;
    raises SelfCalibrationError when a non-central ``kind`` meets a rank-1 K."""
    rank = k_rank(s, rel_tol, gap)
    ratio = s[1] / s[0] if len(s) > 1 else 0.0
    if kind == "central" and rank == 2:
        return f"K has rank 2 (s2/s1 = {ratio:.2g}): the data look non-central"
    if kind == "noncentral" and rank == 1:
        raise SelfCalibrationError(
            f"K has rank 1 (s2/s1 = {ratio:.2g}): the cones (r, d) cannot be separated — the "
            "camera is central, or the motion is a pure translation parallel to a "
            "fronto-parallel plane; use the central model")
    return None
