"""Plane-based calibration of a linear pushbroom camera: the start of its generic model.

A linear pushbroom (docs/algorithms.md §11, Gupta–Hartley) is a 1D perspective camera translating
along a line: every ray meets the trajectory and a line at infinity, so the linear
axial system has two solutions and the axial tensors stay ambiguous even with the
right one (:data:`core.calib.linear_axial.F_VERDICTS`); no linear start of the thesis
exists for it. Its parametric form gives one instead, which the generic axial (or
non-central) bundle adjustment then frees.

Camera frame: origin at the camera position of track coordinate 0, x normal to the
imaged plane, y along the sensor line, z forward; velocity V per unit of track
coordinate. A point X is imaged at track coordinate ``X_x / V_x`` and at
``fy · Xc_y / Xc_z + cy`` along the line, with ``Xc = X − (X_x / V_x) V``.

Plane-based start (a Zhang-like closed form, derived here). On grid k (points
p̃ = (x, y, 1), pose [c1 c2 t] = rows r1, r2, r3): the track coordinate is affine,
``r1 = V_x a_k``, and the line coordinate a 1D homography (h_k; g_k). With V ⟂ the
imaged plane, ``(h_k; g_k) = μ_k [[fy, cy], [0, 1]] (r2; r3)``; with F_k the 2×2 block of
(h_k; g_k) on (x, y), orthonormality of c1, c2 gives ``F_k^-T (I − V_x² a a^T) F_k^-1 ∝ Ω``
for every grid, Ω = T^T diag(1/fy², 1) T, T = [[1, −cy], [0, 1]]: a 1D search for V_x²
makes those matrices proportional, Ω then gives fy and cy. For any V the pose columns
are ``c_i = a_i V + s_k (0, (h_i − cy g_i)/fy, g_i)``: their orthonormality is fitted over
the 5 intrinsics (fy, cy, V) from that solution and from squinted starts, each grid's
pose follows, and a refinement of intrinsics and poses on the reprojection error ends.

Synopsis::

    pb = calibrate_pushbroom(grids)      # [(id, pixels (N, 2), points (N, 3) z = 0), ...]
    pb.R, pb.t, pb.velocity, pb.fy, pb.cy, pb.track, pb.spread_px
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

from core.calib.degeneracy import DegenerateConfiguration
from core.geometry import mad_sigma

TRACK_AFFINE_PX = 2.0   # robust spread (px) within which a fit counts as exact
MIN_GRIDS, MIN_POINTS = 3, 8


@dataclass(frozen=True)
class PushbroomFit:
    """track: index (0 = u, 1 = v) of the pixel coordinate along the trajectory;
    fy, cy (px): the 1D camera; velocity (3,): camera displacement per unit of track
    coordinate (V_x > 0: the mirror convention of planar data is the caller's);
    R (K, 3, 3), t (K, 3): grid → camera frame; spread_px: robust spread of the
    per-coordinate reprojection residuals (1.4826 · median |residual|)."""

    track: int
    fy: float
    cy: float
    velocity: np.ndarray
    R: np.ndarray
    t: np.ndarray
    spread_px: float

    @property
    def axis_dir(self) -> np.ndarray:
        """Unit direction of the trajectory (camera frame; it passes through the origin)."""
        return self.velocity / np.linalg.norm(self.velocity)


def project(fy, cy, velocity, X: np.ndarray) -> np.ndarray:
    """(N, 2) (track, line) coordinates of camera-frame points X (N, 3)."""
    V = np.asarray(velocity, float)
    s = X[:, 0] / V[0]
    Xc = X - s[:, None] * V
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.column_stack([s, fy * Xc[:, 1] / Xc[:, 2] + cy])


def _affine_fit(px: np.ndarray, X: np.ndarray, j: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Affine map (3,) of the grid coordinates to pixel coordinate j, fitted to the
    observations within 3 robust spreads (two rounds: wrong matches do not bend it);
    its robust spread (px, 1.4826 · median |residual|) and the inlier mask (N,)."""
    A = np.column_stack([X[:, 0], X[:, 1], np.ones(len(X))])
    keep = np.ones(len(X), bool)
    for _ in range(3):
        a, *_ = np.linalg.lstsq(A[keep], px[keep, j], rcond=None)
        r = np.abs(A @ a - px[:, j])
        spread = mad_sigma(r)
        keep = r <= max(3 * spread, 1e-9 * (1 + np.abs(px[:, j]).max()))
    return a, spread, keep


def track_coordinate(grids) -> int | None:
    """Index of the pixel coordinate that is an affine function of the target
    coordinates on every grid (robust spread within TRACK_AFFINE_PX), or None: the
    signature of a linear pushbroom's track. grids: [(id, pixels (N, 2), points (N, 3)), ...]."""
    worst = [max(_affine_fit(px, X, j)[1] for _, px, X in grids) for j in (0, 1)]
    j = int(np.argmin(worst))
    return j if worst[j] <= TRACK_AFFINE_PX else None


def _line_homography(px_line: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(2, 3) rows (h; g) with v ≈ h·p̃ / g·p̃ (normalised DLT), p̃ = (x, y, 1)."""
    m, s = X[:, :2].mean(axis=0), X[:, :2].std() or 1.0
    T = np.array([[1 / s, 0, -m[0] / s], [0, 1 / s, -m[1] / s], [0, 0, 1]])
    p = np.column_stack([(X[:, :2] - m) / s, np.ones(len(X))])
    mv, sv = px_line.mean(), px_line.std() or 1.0
    v = (px_line - mv) / sv
    A = np.hstack([v[:, None] * p, -p])             # v (g·p) − h·p = 0, unknowns (g, h)
    g, h = np.linalg.svd(A)[2][-1].reshape(2, 3)
    return np.stack([sv * h + mv * g, g]) @ T      # back to pixels and grid units


def _grid_maps(grids, track: int):
    """Per grid: the affine track map a (K, 3) and the line homography rows (h; g)
    (K, 2, 3), g oriented so that g·p̃ > 0 on the grid's points (they are in front)."""
    a, HG = [], []
    for _, px, X in grids:
        ak, _, keep = _affine_fit(px, X, track)
        a.append(ak)
        HG.append(_line_homography(px[keep, 1 - track], X[keep]))
    a, HG = np.array(a), np.array(HG)
    for k, (_, _, X) in enumerate(grids):
        if np.median(X[:, 0] * HG[k, 1, 0] + X[:, 1] * HG[k, 1, 1] + HG[k, 1, 2]) < 0:
            HG[k] = -HG[k]
    return a, HG


def _squint_free(a, HG):
    """(fy, cy, V_x) of the closed form with V ⟂ the imaged plane (module docstring), or
    None when the grids admit no consistent focal length under that assumption."""
    Finv = np.linalg.inv(HG[:, :, :2])                                       # F_k^-1
    P = np.einsum("kji,kjl->kil", Finv, Finv)                                # F^-T F^-1
    b = np.einsum("kji,kj->ki", Finv, a[:, :2])                              # F^-T a
    S = b[:, :, None] * b[:, None, :]
    t_max = float(np.min(1.0 / np.einsum("ki,ki->k", a[:, :2], a[:, :2])))

    def unit(tt):
        M = P - tt * S
        m = np.column_stack([M[:, 0, 0], M[:, 0, 1], M[:, 1, 1]])
        m *= np.sign(m[:, 0] + m[:, 2])[:, None]
        return m / np.linalg.norm(m, axis=1, keepdims=True)

    def cost(tt):
        s = np.linalg.svd(unit(tt), compute_uv=False)
        return 1.0 - s[0] ** 2 / len(a)

    ts = np.linspace(0, t_max, 401)[1:]
    i = int(np.argmin([cost(x) for x in ts]))
    lo, hi = ts[max(i - 1, 0)] if i else 0.0, ts[min(i + 1, len(ts) - 1)]
    tt = float(minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-12 * t_max}).x)
    om = np.linalg.svd(unit(tt))[2][0]
    om *= np.sign(om[0] + om[2])
    det = om[0] * om[2] - om[1] ** 2
    if om[0] <= 0 or det <= 0:
        return None
    om *= om[0] / det                        # Ω = T^T diag(γ, 1) T: det(Ω) / Ω₁₁ = 1
    return 1.0 / np.sqrt(om[0]), -om[1] / om[0], np.sqrt(tt)


def _columns(x, a, HG):
    """Pose columns c1, c2, t (K, 3) each for intrinsics x = (fy, cy, V (3)): c_i = a_i V
    + s z_i, z_i = (0, (h_i − cy g_i)/fy, g_i), with each grid's scale s from
    |c1|² + |c2|² = 2 (the positive root)."""
    fy, cy, V = x[0], x[1], x[2:5]
    Z = np.stack([np.zeros(HG.shape[::2]), (HG[:, 0] - cy * HG[:, 1]) / fy, HG[:, 1]],
                 axis=1)                                                      # (K, 3, 3)
    A = np.einsum("kij,kij->k", Z[:, :, :2], Z[:, :, :2])
    B = 2 * np.einsum("ki,ki->k", a[:, :2], np.einsum("i,kij->kj", V, Z)[:, :2])
    C = np.einsum("ki,ki->k", a[:, :2], a[:, :2]) * (V @ V) - 2
    s = (-B + np.sqrt(np.maximum(B * B - 4 * A * C, 0))) / (2 * A)
    cols = a[:, None, :] * V[None, :, None] + s[:, None, None] * Z              # (K, 3, 3)
    return cols[:, :, 0], cols[:, :, 1], cols[:, :, 2]


def _closed_form(grids, track: int):
    """Intrinsics (fy, cy, V) and poses R (K, 3, 3), t (K, 3) from the affine track maps
    and the line homographies: the squint-free closed form, then the orthonormality of
    the pose columns fitted over the 5 intrinsics from it and from squinted starts
    (track up to 50° off the imaged plane's normal). Raises DegenerateConfiguration."""
    a, HG = _grid_maps(grids, track)
    norm_a = np.linalg.norm(a[:, :2], axis=1)
    if np.any(norm_a <= 0):
        raise DegenerateConfiguration("pushbroom start: a grid's track coordinate does not "
                                      "vary across it")

    def fun(x):
        c1, c2, _ = _columns(x, a, HG)
        return np.concatenate([np.einsum("ki,ki->k", c1, c1) - np.einsum("ki,ki->k", c2, c2),
                               2 * np.einsum("ki,ki->k", c1, c2)])

    line = np.concatenate([px[:, 1 - track] for _, px, _ in grids])
    spread = float(np.percentile(line, 95) - np.percentile(line, 5)) or 1.0
    base = _squint_free(a, HG)
    starts = [] if base is None else [base]
    starts += [(f * spread, float(np.median(line)), 0.7 / norm_a.max()) for f in (0.5, 1, 2)]
    best = None
    for (fy, cy, vx), ey, ez in itertools.product(starts, np.tan(np.radians([-40, 0, 40])),
                                                  np.tan(np.radians([-50, -25, 0, 25, 50]))):
        x0 = np.array([fy, cy, vx, ey * vx, ez * vx])
        sol = least_squares(fun, x0, x_scale=np.abs(x0) + [1, spread, vx, vx, vx],
                            max_nfev=200)
        if best is None or sol.cost < best.cost:
            best = sol
        if best.cost < 1e-20:            # exact data: nothing left to find
            break
    x = best.x.copy()
    if x[0] < 0:  # (fy, V_y) → (−fy, −V_y) mirrors every pose in y at the same cost
        x[0], x[3] = -x[0], -x[3]
    if x[0] == 0 or x[2] == 0:
        raise DegenerateConfiguration("pushbroom start: the grids admit no consistent "
                                      "focal length (not a linear pushbroom, or grids too alike)")
    c1, c2, t = _columns(x, a, HG)
    R = []
    for k in range(len(grids)):
        U, _, Wt = np.linalg.svd(np.column_stack([c1[k], c2[k], np.cross(c1[k], c2[k])]))
        R.append(U @ np.diag([1, 1, np.linalg.det(U @ Wt)]) @ Wt)
    return x[0], x[1], x[2:5], np.array(R), t


def _refine(grids, track, fy, cy, V, R, t):
    """Trust-region refinement of intrinsics and poses on the reprojection error (soft-L1
    at 1 px: wrong matches do not bend it); returns them and the residuals' robust
    spread (px, 1.4826 · median |residual| per coordinate)."""
    K = len(grids)
    sizes = [len(px) for _, px, _ in grids]
    obs = np.concatenate([px[:, [track, 1 - track]] for _, px, _ in grids])
    X0 = np.concatenate([X for _, _, X in grids])
    slot = np.repeat(np.arange(K), sizes)

    def unpack(x):
        Rk = Rotation.from_rotvec(x[5:].reshape(K, 6)[:, :3]).as_matrix()
        return x[0], x[1], x[2:5], Rk, x[5:].reshape(K, 6)[:, 3:]

    def fun(x):
        f, c, v, Rk, tk = unpack(x)
        Xc = np.einsum("nij,nj->ni", Rk[slot], X0) + tk[slot]
        return (project(f, c, v, Xc) - obs).ravel()

    J = lil_matrix((2 * len(obs), 5 + 6 * K), dtype=int)
    J[:, :5] = 1
    for k in range(K):
        rows = np.flatnonzero(np.repeat(slot == k, 2))
        J[rows[:, None], 5 + 6 * k + np.arange(6)] = 1
    x0 = np.concatenate([[fy, cy], V, np.column_stack(
        [Rotation.from_matrix(R).as_rotvec(), t]).ravel()])
    sol = least_squares(fun, x0, jac_sparsity=J, x_scale="jac", method="trf", max_nfev=100,
                        loss="soft_l1", f_scale=1.0)
    f, c, v, Rk, tk = unpack(sol.x)
    return f, c, v, Rk, tk, mad_sigma(sol.fun)


def calibrate_pushbroom(grids) -> PushbroomFit:
    """Linear pushbroom from K ≥ 3 planar grids (module docstring).

    grids: [(id, pixels (N, 2) px, points (N, 3) grid frame, z = 0), ...]. Raises
    DegenerateConfiguration with a one-line reason: fewer than 3 grids or 8 points on
    one, 3D points, no pixel coordinate affine on every grid, no consistent focal length,
    or a fit that leaves more than TRACK_AFFINE_PX.
    """
    if len(grids) < MIN_GRIDS:
        raise DegenerateConfiguration(f"pushbroom start: {len(grids)} grids, at least "
                                      f"{MIN_GRIDS} needed")
    if any(len(px) < MIN_POINTS for _, px, _ in grids):
        raise DegenerateConfiguration(f"pushbroom start: every grid needs at least "
                                      f"{MIN_POINTS} points")
    if any(np.abs(X[:, 2]).max() > 1e-9 * max(np.abs(X).max(), 1.0) for _, _, X in grids):
        raise DegenerateConfiguration("pushbroom start: needs planar grids (z = 0)")
    track = track_coordinate(grids)
    if track is None:
        raise DegenerateConfiguration(
            "pushbroom start: no pixel coordinate is an affine function of the target "
            f"coordinates on every grid (within {TRACK_AFFINE_PX:g} px): not a linear pushbroom")
    fy, cy, V, R, t = _closed_form(grids, track)
    fy, cy, V, R, t, spread = _refine(grids, track, fy, cy, V, R, t)
    if spread > TRACK_AFFINE_PX:
        raise DegenerateConfiguration(f"pushbroom start: the fit leaves {spread:.3g} px "
                                      "(robust spread): not a linear pushbroom")
    if V[0] < 0:                              # the refinement may cross the mirror: undo
        D, Dz = np.diag([-1.0, 1, 1]), np.diag([1.0, 1, -1])
        V, R, t = D @ V, D @ R @ Dz, t @ D
    return PushbroomFit(track, float(fy), float(cy), np.asarray(V, float), R, t, spread)
