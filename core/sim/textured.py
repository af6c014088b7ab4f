"""A textured room seen by a moving central camera: image sequences with exact matches.

Synopsis::

    from core.sim import make_camera
    from core.sim.textured import TexturedScene, Motion, render_sequence, true_matches
    cam = make_camera("fisheye", (320, 240), seed=0)
    seq = render_sequence(cam, TexturedScene(seed=1), Motion.rotation((0.2, 0.1, 1), 0.05), 8)
    seq.images                                  # (8, 240, 320) uint8
    q = true_matches(cam, seq.scene, seq.poses[0], seq.poses[3], pixels)   # (M, 2), NaN = unseen

**Scene.** An axis-aligned box ("room", :class:`TexturedScene`: ``centre`` and
``half_size`` in scene units) around the camera, so every ray of any camera — a fisheye
beyond 180° included — hits a wall. Each wall carries a random smooth relief (the random
surface: band-limited noise of wavelength ``relief_wavelength``, amplitude ``relief``
along the wall's normal, tapered to zero towards the wall's border so that walls meet
along the box's edges) and its own procedural texture: band-limited pink noise (amplitude
∝ 1/frequency between the wavelengths ``finest`` and ``coarsest``), i.e. texture at
every scale, good for DIS optical flow and SIFT. No shading: a scene point looks the same
from every viewpoint.

**Poses.** A :class:`Pose` ``(R, centre)`` maps the camera (model) frame to the world
(the room's) frame: ``X_world = R @ X_cam + centre``. :class:`Motion` gives the pose of
frame k: a rotation by ``k · angle`` about ``axis`` through the optical centre, a
translation by ``k · step`` along ``direction``, or both ("general"); ``axis`` and
``direction`` are in the camera frame of frame 0, which is the world frame (``start``
pose, identity by default).

**Rendering.** Each pixel is split into ``supersample``² sub-pixels on a regular
stratified grid; each sub-pixel's ray (``camera.unproject``) is cast into the room and
the wall texture is sampled (bilinear) at the hit point; the sub-pixels are averaged (a
box filter). Sub-pixels without a ray (outside a fisheye's image circle) are black. Then
optional Gaussian noise (``noise_sigma`` grey levels) and rounding to uint8.

**Ground truth.** :func:`true_matches`: the pixel of frame j that sees the scene point
seen by a pixel of frame i (NaN if it is out of view in j or hidden there), and
:func:`true_rays`: the world direction of pixels in a frame.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from core.errors import RaycalError
from core.geometry import rotation_about
from core.models.base import CameraModel

MOTION_KINDS = ("rotation", "translation", "general")
_CHUNK = 1 << 18                   # rays per rendering chunk (memory bound)
_RELIEF_ITERS = 12                 # fixed-point iterations of a ray against a relief wall


class SceneError(RaycalError):
    """The textured scene, its motion or a resampling request is invalid (one-line reason)."""


class Pose(NamedTuple):
    """Camera-to-world pose: ``X_world = R @ X_cam + centre``; R (3, 3), centre (3,)."""

    R: np.ndarray
    centre: np.ndarray


@dataclass(frozen=True)
class TexturedScene:
    """A textured box room with smooth random relief on its walls (scene units).

    centre, half_size: the box, world frame. relief: largest displacement of a wall
    along its normal; relief_wavelength: its spatial scale. finest, coarsest: the band of
    texture wavelengths. contrast: standard deviation of the texture in grey levels about
    128. seed: the random relief and textures.
    """

    centre: tuple = (0.4, -0.3, 0.8)
    half_size: tuple = (5.0, 4.0, 6.0)
    relief: float = 0.4
    relief_wavelength: float = 3.0
    finest: float = 0.15
    coarsest: float = 2.0
    contrast: float = 40.0
    seed: int = 0

    def __post_init__(self):
        c = tuple(float(x) for x in np.ravel(self.centre))
        h = tuple(float(x) for x in np.ravel(self.half_size))
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "half_size", h)
        if len(c) != 3 or len(h) != 3 or not np.isfinite(c + h).all():
            raise SceneError("scene centre and half_size must be 3 finite numbers each")
        if min(h) <= 0 or not 0 < self.finest < np.inf or max(h) / self.finest > 250:
            raise SceneError(f"scene half_size {h} must be positive and at most 250 × finest "
                             "(the textures' memory)")
        if not 0 <= self.relief < 0.25 * min(h):
            raise SceneError(f"relief {self.relief} must be in [0, a quarter of the smallest half-size)")
        if not 0 < self.finest < self.coarsest or self.relief_wavelength <= 0:
            raise SceneError("need 0 < finest < coarsest and relief_wavelength > 0")
        if not 0 < self.contrast <= 100:
            raise SceneError(f"contrast {self.contrast} must be in (0, 100] grey levels")

    def inside(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) bool: points (N, 3) lie inside the box by more than relief + margin."""
        d = np.abs(np.asarray(points, float).reshape(-1, 3) - self.centre)
        return (d < np.asarray(self.half_size) - self.relief - margin).all(axis=1)


@dataclass(frozen=True)
class Motion:
    """A camera motion: frame k has pose ``start ∘ (rotation about axis by k·angle,
    centre moved by k·step along direction)``; axis and direction in frame 0's camera frame.

    kind: "rotation" (about an axis through the optical centre), "translation" or
    "general" (both). angle: rad per frame; step: scene units per frame.
    """

    kind: str
    axis: tuple = (0.0, 0.0, 1.0)
    angle: float = 0.0
    direction: tuple = (0.0, 0.0, 1.0)
    step: float = 0.0
    start: Pose | None = None

    def __post_init__(self):
        if self.kind not in MOTION_KINDS:
            raise SceneError(f"unknown motion kind {self.kind!r}; known: {', '.join(MOTION_KINDS)}")
        for name in ("axis", "direction"):
            v = np.asarray(getattr(self, name), float).ravel()
            if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
                raise SceneError(f"motion {name} must be a non-zero 3-vector, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(v / np.linalg.norm(v)))
        if not (np.isfinite(self.angle) and np.isfinite(self.step)):
            raise SceneError("motion angle and step must be finite")

    @classmethod
    def rotation(cls, axis, angle: float, start: Pose | None = None) -> "Motion":
        """Pure rotation by ``angle`` rad per frame about ``axis`` through the centre."""
        return cls("rotation", axis=axis, angle=angle, start=start)

    @classmethod
    def translation(cls, direction, step: float, start: Pose | None = None) -> "Motion":
        """Pure translation by ``step`` scene units per frame along ``direction``."""
        return cls("translation", direction=direction, step=step, start=start)

    def pose(self, k: float) -> Pose:
        """The pose of frame k (k may be fractional)."""
        R0, c0 = (np.eye(3), np.zeros(3)) if self.start is None else self.start
        R0, c0 = np.asarray(R0, float), np.asarray(c0, float)
        rot = self.kind != "translation"
        tra = self.kind != "rotation"
        R = R0 @ rotation_about(self.axis, k * self.angle) if rot else R0.copy()
        c = c0 + R0 @ np.asarray(self.direction) * (k * self.step) if tra else c0.copy()
        return Pose(R, c)


@dataclass(frozen=True)
class Sequence:
    """A rendered sequence: images (K, H, W) uint8 and the pose of each frame."""

    images: np.ndarray
    poses: tuple[Pose, ...]
    camera: CameraModel
    scene: TexturedScene
    motion: Motion

    def matches(self, i: int, j: int, pixels: np.ndarray) -> np.ndarray:
        """True pixels (M, 2) in frame j of pixels (M, 2) of frame i (NaN: unseen)."""
        return true_matches(self.camera, self.scene, self.poses[i], self.poses[j], pixels)


# --- the procedural textures ----------------------------------------------------------------
def _band_noise(shape, texel: float, finest: float, coarsest: float, rng) -> np.ndarray:
    """Zero-mean, unit-std 2D pink noise (shape) on a grid of pitch ``texel``: amplitude
    ∝ 1/f, rolled off (Gaussian) below wavelength ``finest`` and above ``coarsest``."""
    fy = np.fft.fftfreq(shape[0], texel)[:, None]
    fx = np.fft.rfftfreq(shape[1], texel)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    amp = np.exp(-(f * finest) ** 2) * (1 - np.exp(-(f * coarsest) ** 2)) / f
    spec = (rng.standard_normal(amp.shape) + 1j * rng.standard_normal(amp.shape)) * amp
    out = np.fft.irfft2(spec, s=shape)
    return ((out - out.mean()) / out.std()).astype(np.float32)


class _Wall:
    """One wall: normal axis a, side s (±1), its texture and relief maps over the
    tangential coordinates (b, c)."""

    def __init__(self, scene: TexturedScene, a: int, s: int, rng):
        self.a, self.s = a, s
        self.b, self.c = [i for i in range(3) if i != a]
        cen, half = np.asarray(scene.centre), np.asarray(scene.half_size)
        self.plane = cen[a] + s * half[a]
        pad = scene.relief + 4 * scene.finest
        self.lo = cen[[self.b, self.c]] - half[[self.b, self.c]] - pad
        span = 2 * (half[[self.b, self.c]] + pad)
        self.texel = scene.finest / 4
        shape = tuple(int(np.ceil(x / self.texel)) + 2 for x in span[::-1])
        tex = 128 + scene.contrast * _band_noise(shape, self.texel, scene.finest, scene.coarsest, rng)
        self.pyramid = [tex]
        while min(self.pyramid[-1].shape) > 16:
            self.pyramid.append(cv2.pyrDown(self.pyramid[-1]))
        self.rtexel = scene.relief_wavelength / 8
        rshape = tuple(int(np.ceil(x / self.rtexel)) + 2 for x in span[::-1])
        rel = _band_noise(rshape, self.rtexel, scene.relief_wavelength, 3 * scene.relief_wavelength, rng)
        self.relief = (scene.relief * rel / max(np.abs(rel).max(), 1e-12) * self._taper(scene, rshape)
                       ).astype(np.float32)

    def _taper(self, scene: TexturedScene, rshape) -> np.ndarray:
        """(rshape) weight: 1 inside, smoothly 0 within one relief wavelength of the border."""
        half = np.asarray(scene.half_size)[[self.b, self.c]]
        cen = np.asarray(scene.centre)[[self.b, self.c]]
        w = []
        for k, n in enumerate(rshape[::-1]):
            x = self.lo[k] + np.arange(n) * self.rtexel
            e = np.clip((half[k] - np.abs(x - cen[k])) / scene.relief_wavelength, 0, 1)
            w.append(e * e * (3 - 2 * e))
        return w[1][:, None] * w[0][None, :]

    def height(self, X: np.ndarray) -> np.ndarray:
        """Relief (N,) at points X (N, 3) (their tangential coordinates)."""
        return _sample(self.relief, (X[:, self.b] - self.lo[0]) / self.rtexel,
                       (X[:, self.c] - self.lo[1]) / self.rtexel, cv2.INTER_CUBIC)

    def grey(self, X: np.ndarray, footprint: np.ndarray) -> np.ndarray:
        """Texture (N,) grey levels at points X (N, 3), prefiltered for a sample spacing
        ``footprint`` (N,) scene units on the wall: trilinear mip-mapping, i.e. bilinear
        in the two pyramid levels around log2(footprint / texel), blended."""
        x = (X[:, self.b] - self.lo[0]) / self.texel
        y = (X[:, self.c] - self.lo[1]) / self.texel
        top = len(self.pyramid) - 1
        lev = np.clip(np.log2(np.maximum(footprint / self.texel, 1.0)), 0, top)
        base = np.minimum(lev.astype(int), max(top - 1, 0))
        out = np.empty(len(x))
        for k in np.unique(base):
            sel = base == k
            pair = [_sample(self.pyramid[min(k + j, top)], (x[sel] + 0.5) / 2 ** (k + j) - 0.5,
                            (y[sel] + 0.5) / 2 ** (k + j) - 0.5, cv2.INTER_LINEAR) for j in (0, 1)]
            f = np.clip(lev[sel] - k, 0, 1)
            out[sel] = (1 - f) * pair[0] + f * pair[1]
        return out


def _sample(img: np.ndarray, x: np.ndarray, y: np.ndarray, interp: int) -> np.ndarray:
    """Samples of img at texel coordinates x, y (N,) (edges replicated)."""
    n = len(x)
    cols = 1024
    rows = max(1, -(-n // cols))
    mx = np.zeros(rows * cols, np.float32)
    my = np.zeros(rows * cols, np.float32)
    mx[:n], my[:n] = x, y
    out = cv2.remap(img, mx.reshape(rows, cols), my.reshape(rows, cols), interp,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.ravel()[:n].astype(np.float64)


@functools.lru_cache(maxsize=4)
def _walls(scene: TexturedScene) -> tuple[_Wall, ...]:
    rng = np.random.default_rng(scene.seed)
    return tuple(_Wall(scene, a, s, rng) for a in range(3) for s in (-1, 1))


# --- ray casting ------------------------------------------------------------------------------
def cast(scene: TexturedScene, origins: np.ndarray, directions: np.ndarray):
    """First hits of rays (world frame) from inside the room.

    origins, directions: (N, 3). Returns (points (N, 3), wall index (N,) int, -1 and NaN
    for rays without a direction).
    """
    o = np.asarray(origins, float)
    d = np.asarray(directions, float)
    cen, half = np.asarray(scene.centre), np.asarray(scene.half_size)
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where(d > 0, cen + half, cen - half)
        lam = np.where(d != 0, (bound - o) / d, np.inf)
    ok = np.isfinite(d).all(axis=1)
    a = np.argmin(np.where(np.isfinite(lam), lam, np.inf), axis=1)
    wall = np.where(ok, 2 * a + (np.take_along_axis(d, a[:, None], 1)[:, 0] > 0), -1)
    X = np.full_like(o, np.nan)
    for k, w in enumerate(_walls(scene)):
        sel = np.flatnonzero(wall == k)
        if len(sel) == 0:
            continue
        ok_, dk = o[sel], d[sel]
        t = (w.plane - ok_[:, w.a]) / dk[:, w.a]
        for _ in range(_RELIEF_ITERS):
            t = (w.plane - w.s * w.height(ok_ + t[:, None] * dk) - ok_[:, w.a]) / dk[:, w.a]
        X[sel] = ok_ + t[:, None] * dk
    return X, wall


def shade(scene: TexturedScene, points: np.ndarray, wall: np.ndarray, origins: np.ndarray,
          spacing: np.ndarray) -> np.ndarray:
    """Grey levels (N,) of scene points (N, 3) on their walls (N,) (NaN where wall < 0),
    seen from origins (N, 3) by samples ``spacing`` (N,) rad apart (the texture is
    prefiltered to the samples' footprint: distance × spacing / |cos incidence|)."""
    out = np.full(len(points), np.nan)
    for k, w in enumerate(_walls(scene)):
        sel = wall == k
        if sel.any():
            ray = points[sel] - origins[sel]
            dist = np.linalg.norm(ray, axis=1)
            cos = np.abs(ray[:, w.a]) / np.maximum(dist, 1e-12)
            out[sel] = w.grey(points[sel], dist * spacing[sel] / np.maximum(cos, 0.05))
    return out


def _world_rays(pose: Pose, o: np.ndarray, d: np.ndarray):
    """Camera-frame rays (N, 3) twice → world frame."""
    R, c = np.asarray(pose.R, float), np.asarray(pose.centre, float)
    return o @ R.T + c, d @ R.T


def _check_camera(camera: CameraModel) -> None:
    if camera.kind != "central":
        raise SceneError(f"the textured scene needs a central camera, got a {camera.kind} one")


def true_rays(camera: CameraModel, pose: Pose, pixels: np.ndarray) -> np.ndarray:
    """World directions (M, 3) (unit; NaN where the camera has no ray) of pixels (M, 2)."""
    _check_camera(camera)
    _, d = camera.unproject(np.asarray(pixels, float).reshape(-1, 2))
    return d @ np.asarray(pose.R, float).T


def true_matches(camera: CameraModel, scene: TexturedScene, pose_i: Pose, pose_j: Pose,
                 pixels: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """The pixels (M, 2) of frame j (pose_j) that see the scene points seen by pixels
    (M, 2) of frame i (pose_i); NaN where the point is outside frame j's image, not imaged,
    or hidden (the ray of frame j meets the scene more than ``tol`` × the room size
    before or after it)."""
    _check_camera(camera)
    px = np.asarray(pixels, float).reshape(-1, 2)
    o, d = _world_rays(pose_i, *camera.unproject(px))
    X, wall = cast(scene, o, d)
    Rj, cj = np.asarray(pose_j.R, float), np.asarray(pose_j.centre, float)
    q = camera.project((X - cj) @ Rj)
    q[~camera.in_image(q)] = np.nan
    seen = np.isfinite(q).all(axis=1)
    o2, d2 = _world_rays(pose_j, *camera.unproject(q[seen]))
    X2, _ = cast(scene, o2, d2)
    hidden = ~(np.linalg.norm(X2 - X[seen], axis=1) <= tol * max(scene.half_size))
    q[np.flatnonzero(seen)[hidden]] = np.nan
    return q


# --- rendering --------------------------------------------------------------------------------
def _subpixel_rays(camera: CameraModel, ss: int):
    """Camera-frame rays of the ss × ss sub-pixels of every pixel: origins, directions
    (H·W·ss², 3) and the angle (H·W·ss²,) rad between neighbouring sub-pixels' rays."""
    w, h = camera.image_size
    off = (np.arange(ss) + 0.5) / ss - 0.5
    u = (np.arange(w)[:, None] + off[None, :]).ravel()
    v = (np.arange(h)[:, None] + off[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    o, d = camera.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    g = d.reshape(len(v), len(u), 3)
    du = np.linalg.norm(np.gradient(g, axis=1), axis=2)
    dv = np.linalg.norm(np.gradient(g, axis=0), axis=2)
    spacing = np.fmax(du, dv).ravel()
    return o, d, np.where(np.isfinite(spacing), spacing, np.nanmedian(spacing))


def _render_frame(scene: TexturedScene, pose: Pose, rays, shape: tuple[int, int],
                  ss: int) -> np.ndarray:
    """Float image (H, W) of one frame from the cached sub-pixel rays (o, d, spacing)."""
    o, d, spacing = rays
    grey = np.empty(len(d))
    for s in range(0, len(d), _CHUNK):
        wo, wd = _world_rays(pose, o[s:s + _CHUNK], d[s:s + _CHUNK])
        X, wall = cast(scene, wo, wd)
        grey[s:s + _CHUNK] = shade(scene, X, wall, wo, spacing[s:s + _CHUNK])
    h, w = shape
    g = np.nan_to_num(grey, nan=0.0).reshape(h, ss, w, ss)
    return g.mean(axis=(1, 3))


def render_sequence(camera: CameraModel, scene: TexturedScene, motion: Motion, n_frames: int, *,
                    supersample: int = 2, noise_sigma: float = 0.0, seed=None) -> Sequence:
    """Render frames 0 … n_frames−1 of ``motion`` through a central camera.

    supersample: sub-pixels per pixel side (1–4). noise_sigma: Gaussian noise, grey
    levels (seed: its generator). Every frame's camera centre must stay inside the room.
    """
    _check_camera(camera)
    if not 1 <= int(n_frames) <= 10000:
        raise SceneError(f"n_frames must be in 1 … 10000, got {n_frames}")
    if not 1 <= int(supersample) <= 4:
        raise SceneError(f"supersample must be in 1 … 4, got {supersample}")
    if not (np.isfinite(noise_sigma) and noise_sigma >= 0):
        raise SceneError(f"noise_sigma must be a finite number ≥ 0, got {noise_sigma}")
    poses = tuple(motion.pose(k) for k in range(int(n_frames)))
    centre = np.asarray(getattr(camera, "center", np.zeros(3)), float)
    cams = np.array([p.R @ centre + p.centre for p in poses])
    if not scene.inside(cams).all():
        raise SceneError("the camera leaves the room during the motion (reduce the step or frames)")
    ss = int(supersample)
    rays = _subpixel_rays(camera, ss)
    w, h = camera.image_size
    rng = np.random.default_rng(seed)
    images = np.empty((len(poses), h, w), np.uint8)
    for k, pose in enumerate(poses):
        img = _render_frame(scene, pose, rays, (h, w), ss)
        if noise_sigma > 0:
            img = img + rng.normal(0.0, noise_sigma, img.shape)
        images[k] = np.clip(np.rint(img), 0, 255)
    return Sequence(images, poses, camera, scene, motion)


# --- re-rendering real images ---------------------------------------------------------------
def _check_image(model: CameraModel, image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    _check_camera(model)
    if img.ndim not in (2, 3) or img.shape[1::-1] != tuple(model.image_size):
        raise SceneError(f"image of shape {img.shape} does not match the model's size {model.image_size}")
    return img


def _remap(image: np.ndarray, src: np.ndarray, shape) -> np.ndarray:
    """image resampled (bilinear) at source pixels src (H·W, 2); NaN sources give 0."""
    h, w = shape
    m = np.where(np.isfinite(src), src, -1e4).astype(np.float32).reshape(h, w, 2)
    return cv2.remap(image, m[..., 0], m[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _all_pixels(model: CameraModel) -> np.ndarray:
    w, h = model.image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    return np.column_stack([u.ravel(), v.ravel()])


def rotation_resample(model: CameraModel, image: np.ndarray, R) -> np.ndarray:
    """The image a calibrated central camera would take after rotating by R (3, 3) about
    its optical centre (R: camera-to-world of the new frame, the input's frame being the
    world): each output pixel's ray is rotated by R and projected into the input image,
    sampled bilinearly; pixels whose ray the input does not see are 0. Same shape/dtype."""
    img = _check_image(model, image)
    R = np.asarray(R, float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise SceneError("R must be a (3, 3) rotation matrix")
    centre = np.asarray(getattr(model, "center", np.zeros(3)), float)
    _, d = model.unproject(_all_pixels(model))
    src = model.project(centre + d @ R.T)
    return _remap(img, src, img.shape[:2])


def plane_translation_resample(model: CameraModel, image: np.ndarray, plane, t) -> np.ndarray:
    """The image a calibrated central camera would take after translating by t (3,)
    (model frame, same orientation) when the scene is the plane ``n · X = dist``
    (``plane = (n (3,), dist)``, model frame): each output pixel's ray from the moved
    centre meets the plane in front, and that point is projected into the input image;
    pixels whose ray misses the plane or that the input does not see are 0."""
    img = _check_image(model, image)
    n, dist = np.asarray(plane[0], float).ravel(), float(plane[1])
    t = np.asarray(t, float).ravel()
    if n.shape != (3,) or t.shape != (3,) or not np.isfinite(np.r_[n, t, dist]).all() \
            or np.linalg.norm(n) == 0:
        raise SceneError("plane must be (n (3,), dist) and t a finite 3-vector")
    n = n / np.linalg.norm(n)
    c = np.asarray(getattr(model, "center", np.zeros(3)), float)
    if (dist - n @ c) * (dist - n @ (c + t)) <= 0:
        raise SceneError("the translation moves the camera onto or across the plane")
    o, d = model.unproject(_all_pixels(model))
    o = o + t
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (dist - o @ n) / (d @ n)
    X = o + lam[:, None] * d
    X[~(lam > 0)] = np.nan
    return _remap(img, model.project(X), img.shape[:2])


def textured_plane_view(model: CameraModel, texture: np.ndarray, dist: float, texel: float, t,
                        supersample: int = 2) -> np.ndarray:
    """(H, W) uint8: a calibrated central camera, translated by t (3,) (model frame, same
    orientation), looking at the plane z = ``dist`` (model frame) that carries the grey
    image ``texture`` (H_t, W_t) at ``texel`` scene units per texture pixel, centred on the
    z axis (texture u along x, v along y). Each of ``supersample``² sub-pixels per pixel
    samples the texture (bilinear) where its ray meets the plane in front; off the texture,
    or a ray that misses the plane, is 0 (black, untextured). A real photo as the texture
    makes a scene a user could film; the flow's truth is the plane's homography."""
    _check_camera(model)
    tex = np.asarray(texture)
    t = np.asarray(t, float).ravel()
    if tex.ndim != 2 or min(tex.shape) < 2 or not (np.isfinite(dist) and np.isfinite(texel) and texel > 0) \
            or t.shape != (3,) or not np.isfinite(t).all() or not 1 <= int(supersample) <= 4:
        raise SceneError("textured_plane_view needs a grey (H, W) texture, finite dist, texel > 0, "
                         "t a finite 3-vector and supersample 1 … 4")
    c = np.asarray(getattr(model, "center", np.zeros(3)), float) + t
    if (dist - c[2]) * (dist - c[2] + t[2]) <= 0:
        raise SceneError("the translation moves the camera onto or across the plane")
    ss = int(supersample)
    o, d, _ = _subpixel_rays(model, ss)
    o = o + t
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (dist - o[:, 2]) / d[:, 2]
    X = o + lam[:, None] * d
    hit = lam > 0
    x = np.where(hit, X[:, 0] / texel + (tex.shape[1] - 1) / 2, -1e4)
    y = np.where(hit, X[:, 1] / texel + (tex.shape[0] - 1) / 2, -1e4)
    n, cols = len(x), 1024
    rows = -(-n // cols)
    mx, my = np.full(rows * cols, -1e4, np.float32), np.full(rows * cols, -1e4, np.float32)
    mx[:n], my[:n] = x, y
    g = cv2.remap(tex.astype(np.float32), mx.reshape(rows, cols), my.reshape(rows, cols), cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=0).ravel()[:n]
    w, h = model.image_size
    return np.clip(np.rint(g.reshape(h, ss, w, ss).mean(axis=(1, 3))), 0, 255).astype(np.uint8)
