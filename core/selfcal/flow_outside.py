"""Step 5 of the metric algorithm beyond the rotation-1 circles (docs/algorithms.md §8):
rays of pixels that no rotation-1 curve reaches, from the axis-2 cones.

* :func:`hop_rays`: every hop pixel of a rotation-2 chain outside the circles lies on the
  chain's cone about axis 2, Θ₂ per hop from the chain's crossings with the circles (whose
  rays are known): its ray is theirs turned about axis 2;
* :func:`cone_line_rays`: where a rotation-2 chain crosses a translational curve outside
  the circles, the ray is the intersection of the curve's line at infinity (the plane
  fitted to its known rays) with the chain's cone; of the two, the one nearer the turned
  ray.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry import rotation_about, unit
from .flow_crossings import CurveSpline, crossings
from .flow_curves import MotionFlow
from .flow_plane import Circles, on_circles, rays


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    return np.arctan2(np.cross(a, b) @ axis, np.einsum("ij,ij->i", a, b) - (a @ axis) * (b @ axis))


def _rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    return np.stack([rotation_about(axis, a) for a in np.atleast_1d(angles)])


def axis2_chains(circ: Circles, rot2: MotionFlow, a2: np.ndarray, h: float,
                 theta2: float | None) -> tuple[list, float | None]:
    """(rotation-2 hop chains crossing the circles as (spline, pixels (n, 2), crossing
    parameters (c,), their rays (c, 3)), signed Θ₂ per hop: ``theta2`` with the sign of
    the crossings' turns, or their median turn per hop; None without two crossings)."""
    chains, steps = [], []
    for c in rot2.curves:
        if not c.hops or len(c.pixels) < 3:
            continue
        sp = CurveSpline.of(c)
        k, pts = on_circles(circ, sp)
        if len(k) == 0:
            continue
        o = np.argsort(k)
        k, r = k[o], rays(pts[o], h)
        if len(k) >= 2:
            steps.append(_signed_angle(r[:-1], r[1:], a2) / np.diff(k))
        chains.append((sp, np.asarray(c.pixels, float), k, r))
    if not steps:
        return chains, None
    est = float(np.median(np.concatenate(steps)))
    return chains, (math.copysign(theta2, est) if theta2 is not None else est)


def _turned(chain, ks: np.ndarray, a2: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(mean turned ray (m, 3) at chain parameters ks, angles (c·m,) of each crossing's
    turned ray to it)."""
    _, _, k, r = chain
    turned = np.stack([np.einsum("mij,j->mi", _rotations(a2, step * (ks - kc)), rc)
                       for kc, rc in zip(k, r)])                                # (c, m, 3)
    mean = unit(turned.mean(axis=0))
    return mean, np.arccos(np.clip(np.einsum("cmi,mi->cm", turned, mean), -1, 1)).ravel()


def hop_rays(chains: list, a2: np.ndarray, step: float, hull) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixels (m, 2), rays (m, 3), spreads (rad) of the turned rays) of the chains' hop
    pixels outside ``hull`` (a Delaunay of the rotation-1 pixels)."""
    px, d, spread = [np.zeros((0, 2))], [np.zeros((0, 3))], [np.zeros(0)]
    for ch in chains:
        out = hull.find_simplex(ch[1]) < 0
        if out.any():
            mean, s = _turned(ch, np.flatnonzero(out).astype(float), a2, step)
            px.append(ch[1][out])
            d.append(mean)
            spread.append(s)
    return np.vstack(px), np.vstack(d), np.concatenate(spread)


def _plane_cone(n: np.ndarray, a2: np.ndarray, gamma: float) -> np.ndarray:
    """(≤ 2, 3) unit directions in the plane of normal n at angle gamma from a2."""
    p = unit(np.cross(n, a2) if np.linalg.norm(np.cross(n, a2)) > 1e-12 else np.cross(n, (1.0, 0, 0)))
    q = np.cross(n, p)
    A, B = p @ a2, q @ a2
    R = math.hypot(A, B)
    if R < math.cos(gamma) or R == 0:
        return np.zeros((0, 3))
    base, off = math.atan2(B, A), math.acos(min(math.cos(gamma) / R, 1.0))
    psi = np.array([base + off, base - off])
    return np.cos(psi)[:, None] * p + np.sin(psi)[:, None] * q


def cone_line_rays(chains: list, circ: Circles, lines: list, a2: np.ndarray, h: float,
                   step: float, hull, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """(pixels (m, 2), rays (m, 3)) where rotation-2 chains cross translational curves
    outside ``hull``: the curve's plane (fitted to ≥ 2 known rays on it) meets the chain's
    cone (half-angle: the mean angle of its crossings' rays to a2); kept where within
    ``tol`` rad of the chain's turned ray (a plane nearly tangent to the cone, or fitted
    to close rays, gives no reliable intersection)."""
    planes = []
    for sp in lines:
        _, pts = on_circles(circ, sp)
        if len(pts) >= 2:
            s, vt = np.linalg.svd(rays(pts, h))[1:]
            if s[1] > 1e-6 * s[0]:
                planes.append((sp, vt[-1]))
    px, d = [np.zeros((0, 2))], [np.zeros((0, 3))]
    for ch in chains:
        gamma = float(np.mean(np.arccos(np.clip(ch[3] @ a2, -1, 1))))
        for sp, n in planes:
            st = crossings(ch[0], sp)
            for kj, tl in st:
                x = ch[0](kj)
                if hull.find_simplex(x[None])[0] >= 0:
                    continue
                sols = _plane_cone(n, a2, gamma)
                if len(sols):
                    pred = _turned(ch, np.array([kj]), a2, step)[0][0]
                    best = sols[int(np.argmax(sols @ pred))]
                    if np.arccos(min(float(best @ pred), 1.0)) <= tol:
                        px.append(x[None])
                        d.append(best[None])
    return np.vstack(px), np.vstack(d)
