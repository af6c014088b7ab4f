"""Simulated observations of targets: sparse target points or dense per-pixel matches.

    scene = observe_sparse(cam, ids, points, R, t, noise_px=0.3, outlier_fraction=0.05, seed=0)
    scene.matches["grid00"].pixels          # noisy (u, v) of the visible target points
    o, d = scene.true_rays("grid00")        # exact rays of those observations
    dense = observe_dense(cam, pixels, R, t, extent=(0, 0, 8, 5), noise=0.01, seed=0)

Sparse mode: every target point whose image lies in the image — for a planar target,
seen from its printed side (+z) — is observed (a multi-camera rig observes a point
once per camera that sees it, with the same point id). Gaussian noise of σ =
``noise_px`` px on each coordinate; then a fraction of the observations become
outliers, moved by a distance uniform in ``outlier_px`` px in a uniform direction.

Dense mode (as coded structured-light patterns give): for a fixed set of pixels,
each planar grid k contributes the point its plane shows at each pixel — the ray
meets the plane ``X = R_k (x, y, 0) + t_k`` from its printed side inside
``extent`` — in target coordinates, with Gaussian noise of σ = ``noise`` target units
on x and y (docs/algorithms.md §12). Point ids are the indices of the pixels, so one id names the
same pixel in every grid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.jobs import Reporter
from core.matches import ImageMatches, MatchSet
from core.models.base import CameraModel, as_points


@dataclass(frozen=True, eq=False)
class SimScene:
    """Simulated observations with their ground truth.

    camera: the true camera; R (K, 3, 3), t (K, 3): true target poses (target → model
    frame); matches: the observations, images ``grid00``, ``grid01``, … (one per pose,
    possibly empty); per image id: ``outlier`` (N,) bool, ``true_pixels`` (N, 2) (before
    noise), ``true_points`` (N, 3) target coordinates (before noise), ``true_origins`` and
    ``true_directions`` (N, 3) the exact rays of the observations; dense: per-pixel
    mode; noise: σ (px, or target units when dense); seed: the random seed.
    """

    camera: CameraModel
    R: np.ndarray
    t: np.ndarray
    matches: MatchSet
    outlier: dict
    true_pixels: dict
    true_points: dict
    true_origins: dict
    true_directions: dict
    dense: bool = False
    noise: float = 0.0
    seed: int | None = None

    def image_ids(self) -> list[str]:
        return self.matches.ids()

    def true_rays(self, image_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(origins (N, 3), directions (N, 3)) of the observations of ``image_id``."""
        return self.true_origins[image_id], self.true_directions[image_id]

    def pose(self, image_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), t (3,)) of the target in ``image_id``."""
        k = self.matches.ids().index(image_id)
        return self.R[k], self.t[k]


def image_id(k: int) -> str:
    return f"grid{k:02d}"


def _check_poses(R, t) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(R, float).reshape(-1, 3, 3)
    t = np.asarray(t, float).reshape(-1, 3)
    if len(R) != len(t):
        raise ValueError(f"{len(R)} rotations but {len(t)} translations")
    return R, t


def _images_of(camera: CameraModel, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All images of points X (N, 3): (point index (M,), pixel (M, 2)), finite ones only."""
    if hasattr(camera, "project_all"):
        allp = camera.project_all(X)                       # (N, J, 2)
        N, J, _ = allp.shape
        idx = np.repeat(np.arange(N), J)
        px = allp.reshape(-1, 2)
    else:
        idx, px = np.arange(len(X)), camera.project(X)
    ok = camera.in_image(px)
    return idx[ok], px[ok]


def observe_sparse(camera: CameraModel, target_ids, target_points, R, t, noise_px: float = 0.0,
                   outlier_fraction: float = 0.0, outlier_px=(5.0, 50.0), seed=None,
                   target: str = "", progress=None, cancel=None) -> SimScene:
    """Target points seen by ``camera`` at poses (R (K, 3, 3), t (K, 3)).

    target_ids: (N,) ints; target_points: (N, 3) target coordinates; noise_px: σ px;
    outlier_fraction: fraction in [0, 1) of each image's observations made outliers;
    outlier_px: (min, max) outlier displacement px; target: spec string for the MatchSet.
    """
    ids = np.asarray(target_ids, np.int64).reshape(-1)
    P = as_points(target_points, 3, "target_points")
    if len(ids) != len(P):
        raise ValueError("target_ids and target_points differ in length")
    if not (np.isfinite(noise_px) and noise_px >= 0):
        raise ValueError(f"noise must be >= 0, got {noise_px}")
    if not 0.0 <= outlier_fraction < 1.0:
        raise ValueError(f"outlier fraction must be in [0, 1), got {outlier_fraction}")
    lo, hi = (float(x) for x in outlier_px)
    if not 0 <= lo <= hi:
        raise ValueError(f"outlier displacement range must be 0 <= min <= max, got {outlier_px}")
    R, t = _check_poses(R, t)
    rng = np.random.default_rng(seed)
    planar = bool(np.all(P[:, 2] == 0.0))
    ms = MatchSet(target=target, image_size=tuple(camera.image_size))
    outl, tpx, tpt, tor, tdi = {}, {}, {}, {}, {}
    rep = Reporter(progress, cancel, total=len(R))
    for k in range(len(R)):
        rep.check()
        X = P @ R[k].T + t[k]
        idx, px = _images_of(camera, X)
        o, d = camera.unproject(px)
        keep = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
        if planar:
            keep &= (o - X[idx]) @ R[k][:, 2] > 0
        idx, px, o, d = idx[keep], px[keep], o[keep], d[keep]
        noisy = px + rng.normal(0.0, noise_px, px.shape) if noise_px > 0 else px.copy()
        is_out = np.zeros(len(px), bool)
        n_out = int(round(outlier_fraction * len(px)))
        if n_out:
            sel = rng.choice(len(px), n_out, replace=False)
            ang = rng.uniform(0, 2 * np.pi, n_out)
            mag = rng.uniform(lo, hi, n_out)
            noisy[sel] += mag[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
            is_out[sel] = True
        name = image_id(k)
        ms.add_image(ImageMatches.new(name, noisy, ids[idx], P[idx]))
        outl[name], tpx[name], tpt[name], tor[name], tdi[name] = is_out, px, P[idx], o, d
        rep.step(name)
    return SimScene(camera, R, t, ms, outl, tpx, tpt, tor, tdi, dense=False,
                    noise=float(noise_px), seed=seed)


def observe_dense(camera: CameraModel, pixels, R, t, noise: float = 0.0, seed=None,
                  extent=None, target: str = "", progress=None, cancel=None) -> SimScene:
    """Per-pixel observations of planar grids at poses (R (K, 3, 3), t (K, 3)).

    pixels: (P, 2) the fixed pixel set (pixels without a ray are never observed);
    noise: σ in target units on the target coordinates x, y; extent: (xmin, ymin,
    xmax, ymax) of each grid in target coordinates (None: the whole plane).
    Observation ids are pixel indices; points are (x, y, 0).
    """
    px_all = as_points(pixels, 2, "pixels")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be >= 0, got {noise}")
    if extent is not None:
        x0, y0, x1, y1 = (float(v) for v in extent)
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"extent must be (xmin, ymin, xmax, ymax), got {extent}")
    R, t = _check_poses(R, t)
    rng = np.random.default_rng(seed)
    o_all, d_all = camera.unproject(px_all)
    has_ray = np.isfinite(o_all).all(axis=1) & np.isfinite(d_all).all(axis=1)
    ms = MatchSet(target=target, image_size=tuple(camera.image_size))
    outl, tpx, tpt, tor, tdi = {}, {}, {}, {}, {}
    rep = Reporter(progress, cancel, total=len(R))
    for k in range(len(R)):
        rep.check()
        n = R[k][:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            den = d_all @ n
            lam = ((t[k] - o_all) @ n) / den
        hit = has_ray & (den < 0) & (lam > 0)
        idx = np.flatnonzero(hit)
        Xw = o_all[idx] + lam[idx, None] * d_all[idx]
        q = (Xw - t[k]) @ R[k]                              # target coordinates
        q[:, 2] = 0.0
        if extent is not None:
            inside = (q[:, 0] >= x0) & (q[:, 0] <= x1) & (q[:, 1] >= y0) & (q[:, 1] <= y1)
            idx, q = idx[inside], q[inside]
        noisy = q.copy()
        if noise > 0:
            noisy[:, :2] += rng.normal(0.0, noise, (len(q), 2))
        name = image_id(k)
        ms.add_image(ImageMatches.new(name, px_all[idx], idx, noisy))
        outl[name] = np.zeros(len(idx), bool)
        tpx[name], tpt[name], tor[name], tdi[name] = px_all[idx], q, o_all[idx], d_all[idx]
        rep.step(name)
    return SimScene(camera, R, t, ms, outl, tpx, tpt, tor, tdi, dense=True,
                    noise=float(noise), seed=seed)
