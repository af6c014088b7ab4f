"""Views of an unknown textured plane by radially symmetric cameras, with ground truth
(for the radially symmetric self-calibration of docs/algorithms.md §9).

Synopsis::

    cam, frame = radial_camera("fisheye", (1024, 768), centre_offset=(12, -7))
    views = plane_views(cam, frame, n_views=3, seed=0)              # PlaneViews
    ref, other = circle_matches(views, 1, radii, n_per_circle=40)   # exact circles in view 0
    ref, other = dense_matches(views, 1, step=8)                    # a pixel grid in view 0
    r, d = true_cones(cam, frame, radii)                            # (M,), (M,) thesis frame
    theta = true_angles(cam, frame, radii)                          # (M,) rad from the axis, central
    img = render_plane(views, 0)                                    # (H, W) uint8
    cam, frame, views, pairs = circle_scene("sphere")               # ready-made ViewPairs

Cameras (:data:`RADIAL_TYPES`), all symmetric about their distortion centre:

* ``fisheye``: Kannala–Brandt, fx = fy, 170° field of view, central;
* ``pinhole``: Brown k1 = -0.2, k2 = 0.03 (no tangential terms), fx = fy, central;
* ``sphere``: a spherical mirror (radius 1) seen by a pinhole 3 units away on its axis:
  every reflected ray meets the axis, at a vertex that moves with the image radius
  (non-central in the sense of §9: a different cone vertex per distortion circle);
* ``parabolic``, ``hyperbolic``: central catadioptric cameras (the unified model, ξ = 1
  and ξ = 0.8, no distortion) whose rays reach 125° from the axis at 0.48 h px from the
  centre and beyond it further (146° in a 1024×768 image's corners for ``parabolic``):
  view their plane with ``plane_views(..., aim_deg=110)``, beside the mirror.

Thesis frame of a camera (:class:`ThesisFrame`): ``X_thesis = G (X_model - P0)`` with G
orthogonal (a reflection is allowed: lines are unoriented), z along the symmetry axis,
and image azimuth θ ↔ cone azimuth θ. The plane is the world plane Z = 0; the camera of
view j has the pose ``X_model = R_j X_world + t_j``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..models import FisheyeModel, PinholeModel, UnifiedModel
from ..models.base import CameraModel
from ..selfcal import ViewPair
from .cameras import MirrorCamera, look_at, rotation_about

RADIAL_TYPES = ("fisheye", "pinhole", "sphere", "parabolic", "hyperbolic")
#: ξ of the central catadioptric types (the unified model)
CATADIOPTRIC_XI = {"parabolic": 1.0, "hyperbolic": 0.8}
MOTIONS = ("general", "lateral-translation", "axial-translation")


@dataclass(frozen=True)
class ThesisFrame:
    """``X_thesis = G (X_model - P0)``: G (3, 3) orthogonal, P0 (3,) on the symmetry axis;
    ``centre`` (2,) px is the distortion centre (the image of the axis)."""

    G: np.ndarray
    P0: np.ndarray
    centre: np.ndarray


@dataclass(frozen=True)
class PlaneViews:
    """``n`` views of the world plane Z = 0: R (n, 3, 3), t (n, 3) map world → model frame
    of each view; ``texture_seed`` seeds the plane's texture."""

    camera: CameraModel
    frame: ThesisFrame
    R: np.ndarray
    t: np.ndarray
    texture_seed: int = 0

    def relative(self, other: int, ref: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True (R, t, plane) of §9.1 in thesis frames: ``X_other = R X_ref + t`` and the
        plane ``(A, B, C) · X_ref = 1``."""
        G, P0 = self.frame.G, self.frame.P0
        R21 = self.R[other] @ self.R[ref].T
        R = G @ R21 @ G.T
        t = G @ (R21 @ (P0 - self.t[ref]) + self.t[other] - P0)
        n = self.R[ref][:, 2]
        plane = G @ n / (n @ (self.t[ref] - P0))
        return R, t, plane


def radial_camera(type: str, image_size=(1024, 768), centre_offset=(0.0, 0.0)) -> tuple[CameraModel, ThesisFrame]:
    """A radially symmetric camera of :data:`RADIAL_TYPES` and its thesis frame.

    centre_offset: (2,) px, distortion centre minus the image centre ((w-1)/2, (h-1)/2).
    """
    w, h = image_size
    cx, cy = (w - 1) / 2 + centre_offset[0], (h - 1) / 2 + centre_offset[1]
    flip = np.diag([1.0, 1.0, -1.0])
    if type == "fisheye":
        th = math.radians(85.0)
        f = 0.48 * h / th
        cam = FisheyeModel(fx=f, fy=f, cx=cx, cy=cy, k1=-0.02, theta_max=th, image_size=(w, h))
        return cam, ThesisFrame(flip, np.array([0.0, 0.0, 1.0]), np.array([cx, cy]))
    if type == "pinhole":
        f = 0.5 * w / math.tan(math.radians(40.0))
        cam = PinholeModel(fx=f, fy=f, cx=cx, cy=cy, k1=-0.2, k2=0.03, image_size=(w, h))
        return cam, ThesisFrame(flip, np.array([0.0, 0.0, 1.0]), np.array([cx, cy]))
    if type in CATADIOPTRIC_XI:
        xi, th = CATADIOPTRIC_XI[type], math.radians(125.0)
        f = 0.48 * h * (math.cos(th) + xi) / math.sin(th)
        cam = UnifiedModel(xi=xi, fx=f, fy=f, cx=cx, cy=cy, image_size=(w, h))
        return cam, ThesisFrame(flip, np.array([0.0, 0.0, 1.0]), np.array([cx, cy]))
    if type == "sphere":
        C = np.array([0.0, 0.0, -3.0])
        Rc = look_at(C, np.zeros(3), up=(0.0, -1.0, 0.0))
        f = 0.48 * h / math.tan(math.asin(1 / 3))
        cam = MirrorCamera("sphere", 1.0, 0.0, math.radians(75.0), f, f, cx, cy, C, Rc.ravel(), (w, h))
        G = np.vstack([Rc[:, 0], Rc[:, 1], -Rc[:, 2]])
        return cam, ThesisFrame(G, np.zeros(3), np.array([cx, cy]))
    raise ValueError(f"unknown radial camera type {type!r}; known: {', '.join(RADIAL_TYPES)}")


def _axis_pose(camera: CameraModel, frame: ThesisFrame) -> tuple[np.ndarray, np.ndarray]:
    """A point on the camera's symmetry axis in front of it and the axis direction
    (toward the scene), model frame."""
    o, d = camera.unproject(frame.centre[None])
    return o[0], d[0]


def plane_views(camera: CameraModel, frame: ThesisFrame, n_views: int = 3, seed: int = 0,
                motion: str = "general", distance: float = 6.0, tilt_deg: float = 30.0,
                aim_deg: float = 0.0) -> PlaneViews:
    """Poses of ``n_views`` views of the plane Z = 0.

    motion: ``general`` (each view tilted by up to ``tilt_deg`` about random axes and
    displaced), ``lateral-translation`` (camera axis along the plane normal, translated
    within a plane parallel to it: the fronto-parallel pure translation) or
    ``axial-translation`` (fronto-parallel, translated along the axis only).
    distance: plane distance along the axis, model units; aim_deg: angle between the
    symmetry axis and the direction of the plane (its normal at the first view, before
    the tilts): 0 faces the plane, beyond 90° puts it beside and behind the camera, as a
    catadioptric camera sees a target around its mirror.
    """
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
    rng = np.random.default_rng(seed)
    o, a = _axis_pose(camera, frame)
    side = np.cross(a, [0.0, 1.0, 0.0]) if abs(a[1]) < 0.9 else np.cross(a, [1.0, 0.0, 0.0])
    a = rotation_about(side / np.linalg.norm(side), math.radians(aim_deg)) @ a
    Rs, ts = [], []
    for j in range(n_views):
        if motion == "general":
            axis = rng.normal(size=3)
            axis[2] = 0.3 * axis[2]
            tilt = math.radians(tilt_deg) * (0.5 + 0.5 * rng.uniform()) if j else math.radians(0.6 * tilt_deg)
            Rw = rotation_about(axis, tilt)
            shift = rng.uniform(-0.15, 0.15, 3) * distance
        else:
            Rw = np.eye(3)
            if motion == "lateral-translation":
                shift = np.append(rng.uniform(-0.15, 0.15, 2) * distance, 0.0)
            else:
                shift = np.array([0.0, 0.0, rng.uniform(-0.2, 0.2) * distance])
        # camera axis a looks at the plane: world z (plane normal) ↦ -a ... composed with Rw
        base = look_at(o, o + a, up=(0.0, -1.0, 0.0))         # columns: axis frame in model
        R = base @ Rw
        t = o + distance * a + base @ shift
        Rs.append(R)
        ts.append(t)
    return PlaneViews(camera, frame, np.array(Rs), np.array(ts), texture_seed=seed)


def _transfer(views: PlaneViews, other: int, ref_px: np.ndarray, ref: int = 0) -> np.ndarray:
    """Pixels of view ``other`` seeing the plane points seen at ``ref_px`` in view ``ref``
    (N, 2); NaN where a ray misses the plane (or meets it behind) or leaves the image."""
    cam = views.camera
    o, d = cam.unproject(ref_px)
    R, t = views.R[ref], views.t[ref]
    n = R[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = ((t - o) @ n) / (d @ n)
    X = o + lam[:, None] * d
    Xw = (X - t) @ R
    X1 = Xw @ views.R[other].T + views.t[other]
    px = cam.project(X1)
    o1, d1 = cam.unproject(px)
    with np.errstate(invalid="ignore"):
        bad = ~(lam > 0) | ~(np.einsum("ij,ij->i", X1 - o1, d1) > 0) | ~cam.in_image(px)
    px[bad] = np.nan
    return px


def circle_matches(views: PlaneViews, other: int, radii, n_per_circle: int = 40, seed: int = 0,
                   ref: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Matches on exact distortion circles of view ``ref``: points at radii ``radii`` (px)
    about the distortion centre, at random polar angles, and their partners in ``other``.

    Returns (ref_px (N, 2), other_px (N, 2)), only the pairs seen in both views.
    """
    rng = np.random.default_rng(seed)
    radii = np.asarray(radii, float)
    beta = rng.uniform(-math.pi, math.pi, (len(radii), n_per_circle))
    rr = np.repeat(radii[:, None], n_per_circle, axis=1)
    p = views.frame.centre + np.stack([rr * np.cos(beta), rr * np.sin(beta)], -1).reshape(-1, 2)
    q = _transfer(views, other, p, ref)
    ok = np.isfinite(q).all(axis=1)
    return p[ok], q[ok]


def dense_matches(views: PlaneViews, other: int, step: float = 8.0, ref: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Matches on a pixel grid of pitch ``step`` px in view ``ref``: (ref_px, other_px) (N, 2)."""
    w, h = views.camera.image_size
    u, v = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    p = np.column_stack([u.ravel(), v.ravel()])
    q = _transfer(views, other, p, ref)
    ok = np.isfinite(q).all(axis=1)
    return p[ok], q[ok]


def true_cones(camera: CameraModel, frame: ThesisFrame, radii) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth cones (r, d) (M,) in the thesis frame for distortion circles ``radii`` (px)."""
    radii = np.asarray(radii, float)
    px = frame.centre + np.column_stack([radii, np.zeros_like(radii)])
    o, d = camera.unproject(px)
    o = (o - frame.P0) @ frame.G.T
    d = d @ frame.G.T
    with np.errstate(invalid="ignore", divide="ignore"):
        vertex = o[:, 2] - o[:, 0] * d[:, 2] / d[:, 0]
        r = o[:, 0] - o[:, 2] * d[:, 0] / d[:, 2]
    return r, vertex


def true_angles(camera: CameraModel, frame: ThesisFrame, radii) -> np.ndarray:
    """Ground-truth ray angles θ (M,) rad from the symmetry axis for distortion circles
    ``radii`` (px) of a central camera (0 … π: rays beyond 90° included)."""
    radii = np.asarray(radii, float)
    _, d = camera.unproject(frame.centre + np.column_stack([radii, np.zeros_like(radii)]))
    return np.arccos(np.clip(d @ _axis_pose(camera, frame)[1], -1.0, 1.0))


def _texture(seed: int, size: int = 512) -> np.ndarray:
    """A random multi-scale grey texture (size, size) in [0, 1] tiling the plane."""
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size))
    for k, cells in enumerate((8, 32, 128)):
        coarse = rng.uniform(size=(cells, cells))
        rep = np.kron(coarse, np.ones((size // cells, size // cells)))
        img += rep / (k + 1)
    img = np.fft.ifft2(np.fft.fft2(img) * np.exp(-(np.add.outer(np.fft.fftfreq(size) ** 2,
                                                                  np.fft.fftfreq(size) ** 2)) * size * 8)).real
    img -= img.min()
    return img / max(img.max(), 1e-12)


def render_plane(views: PlaneViews, j: int, period: float = 6.0) -> np.ndarray:
    """Image (H, W) uint8 of view ``j``: the plane's texture (one tile per ``period`` world
    units, bilinear), grey 0 where a pixel's ray misses the plane or has no ray."""
    cam = views.camera
    w, h = cam.image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    px = np.column_stack([u.ravel(), v.ravel()])
    o, d = cam.unproject(px)
    R, t = views.R[j], views.t[j]
    n = R[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = ((t - o) @ n) / (d @ n)
        Xw = (o + lam[:, None] * d - t) @ R
    tex = _texture(views.texture_seed)
    s = tex.shape[0]
    x = np.mod(Xw[:, 0] / period, 1.0) * s
    y = np.mod(Xw[:, 1] / period, 1.0) * s
    ok = np.isfinite(x) & np.isfinite(y) & (lam > 0)
    x0 = np.floor(np.where(ok, x, 0)).astype(int)
    y0 = np.floor(np.where(ok, y, 0)).astype(int)
    fx, fy = np.where(ok, x, 0) - x0, np.where(ok, y, 0) - y0
    x0, y0 = x0 % s, y0 % s
    x1, y1 = (x0 + 1) % s, (y0 + 1) % s
    val = (tex[y0, x0] * (1 - fx) * (1 - fy) + tex[y0, x1] * fx * (1 - fy)
           + tex[y1, x0] * (1 - fx) * fy + tex[y1, x1] * fx * fy)
    out = np.where(ok, 30 + 200 * val, 0.0)
    return out.reshape(h, w).round().astype(np.uint8)


@lru_cache(maxsize=None)
def circle_scene(kind: str, offset=(3.0, -2.0), n_views: int = 2, motion: str = "general",
                 step: float = 12.0, per_circle: int = 16, seed: int = 1,
                 image_size=(1024, 768)):
    """(camera, frame, views, pairs) of a ``kind`` camera whose distortion centre is
    ``offset`` px from the image centre: exact-circle matches in both directions of the
    view pairs (0, j), j ≥ 1, on circles of radii 21, 21 + step, … < 290 px, as a tuple of
    :class:`core.selfcal.ViewPair`."""
    cam, fr = radial_camera(kind, image_size, offset)
    views = plane_views(cam, fr, n_views, seed=seed, motion=motion)
    radii = np.arange(20.0, 290.0, step) + 1.0
    pairs = []
    for j in range(1, n_views):
        p, q = circle_matches(views, j, radii, per_circle, seed=seed, ref=0)
        p2, q2 = circle_matches(views, 0, radii, per_circle, seed=seed + 1, ref=j)
        pairs.append(ViewPair(p, q, q2, p2))
    return cam, fr, views, tuple(pairs)
