"""Model conversion: fit a parametric model to any calibrated model over its calibrated area.

So that a generic (or any other) calibration can be used by tools that only know
OpenCV's or COLMAP's models, and so the user sees what that costs::

    conv = convert_model(generic_model, "fisheye")
    conv.model            # FisheyeModel in its own camera frame
    conv.rms_px, conv.max_px, conv.error_map      # the fit error, px (map: NaN off-area)
    conv.R, conv.center   # X_camera = R.T @ (X_source - center)
    conv.warnings         # e.g. why a non-central source cannot be fitted well

Method: sample pixels of the calibrated area (a generic model's calibrated pixels,
else a regular grid), take their rays, and minimise by Levenberg–Marquardt
(``scipy.optimize.least_squares``) the reprojection error in pixels of points on
those rays, ``target.project(R.T @ (X - center)) - pixel``, over the target's
parameters and (unless the source is already in a camera frame, i.e. parametric)
the rotation R. Central sources: one point per ray (the depth does not matter).
Axial and non-central sources: ``center`` is the point nearest to all rays and
points are taken at several ``depths`` along each ray; a central model cannot map
them all to the ray's pixel, so the error is large and grows as the scene gets
nearer — :attr:`Conversion.warnings` says so with the rays' distance from the
centre. A pinhole cannot image directions 90° or more from its axis: such samples
are left out and the fraction left out is reported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.errors import RaycalError
from core.jobs import Reporter
from core.models import FisheyeModel, PinholeModel, UnifiedModel
from core.models.base import CameraModel, ModelError, ParametricModel
from core.synth.maps import camera_frame, nearest_point_to_rays

TARGETS = {"pinhole": PinholeModel, "fisheye": FisheyeModel, "unified": UnifiedModel}
PINHOLE_MAX_ANGLE = 80.0      # degrees from the axis: samples a pinhole fit uses
BAD_PX = 1e3                  # residual for a point the trial model cannot project
MAX_NFEV = 100                # LM iterations (each also costs a finite-difference Jacobian)


class ConversionError(RaycalError):
    """The conversion cannot be done (one-line reason)."""


@dataclass(frozen=True)
class Conversion:
    """A fitted parametric model and what the fit costs.

    model: the fitted parametric model (its camera frame);
    R (3, 3), center (3,): ``X_camera = R.T @ (X_source - center)``;
    rms_px, max_px: reprojection error over every evaluated ray (fit samples and map);
    error_map (gh, gw): error per map node, px, NaN outside the calibrated area
    (or outside what the target model images); map_pixels (gh, gw, 2): node pixels;
    n_samples: rays in the fit; excluded_fraction: share of calibrated rays the target
    model cannot image (a pinhole beyond ``PINHOLE_MAX_ANGLE``);
    depths: depths (source units) used for axial / non-central sources, else ();
    warnings: one-line reasons the user should read.
    """

    model: ParametricModel
    R: np.ndarray
    center: np.ndarray
    rms_px: float
    max_px: float
    error_map: np.ndarray
    map_pixels: np.ndarray
    n_samples: int
    excluded_fraction: float
    depths: tuple = ()
    warnings: tuple = field(default_factory=tuple)

    def summary(self) -> str:
        return (f"{self.model.name}: fit RMS {self.rms_px:.4g} px, max {self.max_px:.4g} px "
                f"over {self.n_samples} rays")


def convert_model(source: CameraModel, target: str, *, max_samples: int = 3000,
                  map_nodes: int = 64, depths=None, fit_rotation: bool | None = None,
                  progress=None, cancel=None) -> Conversion:
    """Fit a ``target`` model (``pinhole``, ``fisheye`` or ``unified``) to ``source``.

    max_samples: most rays in the fit; map_nodes: error-map nodes along the width;
    depths: distances along the rays (source units) for axial/non-central sources
    (default 5, 20 and 100 times the rays' RMS distance from their nearest point);
    fit_rotation: also fit the camera orientation (default: unless ``source`` is
    parametric, whose frame is already a camera frame).
    """
    if target not in TARGETS:
        raise ConversionError(f"unknown target model {target!r}; use {', '.join(TARGETS)}")
    rep = Reporter(progress, cancel, total=3)
    w, h = source.image_size
    px = _sample_pixels(source, max_samples)
    o, d = source.unproject(px)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    px, o, d = px[ok], o[ok], d[ok]
    if len(px) < 20:
        raise ConversionError(f"the source model has only {len(px)} defined rays to fit")
    warnings = []
    if source.kind == "central":
        center, R0 = camera_frame(source)
        depths_used: tuple = ()
    else:
        center = nearest_point_to_rays(o, d)
        _, R0 = camera_frame(source)
        miss = np.linalg.norm(np.cross(center - o, d), axis=1)
        spread = float(np.sqrt(np.mean(miss ** 2)))
        depths_used = tuple(float(x) for x in (depths if depths is not None else
                                               np.array([5.0, 20.0, 100.0]) * max(spread, 1e-12)))
        warnings.append(
            f"the source model is {source.kind}: its rays miss a common centre by "
            f"{spread:.3g} units RMS (up to {miss.max():.3g}), so no central {target} model "
            f"can reproduce it; the error depends on scene depth (evaluated at "
            f"{', '.join(f'{x:.3g}' for x in depths_used)} units) and grows for nearer scenes")
    X, pix = _points(o, d, px, center, depths_used)
    if fit_rotation is None:
        fit_rotation = not isinstance(source, ParametricModel)
    Xc0 = X @ R0                               # initial camera frame (R0.T @ (X - c))
    dirs = Xc0 / np.linalg.norm(Xc0, axis=1, keepdims=True)
    theta = np.arccos(np.clip(dirs[:, 2], -1, 1))
    use = np.ones(len(X), bool)
    if target == "pinhole":
        use = theta < math.radians(PINHOLE_MAX_ANGLE)
        if use.sum() < 20:
            raise ConversionError("too few calibrated rays within "
                                  f"{PINHOLE_MAX_ANGLE:.0f}° of the axis for a pinhole model")
    excluded = float(1 - use.mean())
    if excluded > 0:
        warnings.append(f"{100 * excluded:.1f}% of the calibrated rays are "
                        f"{PINHOLE_MAX_ANGLE:.0f}° or more from the axis: a {target} model "
                        "cannot image them")
    rep.step("sampled rays")
    init = _initial_model(target, (w, h), dirs[use], pix[use])
    model, Rfit, converged = _fit(init, Xc0[use], pix[use], fit_rotation)
    if not converged:
        warnings.append(f"the fit stopped after {MAX_NFEV} evaluations without converging")
    rep.step("fitted")
    R = R0 @ Rfit
    err_s = _errors(model, R, center, X[use], pix[use])
    emap, mpx = _error_map(source, model, R, center, depths_used, map_nodes)
    allerr = np.concatenate([err_s, emap[np.isfinite(emap)]])
    fin = allerr[np.isfinite(allerr)]
    rms = float(np.sqrt(np.mean(fin ** 2))) if fin.size else math.inf
    mx = float(fin.max()) if fin.size else math.inf
    if (~np.isfinite(err_s)).any():
        warnings.append(f"{int((~np.isfinite(err_s)).sum())} fitted rays are not imaged by "
                        f"the {target} model")
    if rms > 1.0 and source.kind == "central":
        warnings.append(f"large fit error ({rms:.3g} px RMS): the {target} model does not "
                        "describe this camera well")
    rep.step("error map")
    return Conversion(model, R, np.asarray(center, float), rms, mx, emap, mpx,
                      int(use.sum()), excluded, depths_used, tuple(warnings))


def _sample_pixels(model: CameraModel, max_samples: int) -> np.ndarray:
    px = getattr(model, "pixels", None)
    if px is not None:
        px = np.asarray(px, float)
        if len(px) > max_samples:
            px = px[np.linspace(0, len(px) - 1, max_samples).astype(int)]
        return px
    w, h = model.image_size
    n = max(4, int(math.sqrt(max_samples * w / h)))
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, max(4, n * h // w)))
    return np.column_stack([uu.ravel(), vv.ravel()])


def _points(o, d, px, center, depths) -> tuple[np.ndarray, np.ndarray]:
    """Points relative to ``center`` on each ray, with their pixels."""
    if not depths:
        return d.copy(), px
    # the point of each ray nearest the centre, then along the ray at each depth
    s0 = np.einsum("ij,ij->i", center - o, d)
    base = o + s0[:, None] * d - center
    X = np.concatenate([base + lam * d for lam in depths])
    return X, np.tile(px, (len(depths), 1))


def _initial_model(target: str, size, dirs: np.ndarray, pix: np.ndarray) -> ParametricModel:
    w, h = size
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    r = np.hypot(pix[:, 0] - cx, pix[:, 1] - cy)
    th = np.arccos(np.clip(dirs[:, 2], -1, 1))
    m = th > 0.05
    if m.sum() < 5:
        m = th > 0
    if target == "fisheye":
        f = float(np.median(r[m] / th[m]))
        return FisheyeModel(fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    if target == "pinhole":
        f = float(np.median(r[m] / np.tan(th[m])))
        return PinholeModel(fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    best = None
    for xi in (0.0, 0.5, 0.8, 1.0, 1.3):
        ok = m & (np.cos(th) + xi > 1e-3)
        if ok.sum() < 5:
            continue
        ratio = r[ok] * (np.cos(th[ok]) + xi) / np.sin(th[ok])
        f = float(np.median(ratio))
        spread = float(np.median(np.abs(ratio / f - 1)))
        if best is None or spread < best[0]:
            best = (spread, xi, f)
    if best is None:
        raise ConversionError("cannot initialise a unified model from these rays")
    return UnifiedModel(xi=best[1], fx=best[2], fy=best[2], cx=cx, cy=cy, image_size=size)


def _fit(init: ParametricModel, Xc: np.ndarray, pix: np.ndarray,
         fit_rotation: bool) -> tuple[ParametricModel, np.ndarray, bool]:
    """Levenberg–Marquardt fit; returns (model, rotation, converged)."""
    p0 = init.params()
    n = len(p0)

    def unpack(x):
        Rf = Rotation.from_rotvec(x[n:]).as_matrix() if fit_rotation else np.eye(3)
        return init.with_params(x[:n]), Rf

    def resid(x):
        try:
            model, Rf = unpack(x)
        except ModelError:
            return np.full(2 * len(pix), BAD_PX)
        q = model.project(Xc @ Rf) - pix
        return np.where(np.isfinite(q), q, BAD_PX).ravel()

    x0 = np.concatenate([p0, np.zeros(3 if fit_rotation else 0)])
    sol = least_squares(resid, x0, method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15,
                        gtol=1e-15, max_nfev=MAX_NFEV)
    try:
        return (*unpack(sol.x), sol.status > 0)
    except ModelError as e:
        raise ConversionError(f"the fit left the {init.name} model's valid range: {e}") from None


def _errors(model, R, center, X, pix) -> np.ndarray:
    """(N,) pixel distance between ``model`` images of points (relative to center) and pix."""
    q = model.project(X @ R)
    return np.linalg.norm(q - pix, axis=1)


def _error_map(source, model, R, center, depths, nodes) -> tuple[np.ndarray, np.ndarray]:
    w, h = source.image_size
    gw = max(2, int(nodes))
    gh = max(2, int(round(gw * h / w)))
    uu, vv = np.meshgrid(np.linspace(0, w - 1, gw), np.linspace(0, h - 1, gh))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = source.unproject(px)
    emap = np.full(len(px), np.nan)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    if ok.any():
        X, pix = _points(o[ok], d[ok], px[ok], center, depths)
        e = _errors(model, R, center, X, pix).reshape(max(len(depths), 1), -1)
        emap[ok] = np.sqrt(np.mean(e ** 2, axis=0))
    return emap.reshape(gh, gw), px.reshape(gh, gw, 2)
