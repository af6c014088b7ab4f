"""What every thesis experiment shares: the noise level, the report section and its
markdown rendering, small geometry helpers and dense (per-pixel) observations of planar
grids with their truth in the grid-0 frame (the model frame of a generic calibration).

"% scene" everywhere is percent of the largest distance between the grid points of the
scene (:func:`scene_size`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import pdist
from scipy.spatial.transform import Rotation

from core.calib import build_pixel_table, fit_rays
from core.matches import ImageMatches, MatchSet
from core.sim import observe_dense, rotation_about


PITCH = 1.0                   # nominal grid pitch (target units) for the noise levels


SIGMA = 0.01 * PITCH          # default noise: 1 % of the pitch (algorithms.md §12: 0.1–1 %)


@dataclass
class Section:
    """One experiment's output: title, setup line, markdown tables, notes, exactness checks.

    tables: list of (caption, headers, rows); exact: list of (label, value) for the
    noise-free check table (value should be ~1e-9).
    """

    key: str
    title: str
    setup: str
    tables: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    exact: list = field(default_factory=list)
    seconds: float = 0.0


def fmt(x, digits=3) -> str:
    """Compact number formatting for the tables (str passes through)."""
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if x is None or not np.isfinite(x):
        return "—"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.1e}"
    return f"{x:.{digits}g}"


def render(sec: Section) -> str:
    out = [f"## {sec.key}. {sec.title}", "", f"*Setup:* {sec.setup}", ""]
    for caption, headers, rows in sec.tables:
        if caption:
            out += [caption, ""]
        out.append("| " + " | ".join(headers) + " |")
        out.append("|" + "---|" * len(headers))
        for r in rows:
            out.append("| " + " | ".join(fmt(v) for v in r) + " |")
        out.append("")
    out += [f"- {n}" for n in sec.notes]
    if sec.notes:
        out.append("")
    out.append(f"({sec.seconds:.1f} s)")
    out.append("")
    return "\n".join(out)


def rot_angle(Ra, Rb) -> float:
    """Angle (rad) of the relative rotation Ra Rbᵀ."""
    return float(np.linalg.norm(Rotation.from_matrix(Ra @ Rb.T).as_rotvec()))


def angle_rad(a, b) -> np.ndarray:
    """(N,) angles (rad) between direction rows a, b (atan2 form, accurate near 0)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def scene_size(X: np.ndarray) -> float:
    """Largest distance between any two of the points X (N, 3)."""
    X = X[np.isfinite(X).all(axis=1)]
    try:
        X = X[ConvexHull(X).vertices]
    except (QhullError, ValueError):
        if len(X) > 3000:
            X = X[np.linspace(0, len(X) - 1, 3000).astype(int)]
    return float(pdist(X).max())


def posed(table, R, t, grids=None) -> np.ndarray:
    """All points of the grids of a PixelTable mapped by poses R (K,3,3), t (K,3)."""
    grids = range(len(R)) if grids is None else grids
    return np.vstack([table.Q[k][table.seen[k]] @ R[k].T + t[k] for k in grids])


def poses_along(m, ref, depths, tilt_deg, rng, jitter=1.0):
    """Grid poses centred at ref + depth·m, the printed side facing back along m, tilted."""
    m = m / np.linalg.norm(m)
    R, t = [], []
    for dep in depths:
        perp = np.cross(m, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        n = -(rotation_about(perp, np.radians(rng.uniform(*tilt_deg))) @ m)
        x = np.cross(rng.normal(size=3), n)
        x /= np.linalg.norm(x)
        R.append(np.column_stack([x, np.cross(n, x), n]))
        t.append(ref + dep * m + jitter * rng.uniform(-1, 1, 3))
    return np.array(R), np.array(t)


def lattice(size, n_u, n_v, margin=4.0) -> np.ndarray:
    w, h = size
    u, v = np.meshgrid(np.linspace(margin, w - 1 - margin, n_u),
                       np.linspace(margin, h - 1 - margin, n_v))
    return np.column_stack([u.ravel(), v.ravel()])


@dataclass
class Dense:
    """Per-pixel matches of planar grids and their truth in the grid-0 frame."""

    table: object
    R: np.ndarray             # (K,3,3) true poses, grid-0 frame
    t: np.ndarray
    o: np.ndarray             # (P,3) true rays of table.pixels, grid-0 frame
    d: np.ndarray
    cam: object
    R_cam: np.ndarray         # true poses, camera frame
    t_cam: np.ndarray
    scene: float              # % scene denominator (largest grid-point distance)

    def centre_in_grid0(self, c):
        return self.R_cam[0].T @ (np.asarray(c, float) - self.t_cam[0])


def dense(cam, R, t, pixels, half, noise=0.0, seed=0) -> Dense:
    """Dense (per-pixel) observations of square grids of half-size ``half`` (scalar or
    per grid) at poses R, t (camera frame) and the grid-0-frame truth."""
    halves = np.broadcast_to(np.asarray(half, float), (len(R),))
    grids = []
    for k in range(len(R)):
        h = float(halves[k])
        sc = observe_dense(cam, pixels, R[k:k + 1], t[k:k + 1], noise=noise, seed=seed + 7 * k,
                           extent=(-h, -h, h, h))
        im = sc.matches["grid00"]
        grids.append((f"grid{k:02d}", im.pixels, im.points))
    table = build_pixel_table(grids, mode="exact")
    R0, t0 = R[0], t[0]
    Rg = np.array([R0.T @ Rk for Rk in R])
    tg = np.array([R0.T @ (tk - t0) for tk in t])
    o, d = cam.unproject(table.pixels)
    size = scene_size(posed(table, Rg, tg))
    return Dense(table, Rg, tg, (o - t0) @ R0, d @ R0, cam, R, t, size)


def dense_matchset(cam, R, t, pixels, half, noise=0.0, seed=0) -> MatchSet:
    """The same observations as :func:`dense`, as a MatchSet for the complete calibration."""
    ms = MatchSet(image_size=tuple(cam.image_size))
    sc = observe_dense(cam, pixels, R, t, noise=noise, seed=seed, extent=(-half, -half, half, half))
    for iid in sc.image_ids():
        im = sc.matches[iid]
        if len(im):
            ms.add_image(ImageMatches.new(iid, im.pixels, im.point_ids, im.points))
    return ms


def linear_errors(res, D: Dense, ps, kind):
    """(max rotation error rad, max translation error % scene, ray angle RMS rad, rays) of a
    LinearResult on grids 0..2 against the truth, over the common pixels ps."""
    rot = max(rot_angle(res.R[k], D.R[k]) for k in range(1, len(res.R)))
    tr = max(np.linalg.norm(res.t[k] - D.t[k]) for k in range(1, len(res.t))) / D.scene * 100
    axis = None if res.axis_point is None else (res.axis_point, res.axis_dir)
    o, d, _ = fit_rays(D.table, res.R, res.t, kind, center=res.center, axis=axis,
                       grids=list(range(len(res.R))))
    a = angle_rad(d[ps], D.d[ps])
    return rot, tr, float(np.sqrt(np.mean(a ** 2))), o, d
