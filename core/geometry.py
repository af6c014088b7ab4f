"""Small geometry helpers shared by every part of ``core`` (as mrcal's poseutils).

Conventions: vectors are the last axis, so every function takes a stack ``(..., 3)``;
rotation matrices act on column vectors, X' = R X; a rotation vector w (rad) is the
axis times the angle; a pose vector is (w, t) (6,) with X_model = R(w) X_target + t.

Synopsis::

    S = skew(v)                   # (..., 3, 3), S @ x = v × x
    R = rodrigues(w)              # (..., 3, 3) from rotation vectors (..., 3)
    w = rotation_vector(R)        # (..., 3) its inverse, angle in [0, π]
    R = rotation_about(axis, a)   # (3, 3) by angle a (rad) about axis (3,)
    d = unit(v)                   # (..., 3) unit rows
    s = mad_sigma(r)              # 1.4826 · median |r|: σ of Gaussian residuals r
    v = pose_vectors(R, t)        # (K, 6) from R (K, 3, 3), t (K, 3); poses_from_vectors back
    U = frame_of(d)               # (N, 3, 3) ray frames (e1, e2, d) of unit directions (N, 3)
    rot_x(a), rot_y(b)            # (..., 3, 3) elementary rotations; d_rot_x, d_rot_y their derivatives
"""
from __future__ import annotations

import math

import numpy as np

MAD_TO_SIGMA = 1.4826      # σ of a Gaussian / its median absolute deviation


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors v (..., 3): skew(v) @ w = v × w."""
    v = np.asarray(v, float)
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of rotation vectors w (..., 3) (rad), smooth at 0."""
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    with np.errstate(invalid="ignore", divide="ignore"):
        sa = np.where(th > 1e-12, np.sin(th) / th, 1.0)
        ca = np.where(th > 1e-12, (1 - np.cos(th)) / th ** 2, 0.5)
    return np.eye(3) + sa * K + ca * (K @ K)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (rad, angle in [0, π]) of rotation matrices R (..., 3, 3).

    Through the unit quaternion, taken from the largest of the trace and the diagonal
    (Markley's choice), so it is accurate at every angle, π included; a slightly
    non-orthonormal R gives the vector of a nearby rotation.
    """
    R = np.asarray(R, float)
    tr = np.trace(R, axis1=-2, axis2=-1)
    d = np.diagonal(R, axis1=-2, axis2=-1)
    cand = np.concatenate([d, tr[..., None]], axis=-1)          # (..., 4)
    k = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))                           # (x, y, z, w)
    for i in range(3):
        j, m = (i + 1) % 3, (i + 2) % 3
        sel = k == i
        qi = q[sel]
        qi[:, i] = 1 - tr[sel] + 2 * R[sel][:, i, i]
        qi[:, j] = R[sel][:, j, i] + R[sel][:, i, j]
        qi[:, m] = R[sel][:, m, i] + R[sel][:, i, m]
        qi[:, 3] = R[sel][:, m, j] - R[sel][:, j, m]
        q[sel] = qi
    sel = k == 3
    qw = q[sel]
    qw[:, 0] = R[sel][:, 2, 1] - R[sel][:, 1, 2]
    qw[:, 1] = R[sel][:, 0, 2] - R[sel][:, 2, 0]
    qw[:, 2] = R[sel][:, 1, 0] - R[sel][:, 0, 1]
    qw[:, 3] = 1 + tr[sel]
    q[sel] = qw
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., 3:] < 0, -q, q)                         # w ≥ 0: angle ≤ π
    n = np.linalg.norm(q[..., :3], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(n > 1e-12, 2 * np.arctan2(n, q[..., 3]) / n, 2 / q[..., 3])
    return q[..., :3] * scale[..., None]


def rotation_about(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` rad about ``axis`` (3,) (any length > 0)."""
    k = unit(np.asarray(axis, float))
    K = skew(k)
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors v (..., 3) scaled to unit length (zero rows give NaN)."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def mad_sigma(r: np.ndarray) -> float:
    """Robust σ of residuals r (any shape): 1.4826 · median |r| (the per-coordinate
    spread; :func:`core.calib.outliers.robust_sigma` is its analogue for 2D lengths)."""
    return MAD_TO_SIGMA * float(np.median(np.abs(r)))


def pose_vectors(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(K, 6) pose vectors (rotation vector, translation) of R (K, 3, 3), t (K, 3)."""
    return np.concatenate([rotation_vector(R), t], axis=1)


def poses_from_vectors(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (K, 3, 3), t (K, 3)) of pose vectors v (K·6,) or (K, 6)."""
    v = v.reshape(-1, 6)
    return rodrigues(v[:, :3]), v[:, 3:].copy()


def rot_x(a: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by angles a (...,) rad about x."""
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def rot_y(b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by angles b (...,) rad about y."""
    c, s, o, z = np.cos(b), np.sin(b), np.ones_like(b), np.zeros_like(b)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def d_rot_x(a: np.ndarray) -> np.ndarray:
    """(..., 3, 3) derivatives d rot_x / da."""
    c, s, z = np.cos(a), np.sin(a), np.zeros_like(a)
    return np.stack([np.stack([z, z, z], -1), np.stack([z, -s, -c], -1),
                     np.stack([z, c, -s], -1)], -2)


def d_rot_y(b: np.ndarray) -> np.ndarray:
    """(..., 3, 3) derivatives d rot_y / db."""
    c, s, z = np.cos(b), np.sin(b), np.zeros_like(b)
    return np.stack([np.stack([-s, z, c], -1), np.stack([z, z, z], -1),
                     np.stack([-c, z, -s], -1)], -2)


def frame_of(directions: np.ndarray) -> np.ndarray:
    """(N, 3) unit directions -> (N, 3, 3) rotations U with U e3 = d (columns e1, e2, d)."""
    d = np.asarray(directions, float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    helper = np.where((np.abs(d[:, 0]) < 0.9)[:, None], [1.0, 0, 0], [0, 1.0, 0])
    e1 = np.cross(helper, d)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(d, e1)
    return np.stack([e1, e2, d], axis=2)
