"""Trifocal and quadrifocal relations of mixed central views (Sturm §3.4, docs/epipolar.md §3).

For n views of one point, the joint matrix M (3n × (n+4)) acting on
``(1, λ_1 … λ_n, −Q)`` stacks, per view, the rows ``[c_i | D_i (own column) | I]``
with ``D_i = R_i^T B_i l_i`` linear in the lifted point l_i. M is column-rank
deficient, so every maximal minor vanishes; a minor is multilinear in the l_i, and
``T[i, j, …] = det(M_sel)`` with each l replaced by a basis vector is its tensor.

* three views, rows 3-2-2: trilinear tensors (4×4×4 for three para views, 4×3×3 for
  para + two perspective, 3×4×4 …);
* four views, rows 2-2-2-2: quadrilinear tensors (4×4×4×4, 4×3×3×3 …);
* no new constraints beyond four views.

Built for central views with a linear back-projection (perspective, para, division);
affine views (whose rows carry q3 in the identity block) are refused.

Synopsis::

    T = multifocal_tensor([para, persp1, persp2], rows=((0, 1, 2), (0, 1), (0, 1)))
    vals = contract(T, [lift(px0, "sturm4"), lift(px1, "plain"), lift(px2, "plain")])
    rel = tensor_residuals(T, [px0, px1, px2], ["sturm4", "plain", "plain"])   # ≈ 0
"""
from __future__ import annotations

import itertools

import numpy as np

from .errors import EpipolarError
from .estimate import normalising_transform
from .lifting import lift, lift_transform


def _view_blocks(cams, liftings):
    blocks = []
    for cam, lifting in zip(cams, liftings):
        if cam.kind in ("affine", "hyper"):
            raise EpipolarError(f"multifocal tensors are built for central views with a linear "
                                f"back-projection, not {cam.kind} views")
        blocks.append((cam.center, cam.R.T @ cam.back_matrix(lifting)))
    return blocks


def joint_matrix(cams, lifted, liftings=None) -> np.ndarray:
    """(3n, n+4) joint matrix of one n-view correspondence (Sturm eq. 7, corrected rows).

    lifted: list of n lifted points (m_i,) of the views.
    """
    liftings = liftings or [c.default_lifting for c in cams]
    blocks = _view_blocks(cams, liftings)
    n = len(cams)
    M = np.zeros((3 * n, n + 4))
    for i, ((c, D), l) in enumerate(zip(blocks, lifted)):
        M[3 * i:3 * i + 3, 0] = c
        M[3 * i:3 * i + 3, 1 + i] = D @ np.asarray(l, float)
        M[3 * i:3 * i + 3, n + 1:] = np.eye(3)
    return M


def multifocal_tensor(cams, rows, liftings=None) -> np.ndarray:
    """Tensor of the maximal minor of M that keeps ``rows[i]`` (row indices 0..2) of view i.

    ``sum(len(r)) == n + 4`` is required (7 for three views, 8 for four). Returns an array
    of shape (m_1, …, m_n).
    """
    liftings = liftings or [c.default_lifting for c in cams]
    blocks = _view_blocks(cams, liftings)
    n = len(cams)
    if len(rows) != n or sum(len(r) for r in rows) != n + 4:
        raise ValueError(f"{n} views need row choices totalling {n + 4} rows")
    if set().union(*[set(r) for r in rows]) != {0, 1, 2}:
        raise ValueError("the chosen rows leave a coordinate of Q unconstrained: the minor "
                         "vanishes identically (e.g. use rows (0,1),(1,2),(0,2),(0,1))")
    sel = np.concatenate([3 * i + np.asarray(r, int) for i, r in enumerate(rows)])
    dims = [D.shape[1] for _, D in blocks]
    base = np.zeros((3 * n, n + 4))
    for i, (c, _) in enumerate(blocks):
        base[3 * i:3 * i + 3, 0] = c
        base[3 * i:3 * i + 3, n + 1:] = np.eye(3)
    T = np.zeros(dims)
    for idx in itertools.product(*[range(d) for d in dims]):
        M = base.copy()
        for i, k in enumerate(idx):
            M[3 * i:3 * i + 3, 1 + i] = blocks[i][1][:, k]
        T[idx] = np.linalg.det(M[sel])
    return T


def contract(T: np.ndarray, lifted) -> np.ndarray:
    """(N,) values of the multilinear form T on N correspondences (list of (N, m_i))."""
    N = len(lifted[0])
    out = np.broadcast_to(T, (N,) + T.shape)
    for l in lifted:
        out = np.einsum("ni...,ni->n...", out, np.asarray(l, float))
    return out


def relative_residual(T: np.ndarray, lifted) -> np.ndarray:
    """(N,) ``|T(l_1, …, l_n)| / (‖T‖ ∏ ‖l_i‖)``: 0 for exact correspondences."""
    v = contract(T, lifted)
    norm = np.linalg.norm(T) * np.prod([np.linalg.norm(l, axis=1) for l in lifted], axis=0)
    return np.abs(v) / norm


def tensor_residuals(T: np.ndarray, pixels, liftings) -> np.ndarray:
    """(N,) relative residuals of N correspondences (list of (N,2) pixels) in normalised
    coordinates: each view normalised by a similarity (centroid, mean distance √2), lifted,
    and T transformed alike, so that the entries of T and of the points are O(1)."""
    Ts = [lift_transform(normalising_transform(p), lf) for p, lf in zip(pixels, liftings)]
    Tn = T
    for i, L in enumerate(Ts):  # T'[.., a, ..] = sum_i T[.., i, ..] (L^{-1})[i, a]
        Tn = np.moveaxis(np.tensordot(Tn, np.linalg.inv(L), axes=([i], [0])), -1, i)
    return relative_residual(Tn, [lift(p, lf) @ L.T for p, lf, L in zip(pixels, liftings, Ts)])
