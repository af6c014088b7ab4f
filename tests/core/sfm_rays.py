"""Model-free ray observations with ground truth for the SfM bundle tests.

``ray_scene`` puts P points in a box about 10 units in front of V views (view 0 is the
world frame) and, for every view, one ray per point: central (every origin at the
view's centre), a two-centre rig (origins at ±0.5 along x, alternating), or oblique (a
random origin within 0.5 of the centre). Directions may be perturbed by ``noise`` rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import rodrigues


@dataclass(frozen=True)
class RayScene:
    view: np.ndarray        # (M,)
    point: np.ndarray       # (M,)
    origins: np.ndarray     # (M, 3) view frames
    directions: np.ndarray  # (M, 3) unit, view frames
    R: np.ndarray           # (V, 3, 3) view -> world
    t: np.ndarray           # (V, 3)
    points: np.ndarray      # (P, 3) world


def _origins(kind: str, n: int, rng) -> np.ndarray:
    if kind == "central":
        return np.zeros((n, 3))
    if kind == "stereo":
        return np.column_stack([np.where(np.arange(n) % 2, 0.5, -0.5), np.zeros(n), np.zeros(n)])
    return rng.uniform(-0.5, 0.5, (n, 3))


def ray_scene(kinds=("central", "central"), n_points=30, noise=0.0, seed=0) -> RayScene:
    rng = np.random.default_rng(seed)
    V = len(kinds)
    C = rng.uniform([-3, -3, 8], [3, 3, 14], (n_points, 3))
    R, t = [np.eye(3)], [np.zeros(3)]
    for v in range(1, V):
        ang = np.radians(12.0 * v)
        c = np.array([10 * np.sin(ang), rng.uniform(-0.5, 0.5), 11 - 10 * np.cos(ang)])
        R.append(rodrigues(np.array([0.0, -ang, 0.0]) + rng.normal(0, 0.02, 3)))
        t.append(c)
    R, t = np.array(R), np.array(t)
    views, pts, O, D = [], [], [], []
    for v, kind in enumerate(kinds):
        y = (C - t[v]) @ R[v]
        o = _origins(kind, n_points, rng)
        d = y - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        if noise:
            d = d + rng.normal(0, noise, d.shape)
            d /= np.linalg.norm(d, axis=1, keepdims=True)
        views.append(np.full(n_points, v))
        pts.append(np.arange(n_points))
        O.append(o)
        D.append(d)
    return RayScene(np.concatenate(views), np.concatenate(pts), np.concatenate(O),
                    np.concatenate(D), R, t, C)


def perturbed(sc: RayScene, rot=0.03, trans=0.3, pts=0.3, seed=1):
    """Start poses and points: the truth with random errors (view 0 kept)."""
    rng = np.random.default_rng(seed)
    R = sc.R.copy()
    t = sc.t.copy()
    for v in range(1, len(R)):
        R[v] = rodrigues(rng.normal(0, rot, 3)) @ R[v]
        t[v] = t[v] + rng.normal(0, trans, 3)
    return R, t, sc.points + rng.normal(0, pts, sc.points.shape)
