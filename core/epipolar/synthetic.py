"""Synthetic scenes for mixed camera pairs: ground-truth cameras and correspondences.

Used by the tests and ``benchmarks/mixed_epipolar.py``; the default geometry is the
one of docs/epipolar.md §6 (indicative baselines): para r = 230 px, centre (512, 384) in a
1024×768 image; perspective 640×480, f = 800, about 2 m from the para camera; scene depth 1–5 m.

Synopsis::

    cams = demo_cameras()                                # dict kind -> camera
    X, (px1, px2) = sample_scene([cams["para"], cams["persp"]], 200, rng)
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .cameras import Affine, Division, Para, Perspective, Unified

#: Every pair type of the catalogue (docs/epipolar.md §2.2) that has a bilinear form, as kinds.
PAIR_TYPES = (
    ("persp", "persp"), ("affine", "affine"), ("persp", "affine"), ("persp", "para"),
    ("affine", "para"), ("para", "para"), ("persp", "para6"), ("persp", "division"),
    ("persp", "division6"), ("para6", "para6"), ("para6", "division6"), ("para", "division"),
    ("division", "division"), ("division6", "division6"), ("persp", "hyper"),
    ("hyper", "persp"), ("para", "persp"),
)


def rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    """World-to-camera rotation from Euler angles (rad), ``Rz @ Ry @ Rx``."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def look_at(center, target, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """World-to-camera rotation of a camera at ``center`` whose z axis points at ``target``."""
    z = np.asarray(target, float) - center
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


#: World-to-camera rotation of a catadioptric camera whose mirror axis points up (world
#: −y, y being down): the scene around (0, 0, 3) lies near its horizon (image radius ≈ r).
MIRROR_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def demo_cameras() -> dict:
    """One camera of every kind, placed so that they all see the scene around (0, 0, 3).

    Every camera looks at the scene from about 2 m from the origin (world frame = the
    para camera of kind "para"); para cameras have their mirror axis up, so the scene is
    imaged near their horizon circle, as in a typical catadioptric setup; keys are the
    catalogue kinds.
    """
    target = np.array([0.0, 0.0, 3.0])
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    c_p = np.array([1.6, -0.4, 0.9])
    cams = {
        "persp": Perspective(R=look_at(c_p, target), center=c_p, K=K, image_size=(640, 480)),
        "para": Para(r=230.0, x0=512.0, y0=384.0, R=rotation(0.1, -0.05, 0.2) @ MIRROR_UP,
                     center=np.zeros(3), image_size=(1024, 768)),
        "para6": Para(r=240.0, x0=500.0, y0=390.0, skew=3.0, aspect=1.08,
                      R=rotation(-0.15, 0.2, -0.1) @ MIRROR_UP,
                      center=np.array([-1.2, 0.5, 0.3]), image_size=(1024, 768)),
        "division": Division(K=np.array([[450.0, 0, 0], [0, 450.0, 0], [0, 0, 1]]),
                             xi_d=-2.7e-7 * 4, cx=640.0, cy=426.0, R=look_at(
                                 np.array([-1.5, -0.6, 0.8]), target),
                             center=np.array([-1.5, -0.6, 0.8]), image_size=(1280, 853)),
        "affine": _affine_looking_at(target),
        "hyper": Unified(xi=0.6, Hc=np.array([[350.0, 0.0, 510], [0, 355.0, 380], [0, 0, 1]]),
                         R=rotation(0.05, 0.1, -0.3), center=np.array([0.9, 1.1, -0.2]),
                         image_size=(1024, 768)),
    }
    cams["division6"] = cams["division"]
    return cams


def pair_cameras(kind1: str, kind2: str, cams: dict | None = None) -> tuple:
    """Two cameras for a pair of kinds; a same-kind partner is the demo camera moved."""
    cams = demo_cameras() if cams is None else cams
    c1, c2 = cams[kind1], cams[kind2]
    if c1.kind == c2.kind:
        if c2.kind == "affine":  # turn about the scene centre (0, 0, 3)
            R2 = rotation(0.25, -0.15, 0.07) @ c2.R
            ta = c2.ta + c2.Ka @ (c2.R[:2] - R2[:2]) @ np.array([0.0, 0.0, 3.0])
            c2 = replace(c2, R=R2, ta=ta)
        else:
            c2 = replace(c2, center=c2.center + np.array([0.4, -0.3, 0.2]),
                         R=rotation(0.05, -0.1, 0.07) @ c2.R)
    return c1, c2


def _affine_looking_at(target: np.ndarray) -> Affine:
    R = look_at(np.array([0.5, 1.0, 0.0]), target)
    Ka = np.array([[300.0, 1.5], [0.0, 310.0]])
    ta = np.array([320.0, 240.0]) - Ka @ R[:2] @ target
    return Affine(R=R, Ka=Ka, ta=ta, da=1.0, image_size=(640, 480))


def sample_scene(cams, n: int, rng: np.random.Generator, depth=(1.0, 5.0), ref: int | None = None,
                 max_batches: int = 200):
    """n world points (n,3) seen by every camera, and their pixels in each (list of (n,2)).

    Points are drawn on rays of uniformly random pixels of a reference camera (the first
    perspective or affine one, else the first) at random depths in ``depth`` (metres from
    its centre; for an affine camera, along r3 from the plane through the world origin).
    """
    if ref is None:
        ref = next((i for i, c in enumerate(cams) if c.kind in ("persp", "affine")), 0)
    rc = cams[ref]
    w, h = rc.image_size if rc.image_size is not None else (1000, 1000)
    X_all = []
    for _ in range(max_batches):
        px = rng.uniform([-0.5, -0.5], [w - 0.5, h - 0.5], size=(4 * n, 2))
        o, d = rc.rays(px)
        lam = rng.uniform(depth[0], depth[1], len(px))
        X = o + lam[:, None] * d  # affine: o lies on the plane through 0 normal to r3
        ok = np.ones(len(X), bool)
        for c in cams:
            ok &= c.in_image(c.project(X))
        X_all.append(X[ok])
        if sum(len(x) for x in X_all) >= n:
            break
    X = np.vstack(X_all)[:n]
    if len(X) < n:
        raise RuntimeError(f"only {len(X)} of {n} points are seen by every camera")
    return X, [c.project(X) for c in cams]


def add_noise(pixels: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Pixels (N,2) plus isotropic Gaussian noise of standard deviation ``sigma`` px."""
    return pixels + rng.normal(0.0, sigma, np.shape(pixels))


def add_outliers(px1: np.ndarray, px2: np.ndarray, fraction: float, rng: np.random.Generator,
                 sizes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replace a fraction of image-2 points by uniform pixels of an image of size sizes[1].

    Returns (px1, px2', outlier mask (N,) bool).
    """
    n = len(px1)
    k = int(round(fraction * n))
    idx = rng.choice(n, k, replace=False)
    out = np.zeros(n, bool)
    out[idx] = True
    w, h = sizes[1]
    q = px2.copy()
    q[idx] = rng.uniform([0, 0], [w - 1, h - 1], size=(k, 2))
    return px1.copy(), q, out
