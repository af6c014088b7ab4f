"""Simulated cameras: every camera type of docs/algorithms.md §1, with exact rays.

    from core.sim import make_camera, CAMERA_TYPES
    cam = make_camera("spherical", image_size=(640, 480), seed=3)
    o, d = cam.unproject(pixels)        # exact rays (ray tracing for mirrors)
    px = cam.project(points)            # closed form, or by search; NaN if not imaged
    camera_geometry(cam)                # {"kind": ..., "center": ...} / axis

Types (:data:`CAMERA_TYPES`) and their true kind (docs/algorithms.md §1, §4.6; thesis Table 6.4):

============================  ======================================================  ==========
type                          camera                                                  kind
============================  ======================================================  ==========
``pinhole``                   :class:`~core.models.PinholeModel`, mild Brown distortion central
``fisheye``                   :class:`~core.models.FisheyeModel`, ~equidistant, 200°   central
``parabolic``                 :class:`~core.models.UnifiedModel`, ξ = 1                central
``hyperbolic``                :class:`~core.models.UnifiedModel`, ξ = 0.8              central
``spherical``                 :class:`MirrorCamera`: sphere (radius 1) seen by a       axial
                              pinhole 3 units away, 10° off the mirror (cap) axis
``spherical-axial``           the same pinhole on the cap axis                         axial
``hyperbolic-offaxis``        :class:`MirrorCamera`: hyperboloid, pinhole shifted      noncentral
                              off the outer focus, across the axis
``stereo``                    :class:`MultiPinholeCamera`: 2 pinholes, left/right      axial
                              halves of the image
``rig``                       :class:`MultiPinholeCamera`: 3 pinholes, non-collinear   noncentral
                              centres, three vertical tiles
``pushbroom``                 :class:`PushbroomCamera`: linear pushbroom               axial
============================  ======================================================  ==========

Two kinds differ from a naive reading of the type names, and the geometry decides:
a sphere seen by any pinhole is *axial* (every reflected ray lies in the plane of
the pinhole, the sphere centre and the mirror point, so it meets the line through
the pinhole and the sphere centre), wherever the pinhole is; a linear pushbroom
is *axial* too (every ray starts on the trajectory line). The non-central types are
``hyperbolic-offaxis`` and ``rig``.

Lengths are in target units; the defaults suit targets about 10 units across
seen from 10–25 units (stereo baseline 1, rig spacing ~2, sphere radius 1,
pushbroom track 16). ``seed`` perturbs the nominal parameters slightly (a
different but equally valid camera per seed); ``seed=None`` gives the nominal one.

The camera classes here are registered models (``to_dict`` / ``model_from_dict``
round-trip exactly). Their ``kind`` is derived from the geometry; central ones
expose ``center`` (3,), axial ones ``axis_point`` and ``axis_dir`` (3,).
"""
from __future__ import annotations

import math

import numpy as np

from core.geometry import rotation_about
from core.models import FisheyeModel, PinholeModel, UnifiedModel
from core.models.base import CameraModel, ModelError, check_image_size, normalize

from .mirror import MirrorCamera
from .multipinhole import MultiPinholeCamera
from .pushbroom import PushbroomCamera
from .simcamera import look_at

CAMERA_TYPES = ("pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "spherical-axial",
                "hyperbolic-offaxis", "stereo", "rig", "pushbroom")


# --- geometry of any camera ---------------------------------------------------------------
def camera_geometry(camera: CameraModel) -> dict:
    """The true ray geometry: ``{"kind", "center"}`` (central), ``{"kind", "axis_point",
    "axis_dir"}`` (axial) or ``{"kind"}``; arrays (3,). Parametric central models
    (camera frame) have their centre at the origin."""
    kind = camera.kind
    out: dict = {"kind": kind}
    if kind == "central":
        c = getattr(camera, "center", None)
        out["center"] = np.zeros(3) if c is None else np.asarray(c, float)
    elif kind == "axial":
        out["axis_point"] = np.asarray(camera.axis_point, float)
        out["axis_dir"] = normalize(np.asarray(camera.axis_dir, float))
    return out


# --- the factory -----------------------------------------------------------------------------
def make_camera(type: str, image_size=(640, 480), seed=None, **opts) -> CameraModel:
    """A simulated camera of one of :data:`CAMERA_TYPES`.

    image_size: (width, height) px. seed: None → nominal parameters; an int →
    slightly perturbed ones (focal lengths ±3 %, principal point ±1 % of the size,
    distortion, geometry). opts override the defaults:

    * pinhole: ``fov_deg`` (horizontal, 70), ``k1`` (-0.05), ``k2`` (0.01), ``p1``, ``p2``, ``k3``;
    * fisheye: ``fov_deg`` (200; the image circle's diameter is 96 % of the height), ``k1`` (0.01);
    * parabolic / hyperbolic: ``xi`` (1 / 0.8), ``fov_deg`` (220; imaged on 96 % of the height);
    * spherical, spherical-axial: ``radius`` (1), ``distance`` (3), ``rim_deg`` (55),
      ``offaxis_deg`` (10 for spherical, 0 for spherical-axial);
    * hyperbolic-offaxis: ``a`` (1), ``b`` (1), ``rim`` (2), ``offset`` ((0.05, 0.02, 0));
    * stereo: ``baseline`` (1), ``fov_deg`` (60 per camera);
    * rig: ``spacing`` (2), ``fov_deg`` (60 per camera);
    * pushbroom: ``length`` (16, the track), ``fov_deg`` (50, along a column),
      ``squint_deg`` (0: the track's angle to the imaged plane's normal, towards the
      viewing direction).
    """
    if type not in CAMERA_TYPES:
        raise ModelError(f"unknown camera type {type!r}; known: {', '.join(CAMERA_TYPES)}")
    w, h = check_image_size(image_size)
    draw = _Draw(w, h, np.random.default_rng(seed) if seed is not None else None, opts)
    cam = _BUILDERS[type](draw, type)
    if opts:
        raise ModelError(f"camera type {type!r} has no option(s) {', '.join(sorted(opts))}")
    return cam


class _Draw:
    """The nominal or (with an rng) perturbed parameters of one camera; ``opt`` takes
    the user's options out of ``opts`` (what is left is unknown)."""

    def __init__(self, w: int, h: int, rng, opts: dict):
        self.w, self.h, self.rng, self.opts = w, h, rng, opts

    def jit(self, x: float, rel: float) -> float:
        return float(x * (1 + rel * self.rng.uniform(-1, 1))) if self.rng is not None else float(x)

    def pp(self) -> tuple[float, float]:
        w, h = self.w, self.h
        cx, cy = (w - 1) / 2, (h - 1) / 2
        if self.rng is None:
            return cx, cy
        return (float(cx + 0.01 * w * self.rng.uniform(-1, 1)),
                float(cy + 0.01 * h * self.rng.uniform(-1, 1)))

    def opt(self, name, default):
        return self.opts.pop(name, default)


def _pinhole(d: _Draw, type: str) -> CameraModel:
    w, h, jit, opt = d.w, d.h, d.jit, d.opt
    f = jit(w / 2 / math.tan(math.radians(opt("fov_deg", 70.0)) / 2), 0.03)
    cx, cy = d.pp()
    return PinholeModel(fx=f, fy=jit(f, 0.005), cx=cx, cy=cy, k1=jit(opt("k1", -0.05), 0.3),
                        k2=jit(opt("k2", 0.01), 0.3), p1=opt("p1", 0.0), p2=opt("p2", 0.0),
                        k3=opt("k3", 0.0), image_size=(w, h))


def _fisheye(d: _Draw, type: str) -> CameraModel:
    jit, h = d.jit, d.h
    th = math.radians(d.opt("fov_deg", 200.0)) / 2
    k1 = jit(d.opt("k1", 0.01), 0.3)
    f = jit(0.48 * h / (th * (1 + k1 * th * th)), 0.03)
    cx, cy = d.pp()
    return FisheyeModel(fx=f, fy=jit(f, 0.005), cx=cx, cy=cy, k1=k1, theta_max=th,
                        image_size=(d.w, h))


def _unified(d: _Draw, type: str) -> CameraModel:
    xi = float(d.opt("xi", 1.0 if type == "parabolic" else 0.8))
    th = math.radians(d.opt("fov_deg", 220.0)) / 2
    if math.cos(th) <= -min(xi, 1 / xi if xi > 0 else math.inf):
        raise ModelError(f"fov_deg too wide for xi={xi}")
    f = d.jit(0.48 * d.h * (math.cos(th) + xi) / math.sin(th), 0.03)
    cx, cy = d.pp()
    return UnifiedModel(xi=xi, fx=f, fy=d.jit(f, 0.005), cx=cx, cy=cy, image_size=(d.w, d.h))


def _sphere(d: _Draw, type: str) -> CameraModel:
    rad = float(d.opt("radius", 1.0))
    dist = d.jit(d.opt("distance", 3.0) * rad, 0.03)
    rim = math.radians(d.opt("rim_deg", 55.0))
    off = math.radians(d.opt("offaxis_deg", 10.0 if type == "spherical" else 0.0))
    if type == "spherical" and d.rng is not None:
        off *= 1 + 0.2 * d.rng.uniform(-1, 1)
    C = dist * np.array([math.sin(off), 0.0, -math.cos(off)])
    R = look_at(C, np.zeros(3), up=(0.0, -1.0, 0.0))
    # the sphere's image (disc of angular radius asin(r/D)) fills 96 % of the height
    f = d.jit(0.48 * d.h / math.tan(math.asin(rad / dist)), 0.02)
    cx, cy = d.pp()
    return MirrorCamera("sphere", rad, 0.0, rim, f, f, cx, cy, C, R.ravel(), (d.w, d.h))


def _hyperboloid(d: _Draw, type: str) -> CameraModel:
    a, b = float(d.opt("a", 1.0)), float(d.opt("b", 1.0))
    rim = float(d.opt("rim", 2.0))
    c = math.hypot(a, b)
    off = np.array(d.opt("offset", (0.05, 0.02, 0.0)), float)
    if d.rng is not None:
        off = off * (1 + 0.2 * d.rng.uniform(-1, 1, 3))
    C = np.array([0.0, 0.0, -2 * c]) + off
    R = look_at(C, C + [0.0, 0.0, 1.0], up=(0.0, -1.0, 0.0))
    z_rim = -c + a * math.sqrt(1 + (rim / b) ** 2)
    f = d.jit(0.48 * d.h / (rim / (z_rim + 2 * c)), 0.02)
    cx, cy = d.pp()
    return MirrorCamera("hyperboloid", a, b, rim, f, f, cx, cy, C, R.ravel(), (d.w, d.h))


def _stereo(d: _Draw, type: str) -> CameraModel:
    jit, w, h = d.jit, d.w, d.h
    base = jit(d.opt("baseline", 1.0), 0.05)
    tw = w // 2
    f = jit(tw / 2 / math.tan(math.radians(d.opt("fov_deg", 60.0)) / 2), 0.03)
    toe = math.radians(jit(4.0, 0.3))                     # slight toe-in
    intr, tiles, Cs, Rs = [], [], [], []
    for j, side in enumerate((-1.0, 1.0)):
        intr.append((jit(f, 0.01), jit(f, 0.01), (tw - 1) / 2, (h - 1) / 2))
        tiles.append((j * tw, 0, tw, h))
        Cs.append((0.5 * side * base, 0.0, 0.0))
        Rs.append(rotation_about((0, 1, 0), -side * toe).ravel())
    return MultiPinholeCamera(tuple(intr), tuple(Cs), tuple(Rs), tuple(tiles), (w, h))


def _rig(d: _Draw, type: str) -> CameraModel:
    w, h, rng = d.w, d.h, d.rng
    sp = float(d.opt("spacing", 2.0))
    tw = w // 3
    f = tw / 2 / math.tan(math.radians(d.opt("fov_deg", 60.0)) / 2)
    Cs = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, -0.45, 0.15]]) * sp
    yaws = np.radians([12.0, -12.0, 0.0])
    pitches = np.radians([0.0, 0.0, 10.0])
    if rng is not None:
        Cs = Cs + 0.05 * sp * rng.uniform(-1, 1, Cs.shape)
        yaws = yaws + np.radians(3.0) * rng.uniform(-1, 1, 3)
    intr, tiles, Rs = [], [], []
    for j in range(3):
        intr.append((d.jit(f, 0.03), d.jit(f, 0.03), (tw - 1) / 2, (h - 1) / 2))
        tiles.append((j * tw, 0, tw, h))
        Rs.append((rotation_about((0, 1, 0), yaws[j]) @ rotation_about((1, 0, 0), pitches[j])).ravel())
    return MultiPinholeCamera(tuple(intr), tuple(map(tuple, Cs)), tuple(Rs), tuple(tiles), (w, h))


def _pushbroom(d: _Draw, type: str) -> CameraModel:
    w, h = d.w, d.h
    length = d.jit(d.opt("length", 16.0), 0.03)
    fy = d.jit(h / 2 / math.tan(math.radians(d.opt("fov_deg", 50.0)) / 2), 0.03)
    cy = d.pp()[1]
    sq = math.radians(d.opt("squint_deg", 0.0))
    step = np.array([math.cos(sq), 0.0, math.sin(sq)]) * length / w
    return PushbroomCamera(fy, cy, tuple(-step * w / 2), tuple(step),
                           tuple(np.eye(3).ravel()), (w, h))


_BUILDERS = {"pinhole": _pinhole, "fisheye": _fisheye, "parabolic": _unified,
             "hyperbolic": _unified, "spherical": _sphere, "spherical-axial": _sphere,
             "hyperbolic-offaxis": _hyperboloid, "stereo": _stereo, "rig": _rig,
             "pushbroom": _pushbroom}
