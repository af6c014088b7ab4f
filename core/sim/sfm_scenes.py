"""Structure-from-motion scenes with ground truth: calibrated cameras of any type at known
poses viewing a house-like point set or a random cloud (spec §7, experiment E8).

    from core.sim.sfm_scenes import sfm_scene
    sc = sfm_scene(("stereo", "fisheye"), scene="house", noise_px=0.3, seed=0)
    o1, d1 = sc.rays(0)                   # (N, 3) rays of view 0's (noisy) pixels, NaN if unseen
    o2, d2 = sc.true_rays(1)              # exact rays through the true points
    sc.R[1], sc.t[1]                      # view 1 in view 0's frame: X0 = R X1 + t

Frames: the world is view 0's model frame (R[0] = I, t[0] = 0); a view's pose maps its
model frame into the world, X_world = R[v] X_v + t[v]. Lengths in scene units (the house
is 8 × 5 × 6). Camera names: any of :data:`core.sim.CAMERA_TYPES`, plus the aliases of
:data:`ALIASES` ("noncentral": an off-axis hyperbolic mirror, far enough off the focus to be
generic; "axial": a spherical mirror; "catadioptric": a parabolic mirror). "stereo" and "rig"
are one camera each (two / three pinholes imaging into tiles of one image); each point is
imaged by one of the sub-cameras that see it, at random (or, with
``rig_matches="within"``, always in the same sub-camera).

Each view looks at the scene centre along its mean ray direction, from about 18 units, the
views spread over ``spread_deg`` around the vertical axis. Visibility is the camera's field of
view only (no occlusion). Pixels get Gaussian noise σ = ``noise_px`` (both coordinates).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.errors import RaycalError
from core.geometry import rotation_about, unit

from .cameras import CAMERA_TYPES, make_camera
from .simcamera import look_at

ALIASES = {"noncentral": ("hyperbolic-offaxis", {"offset": (0.45, 0.3, 0.15)}),
           "axial": ("spherical", {}), "catadioptric": ("parabolic", {})}
SCENES = ("house", "cloud")
HOUSE = (8.0, 5.0, 6.0)                 # width (x), height (-y: up), depth (z)


@dataclass(frozen=True)
class SfmScene:
    """Views of one scene with ground truth.

    models: V camera models; kinds: their kinds; R (V, 3, 3), t (V, 3): view poses in the
    world (= view 0) frame; points (N, 3) world; pixels (V, N, 2) px (noisy), NaN where
    unseen; true_pixels (V, N, 2) noise-free; planes (N,) int plane label or -1;
    perpendicular: pairs of plane labels meeting at right angles; corners: indices of the 8
    house corners (empty for a cloud); noise_px: σ of the pixel noise.
    """

    models: tuple
    kinds: tuple
    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    pixels: np.ndarray
    true_pixels: np.ndarray
    planes: np.ndarray
    perpendicular: tuple
    corners: np.ndarray
    noise_px: float

    @property
    def seen(self) -> np.ndarray:
        """(V, N) bool: view v sees point n."""
        return np.isfinite(self.pixels).all(axis=2)

    def rays(self, view: int) -> tuple[np.ndarray, np.ndarray]:
        """(origins (N, 3), unit directions (N, 3)) of the view's noisy pixels, its model frame."""
        return self.models[view].unproject(self.pixels[view])

    def true_rays(self, view: int) -> tuple[np.ndarray, np.ndarray]:
        """Exact rays (N, 3), (N, 3) of the noise-free pixels (through the true points)."""
        return self.models[view].unproject(self.true_pixels[view])

    def points_in(self, view: int) -> np.ndarray:
        """(N, 3) true points in the view's model frame."""
        return (self.points - self.t[view]) @ self.R[view]

    @property
    def scene_size(self) -> float:
        """Largest distance between two scene points (scene units)."""
        P = self.points
        return float(np.sqrt(((P[:, None] - P[None]) ** 2).sum(-1)).max())


def house_points(per_wall: int = 12, seed: int = 0):
    """House-like point set (scene frame, centred, y down): the 8 box corners, then points on
    the 4 walls and the roof (labels 0–3 walls, 4 roof). Returns (points (N, 3), planes (N,),
    perpendicular pairs, corner indices (8,))."""
    rng = np.random.default_rng(seed)
    w, h, d = (s / 2 for s in HOUSE)
    corners = np.array([[x, y, z] for x in (-w, w) for y in (-h, h) for z in (-d, d)])
    u = rng.uniform(0.1, 0.9, (5, per_wall))
    v = rng.uniform(0.1, 0.9, (5, per_wall))
    walls = [np.column_stack([-w + 2 * w * u[0], -h + 2 * h * v[0], np.full(per_wall, -d)]),
             np.column_stack([np.full(per_wall, w), -h + 2 * h * v[1], -d + 2 * d * u[1]]),
             np.column_stack([-w + 2 * w * u[2], -h + 2 * h * v[2], np.full(per_wall, d)]),
             np.column_stack([np.full(per_wall, -w), -h + 2 * h * v[3], -d + 2 * d * u[3]]),
             np.column_stack([-w + 2 * w * u[4], np.full(per_wall, -h), -d + 2 * d * v[4]])]
    pts = np.vstack([corners] + walls)
    planes = np.concatenate([np.full(8, -1)] + [np.full(per_wall, k) for k in range(5)])
    perp = ((0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (1, 4), (2, 4), (3, 4))
    return pts, planes, perp, np.arange(8)


def _camera(name: str, seed: int):
    if name in ALIASES:
        base, opts = ALIASES[name]
        return make_camera(base, seed=seed, **opts)
    if name not in CAMERA_TYPES:
        raise RaycalError(f"unknown SfM camera {name!r}; known: "
                          f"{', '.join(CAMERA_TYPES + tuple(ALIASES))}")
    return make_camera(name, seed=seed)


def _viewing(model) -> tuple[np.ndarray, np.ndarray]:
    """(mean ray origin (3,), mean unit ray direction (3,)) of the pixels within 0.3 × the
    smaller image side of the image centre, model frame."""
    w, h = model.image_size
    r = 0.3 * min(w, h)
    uu, vv = np.meshgrid(np.linspace(-r, r, 15), np.linspace(-r, r, 15))
    keep = uu ** 2 + vv ** 2 <= r * r
    px = np.column_stack([uu[keep] + (w - 1) / 2, vv[keep] + (h - 1) / 2])
    o, d = model.unproject(px)
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1)
    return o[ok].mean(0), unit(d[ok].mean(0))


def _project(model, X: np.ndarray, rng, within) -> np.ndarray:
    """(N, 2) pixels of points X (N, 3) (model frame), NaN where not imaged or where the
    pixel's ray misses the point (a failed projection search). A multi-pinhole camera
    images point n in sub-camera ``within[n]`` (mod their number; unseen if it does not
    see it), or with ``within=None`` in one of those that see it, at random."""
    if hasattr(model, "project_all"):                  # a rig: one of its sub-cameras
        allp = model.project_all(X)
        seen = np.isfinite(allp).all(2)
        if within is None:
            pick = np.argmax(seen * rng.uniform(0.5, 1.0, seen.shape), axis=1)
        else:
            pick = within % allp.shape[1]
        px = allp[np.arange(len(X)), pick]
    else:
        px = model.project(X)
    px[~model.in_image(px)] = np.nan
    o, d = model.unproject(px)
    w = X - o
    miss = np.linalg.norm(w - (w * d).sum(1, keepdims=True) * d, axis=1)
    px[~(miss <= 1e-6 * (1 + np.linalg.norm(X, axis=1))) | ((w * d).sum(1) <= 0)] = np.nan
    return px


def _pose(model, k: int, n: int, spread_deg: float, dist: float, rng):
    """Scene-frame pose (R, t) of view k of n: on a circle about the vertical axis through
    the scene centre, looking at it along the model's mean ray direction."""
    ang = math.radians(spread_deg) * (k / max(n - 1, 1) - 0.5) + rng.uniform(-0.03, 0.03)
    C = np.array([dist * math.sin(ang), -1.0 + rng.uniform(-0.5, 0.5), -dist * math.cos(ang)])
    o_mean, m = _viewing(model)
    target = rng.uniform(-0.5, 0.5, 3)
    R_look = look_at(C, target) @ rotation_about((0, 0, 1), rng.uniform(-0.1, 0.1))
    R = R_look @ look_at(np.zeros(3), m).T
    return R, C - R @ o_mean


def sfm_scene(cameras=("pinhole", "fisheye"), scene: str = "house", n_points: int = 60,
              noise_px: float = 0.0, seed: int = 0, spread_deg: float = 40.0,
              distance: float = 18.0, rig_matches: str = "any") -> SfmScene:
    """Simulated SfM views with ground truth (module docstring).

    cameras: one camera name per view (≥ 2; views of the same name are one camera moved);
    scene: "house" (8 corners + ``n_points`` spread over 4 walls and the roof) or "cloud"
    (``n_points`` uniform in the house's box);
    noise_px: pixel noise σ (px); spread_deg: the views' angular spread about the scene;
    distance: views' distance from the scene centre (scene units); rig_matches: "any"
    (a stereo / rig view images each point in a random sub-camera that sees it) or
    "within" (point n always in the same sub-camera index, the spec's "correspondences
    within each sub-camera").
    """
    if len(cameras) < 2:
        raise RaycalError("an SfM scene needs at least 2 views")
    if rig_matches not in ("any", "within"):
        raise RaycalError(f"rig_matches must be 'any' or 'within', got {rig_matches!r}")
    if scene not in SCENES:
        raise RaycalError(f"unknown SfM scene {scene!r}; known: {', '.join(SCENES)}")
    if not (n_points >= 5 and noise_px >= 0 and math.isfinite(noise_px)):
        raise RaycalError("sfm_scene: n_points must be ≥ 5 and noise_px finite and ≥ 0")
    rng = np.random.default_rng(seed)
    if scene == "house":
        P, planes, perp, corners = house_points(max(n_points // 5, 1), seed)
    else:
        P = rng.uniform(-0.5, 0.5, (n_points, 3)) * HOUSE
        planes, perp, corners = np.full(n_points, -1), (), np.zeros(0, int)
    first = {c: v for v, c in reversed(list(enumerate(cameras)))}
    models = tuple(_camera(c, seed + first[c]) for c in cameras)   # a repeated name: one camera
    poses = [_pose(m, k, len(models), spread_deg, distance, rng) for k, m in enumerate(models)]
    R0, t0 = poses[0]
    R = np.stack([R0.T @ Rv for Rv, _ in poses])              # into view 0's frame
    t = np.stack([R0.T @ (tv - t0) for _, tv in poses])
    Pw = (P - t0) @ R0
    within = rng.integers(0, 6, len(P)) if rig_matches == "within" else None
    true_px = np.stack([_project(m, (Pw - t[v]) @ R[v], rng, within)
                        for v, m in enumerate(models)])
    noisy = true_px + noise_px * rng.standard_normal(true_px.shape)
    for v, m in enumerate(models):
        noisy[v][~m.in_image(noisy[v])] = np.nan
    true_px[~np.isfinite(noisy).all(2)] = np.nan
    return SfmScene(models, tuple(m.kind for m in models), R, t, Pw, noisy, true_px,
                    planes, tuple(perp), corners, float(noise_px))
