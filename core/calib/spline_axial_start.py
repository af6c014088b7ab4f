"""Starts of the smooth line models (:mod:`core.calib.spline_axial`).

* central: a central parametric fit as the base, zero fields (:func:`lines_from_start`);
  an axial model then comes from the non-central fit by :func:`to_axial`;
* linear: the rays of the thesis's per-pixel pipeline (:func:`core.calib.chain.calibrate_generic`
  of the same kind) at the observed pixels, rotated into the base's frame (the rotation
  that best aligns their directions with the base's, the base without its distortion
  terms), moved so that the axis (axial) or
  the point nearest all rays (non-central) is the frame's origin, and fitted by linear
  least squares with the bundle's penalty to the fields (:func:`from_rays`).

Shapes: pixels (M, 2) px; origins, directions (M, 3) in the model frame, target units.
"""
from __future__ import annotations

import numpy as np

from core.calib.axis import fit_axis
from core.calib.errors import CalibrationError
from core.calib.pose import pose_from_model
from core.calib.spline_axial_bundle import SMOOTHNESS, grid_regulariser, sample_rays
from core.errors import RaycalError
from core.models.base import normalize
from core.models.generic import closest_point_to_rays
from core.models.spline import MIN_KNOTS
from core.models.spline_lines import SplineAxialModel, SplineNoncentralModel


def lines_from_start(start, size, nx: int, kind: str = "noncentral", regions=()):
    """The line model of ``kind`` equal to central model ``start`` (zero fields) with
    ``nx`` control points across the image of ``size`` (w, h) px, or across each of
    ``regions`` (rectangles (u0, v0, u1, v1) px; ny from their median aspect)."""
    if int(nx) < MIN_KNOTS:
        raise CalibrationError(f"the spline needs at least {MIN_KNOTS} knots across, got {nx}")
    w, h = size
    rects = np.asarray(regions, float).reshape(-1, 4)
    aspect = (float(np.median((rects[:, 3] - rects[:, 1]) / (rects[:, 2] - rects[:, 0])))
              if len(rects) else h / w)
    ny = max(MIN_KNOTS, int(round(3 + (nx - 3) * aspect)))
    shape = ((len(rects),) if len(rects) else ()) + (ny, int(nx))
    D = np.zeros(shape + (3,))
    if kind == "axial":
        return SplineAxialModel(start, D, np.zeros(shape + (1,)), size, (0.0, 0.0, 1.0),
                                tuple(map(tuple, rects)))
    return SplineNoncentralModel(start, D, np.zeros(shape + (3,)), size, tuple(map(tuple, rects)))


def axis_coordinates(P0, a, o, d) -> np.ndarray:
    """(M,) coordinate s along the axis P0 + s a of its point nearest each line o + λ d
    (o, d (M, 3), d unit); a line parallel to the axis gets its origin's."""
    w0 = P0 - o
    b = d @ a
    den = 1.0 - b * b
    par = den < 1e-12
    s = (b * (w0 * d).sum(axis=1) - w0 @ a) / np.where(par, 1.0, den)
    return np.where(par, -(w0 @ a), s)


def fit_grid(model, px, values, smoothness: float = SMOOTHNESS,
             pull: bool = True) -> np.ndarray:
    """Control points (ny, nx, C) of the B-spline of ``model``'s grid nearest ``values``
    (M, C) at pixels px (M, 2), with the bundle's penalty (``pull``: its pull to zero
    values too; unit-free: the values' unit carries over to the result)."""
    nx, ny = model.knots
    nr = len(model.rects)
    index, w, _, inside = model.patch(px)
    W = np.zeros((len(px), nr * nx * ny))
    np.add.at(W, (np.repeat(np.arange(len(px)), 16), index.ravel()),
              (w * inside[:, None]).ravel())
    reg = grid_regulariser(nx, ny, 1, smoothness, pull, nr).toarray()
    A = np.vstack([W, reg])
    b = np.vstack([np.where(inside[:, None], values, 0.0), np.zeros((len(reg), values.shape[1]))])
    return np.linalg.lstsq(A, b, rcond=None)[0].reshape(model.dcoeffs.shape[:-1] + (-1,))


def to_axial(model, R, t, obs_pixels):
    """(axial model, R, t) nearest a non-central fit: the axis meeting its lines, the
    frame moved so the axis passes through its origin (t − P0), the origins'
    coordinates along the axis fitted to the control points."""
    px, o, d = sample_rays(model, model.image_size, obs_pixels)
    P0, a = fit_axis(o, d)
    s = fit_grid(model, px, axis_coordinates(P0, a, o, d)[:, None])
    ax = SplineAxialModel(model.base, model.dcoeffs, s, model.image_size, tuple(a), model.regions)
    return ax, R, t - P0


def _kabsch(d: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation Q (3, 3) minimising Σ |Q d − b|² over rows of d, b (M, 3)."""
    U, _, Vt = np.linalg.svd(d.T @ b)
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ S @ U.T


#: lens distortion terms of the parametric models: dropped from a linear start's base
DISTORTION = ("k1", "k2", "k3", "k4", "p1", "p2")


def undistorted(model):
    """``model`` without its distortion terms: the base of a linear start (a central fit
    to a strongly non-central camera can bend its distortion wildly; the line field then
    carries the shape, over a base that stays smooth)."""
    names = getattr(model, "param_names", ())
    if not names:
        return model
    return model.with_params(np.array([0.0 if n in DISTORTION else v
                                       for n, v in zip(names, model.params())]))


def from_rays(base, size, nx: int, kind: str, rays, obs, smoothness: float = SMOOTHNESS,
              regions=()):
    """(model, R (K, 3, 3), t (K, 3)) of the line model of ``kind`` with ``nx`` knots
    fitted to the per-pixel pipeline's ``rays`` = (pixels, origins, directions,
    image ids, R, t) (module docstring) with the bundle's curvature penalty at
    ``smoothness`` (not its pull to zero, which the bundle of a linear start leaves out
    too: :mod:`core.calib.spline_axial_bundle`), one grid per region of ``regions``. An
    image of ``obs`` the pipeline did not pose is posed with the fitted model frozen.
    Raises CalibrationError."""
    px, o, d, ids, Rg, tg = rays
    tmpl = lines_from_start(undistorted(base), size, nx, kind, regions)
    b = tmpl.base_directions(px)
    ok = np.isfinite(b).all(axis=1)
    if ok.sum() < 16:
        raise CalibrationError("too few of the per-pixel rays lie where the base has rays")
    Q = _kabsch(d[ok], b[ok])
    o, d = o @ Q.T, normalize(d @ Q.T)
    if kind == "axial":
        P0, a = fit_axis(o, d)
        field = axis_coordinates(np.zeros(3), a, o - P0, d)[:, None]
    else:
        P0 = closest_point_to_rays(o, d)
        P0 = o.mean(axis=0) if P0 is None else P0
        oc = o - P0
        field, a = oc - (oc * d).sum(axis=1, keepdims=True) * d, None
    D = fit_grid(tmpl, px[ok], d[ok] - b[ok], smoothness, pull=False)
    model = tmpl.with_coeffs(D, fit_grid(tmpl, px, field, smoothness, pull=False), a)
    where = {i: k for k, i in enumerate(ids)}
    R, t = np.zeros((len(obs.image_ids), 3, 3)), np.zeros((len(obs.image_ids), 3))
    for k, i in enumerate(obs.image_ids):
        if i in where:
            R[k], t[k] = Q @ Rg[where[i]], Q @ tg[where[i]] - P0
            continue
        try:
            R[k], t[k] = pose_from_model(model, *obs.of(k), policy="cauchy")
        except (RaycalError, np.linalg.LinAlgError):
            raise CalibrationError(f"image {i}: not posed by the per-pixel start nor by its "
                                   "line field") from None
    return model, R, t


def linear_rays(matches, kind: str, size, exclude=(), cancel=None):
    """The per-pixel pipeline's rays = (pixels, origins, directions, image ids, R, t) on
    the images not in ``exclude`` (the start ``from_rays`` fits). Raises RaycalError
    when the pipeline fails."""
    from core.calib.chain import calibrate_generic      # the generic pipeline, on demand

    cal = calibrate_generic(matches, kind, image_size=size, exclude=exclude, cancel=cancel)
    m = cal.model
    o, d = m.unproject(m.pixels)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    return m.pixels[ok], o[ok], normalize(d[ok]), tuple(cal.image_ids), cal.R, cal.t


#: observations an image needs in a region for that region's camera to pose it
MIN_REGION_POINTS = 8


def region_subset(obs, rect):
    """The Observations of ``obs`` inside rectangle ``rect`` (u0, v0, u1, v1) px, of the
    images with at least ``MIN_REGION_POINTS`` there (re-indexed)."""
    from core.calib.parametric import Observations

    u0, v0, u1, v1 = rect
    p = obs.pixels
    m = (p[:, 0] >= u0) & (p[:, 0] <= u1) & (p[:, 1] >= v0) & (p[:, 1] <= v1)
    keep = np.flatnonzero(np.bincount(obs.image_index[m], minlength=len(obs.image_ids))
                          >= MIN_REGION_POINTS)
    m &= np.isin(obs.image_index, keep)
    remap = np.full(len(obs.image_ids), -1)
    remap[keep] = np.arange(len(keep))
    return Observations(tuple(obs.image_ids[i] for i in keep), p[m], obs.points[m],
                        remap[obs.image_index[m]], obs.rows[m],
                        None if obs.weights is None else obs.weights[m])


def regional_fits(obs, size, regions, starts, reporter=None) -> list[tuple]:
    """Per region, :func:`core.calib.spline.fit_start` (name, model, R, t, RMS px) of
    ``starts`` on the region's observations (:func:`region_subset`): each region a
    central camera of its own. Raises CalibrationError when a region has fewer than 3
    images or no start fits it."""
    from core.calib.spline import fit_start

    out = []
    for r, rect in enumerate(regions):
        sub = region_subset(obs, rect)
        if len(sub.image_ids) < 3:
            raise CalibrationError(f"image region {r} {tuple(round(x, 1) for x in rect)} holds "
                                   f"{MIN_REGION_POINTS}+ points of only {len(sub.image_ids)} "
                                   "images (3 needed)")
        out.append((sub, *fit_start(sub, size, starts, reporter)))
    return out


def _relative(a, b):
    """(M (3, 3), c (3,)): the motion X_a = M X_b + c from region b's camera frame to
    region a's, from the poses (sub, name, model, R, t, rms) of the images both posed."""
    ids_a, ids_b = a[0].image_ids, b[0].image_ids
    both = [i for i in ids_a if i in ids_b]
    if not both:
        return None
    Ra = np.array([a[3][ids_a.index(i)] for i in both])
    Rb = np.array([b[3][ids_b.index(i)] for i in both])
    ta = np.array([a[4][ids_a.index(i)] for i in both])
    tb = np.array([b[4][ids_b.index(i)] for i in both])
    U, _, Vt = np.linalg.svd(np.einsum("kij,klj->il", Ra, Rb))
    M = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return M, np.mean(ta - tb @ M.T, axis=0), len(both)


def regional_rays(fits, size, regions):
    """The rays (pixels, origins, directions, image ids, R, t) of :func:`from_rays` from
    per-region fits (:func:`regional_fits`): each region's camera moved into region
    0's frame by the motion averaged over the images both pose (chained through the
    region sharing most images with those already placed), sampled on a 33 × 25 grid
    of its rectangle and at its observed pixels; each image posed by the region seeing
    most of its points. Raises CalibrationError when a region shares no image with
    the others."""
    placed = {0: (np.eye(3), np.zeros(3))}
    while len(placed) < len(fits):
        best = None
        for r in set(range(len(fits))) - set(placed):
            for q in placed:
                rel = _relative(fits[q], fits[r])
                if rel is not None and (best is None or rel[2] > best[2][2]):
                    best = (r, q, rel)
        if best is None:
            raise CalibrationError("an image region shares no image with the others: the "
                                   "cameras' relative poses are unknown")
        r, q, (M, c, _) = best
        Mq, cq = placed[q]
        placed[r] = (Mq @ M, Mq @ c + cq)
    px, o, d, poses = [], [], [], {}
    for r, ((sub, _, model, R, t, _), (u0, v0, u1, v1)) in enumerate(zip(fits, regions)):
        M, c = placed[r]
        gu, gv = np.meshgrid(np.linspace(u0 + 0.5, u1 - 0.5, 33), np.linspace(v0 + 0.5, v1 - 0.5, 25))
        p = np.concatenate([np.column_stack([gu.ravel(), gv.ravel()]), sub.pixels])
        oo, dd = model.unproject(p)
        ok = np.isfinite(oo).all(axis=1) & np.isfinite(dd).all(axis=1)
        px.append(p[ok])
        o.append(oo[ok] @ M.T + c)
        d.append(normalize(dd[ok] @ M.T))
        n = np.bincount(sub.image_index, minlength=len(sub.image_ids))
        for k, i in enumerate(sub.image_ids):
            if i not in poses or n[k] > poses[i][0]:
                poses[i] = (n[k], M @ R[k], M @ t[k] + c)
    ids = tuple(poses)
    return (np.concatenate(px), np.concatenate(o), np.concatenate(d), ids,
            np.array([poses[i][1] for i in ids]), np.array([poses[i][2] for i in ids]))
