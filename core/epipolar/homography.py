"""Plane homographies between mixed views: lifted source -> plain target (docs/epipolar.md §4.1).

For a scene plane ``n^T X + d = 0``, a source camera with a linear lifted
back-projection (para 4-lift, division, perspective …) and a target with a linear
projection P (perspective or affine), ``q_target ~ H l_source`` with

    H = P [[c n^T − (n^T c + d) I], [n^T]] R^T B          (3, m)

which for a perspective target is Sturm's ``K_p R_p [(t_c − t_p) n^T − (n^T t_c + d) I] R_c^T B_c``.
It is one-directional: the inverse (target -> para) is not linear.

Synopsis::

    H = plane_homography(cam_para, cam_persp, n, d)          # (3,4)
    H = estimate_homography(px_para, px_persp, "sturm4")      # DLT, >= 6 points
    px = transfer_points(H, px_para, "sturm4")                      # (N,2) in the target
"""
from __future__ import annotations

import numpy as np

from .errors import Degenerate, TooFewCorrespondences
from .estimate import _check_pixels, normalising_transform
from .lifting import LIFT_DIM, check_lifting, lift, lift_transform


def plane_homography(src, dst, n: np.ndarray, d: float, lifting: str | None = None) -> np.ndarray:
    """(3, m) homography of the plane ``n·X + d = 0`` from camera ``src`` to camera ``dst``."""
    lifting = lifting or src.default_lifting
    n = np.asarray(n, float).reshape(3)
    c = src.center
    G = np.vstack([np.outer(c, n) - (n @ c + d) * np.eye(3), n[None, :]])  # (4,3)
    return dst.projection_matrix() @ G @ src.R.T @ src.back_matrix(lifting)


def estimate_homography(px_src: np.ndarray, px_dst: np.ndarray, lifting: str) -> np.ndarray:
    """DLT estimate of the (3, m) homography ``q_dst ~ H lift(q_src)`` (docs/epipolar.md §4.1).

    Each pair gives ``[0, −w l^T, v l^T]`` and ``[w l^T, 0, −u l^T]``; normalised with T
    (target) and the lifted T (source); ``H = T_dst^{-1} H_n L_src``. Needs
    ``ceil((3m − 1)/2)`` points (6 for the 3×4 para case).
    """
    check_lifting(lifting)
    p_s, p_d = _check_pixels(px_src, px_dst)
    m = LIFT_DIM[lifting]
    need = int(np.ceil((3 * m - 1) / 2))
    if len(p_s) < need:
        raise TooFewCorrespondences(f"a 3×{m} plane homography needs at least {need} points, "
                                    f"got {len(p_s)}")
    Ts, Td = normalising_transform(p_s), normalising_transform(p_d)
    Ls = lift_transform(Ts, lifting)
    l = lift(p_s, lifting) @ Ls.T
    q = np.column_stack([p_d, np.ones(len(p_d))]) @ Td.T
    z = np.zeros_like(l)
    u, v, w = q[:, :1], q[:, 1:2], q[:, 2:]
    A = np.vstack([np.hstack([z, -w * l, v * l]), np.hstack([w * l, z, -u * l])])
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    s_full = np.concatenate([s, np.zeros(A.shape[1] - len(s))])
    if s_full[-2] < 1e-10 * s_full[0]:
        raise Degenerate("the points do not determine the plane homography (collinear points "
                         "or a plane through the para viewpoint)")
    Hn = Vt[-1].reshape(3, m)
    H = np.linalg.solve(Td, Hn) @ Ls
    return H / np.linalg.norm(H)


def transfer_points(H: np.ndarray, px_src: np.ndarray, lifting: str) -> np.ndarray:
    """Map source pixels (N,2) through a (3, m) homography to target pixels (N,2)."""
    q = lift(px_src, lifting) @ np.asarray(H, float).T
    with np.errstate(invalid="ignore", divide="ignore"):
        return q[:, :2] / q[:, 2:]
