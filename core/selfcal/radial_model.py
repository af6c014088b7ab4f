"""The self-calibrated radially symmetric camera as a CameraModel, and its distortion
correction (docs/algorithms.md §9.6).

Synopsis::

    model = profile_model(profile, centre, (1024, 768), focal_px=300.0)  # GenericModel
    o, d = model.unproject(pixels)                   # usable by every downstream step
    map_u, map_v = undistortion_maps(profile.with_focal(300.0), centre, (1024, 768), focal_px=300.0)
    undistorted = cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR)

Model frame: camera-like — x right, y down (the image axes), z forward along the
symmetry axis; thesis frame (x, y, z) ↦ (x, y, d_0 - z). Central: the pixel at polar
angle φ whose circle has ray angle θ (:class:`~.radial_profile.Profile`, any angle on
the sphere, 90° and beyond included) has the ray from the origin with direction
(sin θ cos φ, sin θ sin φ, cos θ); non-central: the ray of circle r̆ starts at its
vertex (0, 0, d_0 - d) on the axis, direction (r cos φ, r sin φ, d) — a generic *axial*
model (every ray meets the axis z). The central scale is fixed by ``focal_px`` (the
profile's free scale, docs/algorithms.md §9.3 step 5): tan θ ≈ r̆ / focal_px near the
centre. Pixels beyond the outermost circle are not calibrated (NaN rays).
"""
from __future__ import annotations

import numpy as np

from ..models.generic import GenericModel
from .errors import SelfCalibrationError
from .radial_pose import unit_rays
from .radial_profile import Profile


def _scaled(profile: Profile, focal_px: float | None) -> Profile:
    if profile.kind != "central":
        return profile
    return profile.with_focal(focal_px) if focal_px is not None else profile


def rays_of_pixels(profile: Profile, centre, pixels: np.ndarray, aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Rays (origins (N, 3), unit directions (N, 3)) of pixels (N, 2) in the model frame
    (see the module docstring); NaN beyond the outermost circle."""
    off = np.asarray(pixels, float) - np.asarray(centre, float)
    off[:, 1] /= aspect
    rr = np.hypot(off[:, 0], off[:, 1])
    phi = np.arctan2(off[:, 1], off[:, 0])
    d = profile.d_of(rr)
    if profile.kind == "central":
        dirs = unit_rays(profile.theta_of(rr), phi)
    else:
        r = profile.r_of(rr)
        dirs = np.column_stack([r * np.cos(phi), r * np.sin(phi), d])
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    orig = np.column_stack([np.zeros_like(d), np.zeros_like(d), profile.d[0] - d])
    orig[~np.isfinite(dirs).all(axis=1)] = np.nan
    return orig, dirs


def profile_model(profile: Profile, centre, image_size, focal_px: float | None = None,
                  aspect: float = 1.0, step: float = 8.0) -> GenericModel:
    """A :class:`~core.models.generic.GenericModel` with the rays of the profile at a pixel
    grid of pitch ``step`` px (plus the distortion centre) inside the outermost circle.

    Central → kind "central" (centre at the origin); non-central → kind "axial" (axis z).
    focal_px: the central scale (None: keep the profile's own scale).
    """
    prof = _scaled(profile, focal_px)
    w, h = image_size
    u, v = np.meshgrid(np.arange(0.0, w, step), np.arange(0.0, h, step))
    px = np.vstack([np.asarray(centre, float)[None], np.column_stack([u.ravel(), v.ravel()])])
    o, d = rays_of_pixels(prof, centre, px, aspect)
    ok = np.isfinite(d).all(axis=1)
    ok &= ~(np.linalg.norm(px - np.asarray(centre, float), axis=1) < step / 4) | (np.arange(len(px)) == 0)
    if ok.sum() < 3:
        raise SelfCalibrationError("the calibrated circles cover fewer than 3 grid pixels")
    if prof.kind == "central":
        return GenericModel(px[ok], o[ok], d[ok], (w, h), kind="central", center=np.zeros(3))
    return GenericModel(px[ok], o[ok], d[ok], (w, h), kind="axial", axis_point=np.zeros(3),
                        axis_dir=np.array([0.0, 0.0, 1.0]))


def undistortion_maps(profile: Profile, centre, image_size, focal_px: float, out_size=None,
                      aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Remap tables (H', W') float32 for ``cv2.remap``: the pinhole image of focal
    ``focal_px`` centred on the output, each pixel moved from (r̆ cos θ, r̆ sin θ) to
    (r cos θ, r sin θ) (docs/algorithms.md §9.6). Non-central profiles use the ray angles of
    their slopes r / d (an approximate centre: no exact correction exists). The profile's
    own scale is used (fix a central one first, e.g. ``profile.with_focal(f)``); -1 outside
    the circles and where the rays reach 90° (a pinhole image cannot show them)."""
    w, h = out_size if out_size is not None else image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    x = (u - (w - 1) / 2) / focal_px
    y = (v - (h - 1) / 2) / focal_px
    rho = np.hypot(x, y)
    phi = np.arctan2(y, x)
    rr = profile.radius_of_angle(np.arctan(rho))
    c = np.asarray(centre, float)
    mu = c[0] + rr * np.cos(phi)
    mv = c[1] + aspect * rr * np.sin(phi)
    bad = ~np.isfinite(mu) | ~np.isfinite(mv)
    mu[bad] = -1.0
    mv[bad] = -1.0
    return mu.astype(np.float32), mv.astype(np.float32)
