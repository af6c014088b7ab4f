"""Complete generic calibration with many grids (spec §5.1–§5.3, §5.6).

Pipeline, each step recorded as a :class:`ChainStep` so the GUI can replay it:

1. **Pixel table** (spec §6): the grids' matches grouped at identical pixels (dense
   matches) or interpolated at the union of the feature pixels (sparse corners),
   :func:`core.calib.pixels.build_pixel_table`.
2. **Reference grid** (§5.1): the grid overlapping the most others (ties: the largest
   image area B_i, the convex hull of its matched pixels). The overlap matrix
   |B_i ∩ B_j| (pixels seen by both) and the suggestion are kept in ``info``.
3. **Linear initialisation** (§5.1): central — plane-based multi-grid solution over the
   reference and the grids overlapping it most (4–5 grids, as in the thesis);
   axial / non-central — the best-conditioned triple (reference + the pair, among the
   most overlapping grids, whose linear system has the clearest singular-value gap).
4. **Chaining** (§5.2–§5.3): repeatedly pose the unused grid with the largest overlap
   with the calibrated region against the known rays (generic pose, spec §7.3, refined
   by the ray–point cost), then refit every ray from all its posed points (through the
   centre / meeting the axis / free line). A pixel gets a ray as soon as it has 1
   (central) or 2 (axial, non-central) posed points.
5. **Bundle adjustment** (§5.5, :mod:`core.calib.bundle`): ray–point BA after the
   initialisation, after the chain has grown by half since the last one, and at the
   end; the final BA is weighted to pixels (first-order reprojection BA).
6. **Outliers** (``robust=True``): matches that disagree with their image neighbours are
   kept out of the linear start and the chaining (:func:`local_inconsistency`), poses
   are found by LO-RANSAC, the BA uses a robust loss, and at the end every observation
   is judged against the robust noise scale (:mod:`core.calib.outliers`): the outliers
   are dropped (wrongly suspected ones restored) and the BA re-run.

Slightly non-central cameras (§5.6): with ``kind="noncentral"`` (or ``"axial"``) and an
ill-conditioned linear system (nullity > 1 or no singular-value gap, which is what
central or nearly central data give), the recommended pipeline runs instead: central
initialisation → central chaining → the centre constraint dropped (each ray refit
to its points; for axial, an axis fitted to those lines) → non-central (axial) BA.
An axial / non-central linear start is first polished by a BA on its own grids. Beside
it, the central initialisation with the chaining against axial / non-central rays is
always run (a stereo pair chained on one centre can end in a wrong basin), the §5.6
pipeline too when both end with many observations flagged, and a later run is kept
only when clearly better (:func:`calibrate_generic`). A linear pushbroom, whose rays
meet two lines and which no linear solution of the thesis covers, starts from its
plane-based parametric fit (:mod:`core.calib.pushbroom`). ``init`` (cross-validation
folds) replaces the start and the chaining by the poses of a calibration on more grids.

Synopsis::

    cal = calibrate_generic(matches, "central", image_size=(w, h))
    cal.rms_px(); cal.steps; cal.info["reference"]

Mirror convention (planar targets only, spec §1): the camera is on the +z side of the
reference grid, or on its −z side with ``mirror=True`` (the whole solution reflected
through the reference grid's plane); stated in ``warnings``.

Manual side flips (central chaining with planar grids, spec §3.3 step 5, §13 row 7):
``flips`` lists grids that take the other solution after the automatic "same half-ray"
choice — the pose reflected through the centre O, R' = R·diag(−1, −1, 1), t' = 2O − t,
so each of its points moves to the other half-ray of its pixel's line. Flipping the
reference grid is flipping every other grid (the reference stays the frame).
"""
from __future__ import annotations

import time
from dataclasses import replace

import cv2
import numpy as np
from scipy.optimize import least_squares

from core.calib.bundle import (BundleError, RayProblem, RayState, bundle_adjust,
                               frame_of, reprojection_weights, residuals)
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.linear_base import MIRROR, MIRROR_NOTE, mirror_poses
from core.calib.outliers import THRESHOLD_K, robust_sigma
from core.calib.result import Calibration, ChainStep
from core.jobs import Reporter
from core.matches import MatchSet

KINDS = ("central", "axial", "noncentral")
MIN_COMMON = 20            # pixels common to the grids of a linear initialisation
MIN_POSE = {True: 8, False: 12}   # points on known rays needed to pose a planar / 3D grid
MAX_INIT_GRIDS = 5         # central multi-grid initialisation (thesis: 4–5 images)
TRIPLE_CANDIDATES = 4      # most-overlapping grids tried for the axial / non-central triple
GAP_ILL = 0.2              # smallest / second-smallest singular value above this: no gap
CHAIN_BA_GROWTH = 1.5      # bundle-adjust again once the chain has grown by this factor
MIN_OUTLIER_PX = 1e-3      # never call residuals below this an outlier (exact data)
POOR_INIT_PX = 5.0         # a non-central / axial start fitting worse than this falls back
SUSPECT_OUTLIERS = 0.05    # an axial / non-central run flagging more is re-run from central
SUSPECT_PENALTY = 1.5      # a suspect run's median error counts this much more among the starts
SIDE_FLIP = np.diag([-1.0, -1.0, 1.0])   # R·SIDE_FLIP: a planar grid point-reflected through 0
MIRROR_NOTE_NEG = ("planar grids only: mirror ambiguity resolved by the convention "
                   "'camera on the -z side of grid 0' (mirror option)")


class CalibrationError(ValueError):
    """The data cannot give a generic calibration (one-line reason)."""


# --- geometry of the table -----------------------------------------------------------------
def overlap_matrix(seen: np.ndarray) -> np.ndarray:
    """(K, K) int: number of pixels seen by both grids i and j (diagonal: by grid i)."""
    s = seen.astype(np.int64)
    return s @ s.T


def hull_areas(grids) -> np.ndarray:
    """(K,) image area (px²) of the convex hull of each grid's matched pixels."""
    out = np.zeros(len(grids))
    for k, (_, px, _) in enumerate(grids):
        if len(px) >= 3:
            out[k] = cv2.contourArea(cv2.convexHull(np.asarray(px, np.float32)))
    return out


def suggest_reference(overlap: np.ndarray, areas: np.ndarray, min_common: int = MIN_COMMON) -> int:
    """Index of the grid overlapping the most others (ties broken by the largest area)."""
    K = len(overlap)
    n_over = np.array([(np.delete(overlap[k], k) >= min_common).sum() for k in range(K)])
    tot = np.array([np.delete(overlap[k], k).sum() for k in range(K)])
    return int(np.lexsort((areas, tot, n_over))[-1])


def _ray_point_rms_per_grid(table, R, t, origins, directions, grids, seen=None) -> dict:
    """{image id: ray–point RMS (target units)} of the posed grids on the calibrated rays.

    seen: (K, P) bool observations to use (default ``table.seen``)."""
    out = {}
    has = np.isfinite(directions).all(axis=1)
    seen = table.seen if seen is None else seen
    for k in grids:
        m = seen[k] & has
        if not m.any():
            out[str(table.image_ids[k])] = float("nan")
            continue
        X = table.Q[k, m] @ R[k].T + t[k]
        y = X - origins[m]
        d = directions[m]
        perp = y - np.einsum("ij,ij->i", y, d)[:, None] * d
        out[str(table.image_ids[k])] = float(np.sqrt(np.mean(np.sum(perp ** 2, axis=1))))
    return out


# --- pose of one grid against fixed rays ---------------------------------------------------
def _pose_grid(origins, directions, points, kind, threshold=None):
    """Generic pose of one grid against known rays (spec §7.3), refined by the ray–point
    cost; with ``threshold`` (target units) robustly: LO-RANSAC, then a refinement on
    the inliers. Returns (R (3,3), t (3,))."""
    from core.calib.pose import pose_from_rays, pose_from_rays_ransac, refine_pose

    if threshold is None:
        return pose_from_rays(origins, directions, points, kind)
    R, t, inl = pose_from_rays_ransac(origins, directions, points, kind, threshold=threshold)
    R, t, _ = refine_pose(R, t, origins[inl], directions[inl], points[inl])
    return R, t


# --- linear initialisation -------------------------------------------------------------------
def _gap(s: np.ndarray) -> float:
    s = np.asarray(s, float)
    return float(s[-1] / s[-2]) if len(s) >= 2 and s[-2] > 0 else 1.0


def _ill_conditioned(res) -> bool:
    return res.nullity > 1 or _gap(res.singular_values) > GAP_ILL


def _linear_solver(kind: str, planar: bool):
    if kind == "central":
        from core.calib import linear_central as lc
        return lc.central_planar if planar else lc.central_3d
    if kind == "axial":
        from core.calib import linear_axial as la
        return la.axial_planar if planar else la.axial_3d
    from core.calib import linear_noncentral as ln
    return ln.noncentral_planar if planar else ln.noncentral_3d


def _central_group(overlap, ref, candidates) -> list[int]:
    """Reference + up to MAX_INIT_GRIDS-1 grids overlapping it most (≥ MIN_COMMON pixels)."""
    order = sorted((j for j in candidates if overlap[ref, j] >= MIN_COMMON),
                   key=lambda j: -overlap[ref, j])
    return [ref] + order[:MAX_INIT_GRIDS - 1]


def units_per_pixel(grids) -> float:
    """Median target-units-per-pixel scale of the matches (nearest-neighbour spacing ratio)."""
    from scipy.spatial import cKDTree

    ratios = []
    for _, px, X in grids:
        if len(px) < 4:
            continue
        dist, nb = cKDTree(px).query(px, k=2)
        dq = np.linalg.norm(X[nb[:, 1]] - X, axis=1)
        ok = dist[:, 1] > 0
        ratios.append(np.median(dq[ok] / dist[ok, 1]))
    return float(np.median(ratios)) if ratios else float("nan")


def _init_linear(table, kind, planar, ref, overlap, candidates, threshold=None):
    """Linear start → (group (list of grid indices), LinearResult, info dict)."""
    from core.calib.degeneracy import DegenerateConfiguration

    solver = _linear_solver(kind, planar)
    if kind == "central":
        group = _central_group(overlap, ref, candidates)
        need = 3 if planar else 2
        if len(group) < need:
            raise CalibrationError(
                f"central initialisation needs {need} grids sharing at least {MIN_COMMON} "
                f"pixels with the reference grid {table.image_ids[ref]}; found {len(group)}")
        if planar:
            res = solver([table.Q[k] for k in group], threshold=threshold)
        else:
            group = group[:2]
            res = solver(table.Q[group[0]], table.Q[group[1]])
        ok = np.isfinite(res.t).all(axis=1)
        group = [k for k, g in zip(group, ok) if g]
        return group, _keep_posed(res, ok), {
            "init_grids": [str(table.image_ids[k]) for k in group]}
    top = sorted((j for j in candidates if overlap[ref, j] >= MIN_COMMON),
                 key=lambda j: -overlap[ref, j])[:TRIPLE_CANDIDATES]
    best, errors = None, []
    for a in range(len(top)):
        for b in range(a + 1, len(top)):
            g = [ref, top[a], top[b]]
            if len(table.common(g)) < MIN_COMMON:
                continue
            try:
                res = solver(*[table.Q[k] for k in g])
            except DegenerateConfiguration as e:
                errors.append(str(e))
                continue
            score = (res.nullity, _gap(res.singular_values))
            if best is None or score < best[0]:
                best = (score, g, res)
    if best is None:
        reason = errors[0] if errors else (
            f"no two grids share {MIN_COMMON} pixels with the reference grid "
            f"{table.image_ids[ref]} and with each other")
        raise DegenerateConfiguration(f"{kind} initialisation: {reason}")
    _, g, res = best
    return g, res, {"init_grids": [str(table.image_ids[k]) for k in g],
                    "init_gap": _gap(res.singular_values)}


def _keep_posed(res, ok):
    """LinearResult restricted to the grids it posed."""
    return replace(res, R=res.R[ok], t=res.t[ok])


# --- axis from lines ----------------------------------------------------------------------
def _axis_candidates(A: np.ndarray) -> list[np.ndarray]:
    """Plücker 6-vectors (a; m_a) of lines nearly meeting all lines of the system A c = 0.

    The smallest right singular vector, and the lines (Klein quadric a·m_a = 0) in the
    span of the two smallest ones: with two axes (x-slit, pushbroom) the null space is
    2-dimensional and only its two Klein points are lines.
    """
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    out = [Vt[-1]]
    v1, v2 = Vt[-1], Vt[-2]

    def klein(u, w):
        return u[:3] @ w[3:] + w[:3] @ u[3:]

    # (cos θ v1 + sin θ v2) on the quadric: c11 cos² + 2 c12 cos sin + c22 sin² = 0
    c11, c22, c12 = klein(v1, v1) / 2, klein(v2, v2) / 2, klein(v1, v2) / 2
    for r in np.roots([c22, 2 * c12, c11]):
        if np.isreal(r):
            th = np.arctan(np.real(r))
            out.append(np.cos(th) * v1 + np.sin(th) * v2)
    return out


def fit_axis(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line meeting all the given lines as closely as possible (axial model).

    Linear in Plücker coordinates: the axis (a; m_a) meets line (d; m) when
    a·m + m_a·d = 0. Among the SVD candidates (:func:`_axis_candidates`), the finite
    line with the smallest algebraic residual per unit direction is kept, projected onto
    the Klein quadric, then refined by minimising the line–line distances.
    origins, directions: (N, 3). Returns (axis_point (3,) nearest to the origin,
    unit axis_dir (3,)).
    """
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    ctr = origins.mean(axis=0)
    o = origins - ctr
    m = np.cross(o, d)
    A = np.column_stack([m, d])
    best = None
    for v in _axis_candidates(A):
        na = np.linalg.norm(v[:3])
        if na < 1e-9:
            continue
        cost = np.linalg.norm(A @ v) / na
        if best is None or cost < best[0]:
            best = (cost, v)
    if best is None:
        raise CalibrationError("no finite axis meets the rays: the data are not axial")
    v = best[1]
    a = v[:3] / np.linalg.norm(v[:3])
    ma = v[3:] / np.linalg.norm(v[:3])
    ma = ma - (ma @ a) * a
    p0 = np.cross(a, ma)
    U = frame_of(a[None])[0]

    def line(x):
        p = p0 + x[0] * U[:, 0] + x[1] * U[:, 1]
        ax = U @ np.array([np.sin(x[3]), -np.sin(x[2]) * np.cos(x[3]),
                           np.cos(x[2]) * np.cos(x[3])])
        return p, ax

    def res(x):
        p, ax = line(x)
        n = np.cross(d, ax)
        nn = np.linalg.norm(n, axis=1)
        w = o - p
        return np.where(nn > 1e-9, np.einsum("ij,ij->i", w, n) / np.maximum(nn, 1e-9),
                        np.linalg.norm(np.cross(w, ax), axis=1))

    x = least_squares(res, np.zeros(4), method="trf").x
    p, ax = line(x)
    p = p + ctr
    p = p - (p @ ax) * ax
    return p, ax


# --- the state of a chain ---------------------------------------------------------------------
class _Chain:
    """Mutable working state of one calibration run (not exposed)."""

    def __init__(self, table, kind, planar, robust, rep):
        self.table, self.kind, self.planar, self.robust, self.rep = table, kind, planar, robust, rep
        self.table_seen = table.seen
        K, P = table.Q.shape[:2]
        self.R = np.full((K, 3, 3), np.nan)
        self.t = np.full((K, 3), np.nan)
        self.posed: list[int] = []
        self.center = None
        self.axis = None
        self.origins = np.full((P, 3), np.nan)
        self.directions = np.full((P, 3), np.nan)
        self.drop = np.zeros((K, P), bool)     # observations removed as outliers
        self.steps: list[ChainStep] = []
        self.last_ba_size = 0

    # rays ------------------------------------------------------------------------------
    def refit_rays(self, kind=None):
        from core.calib.rays import fit_rays

        kind = kind or self.kind
        tab = self._table_view()
        o, d, _ = fit_rays(tab, self.R, self.t, kind, center=self.center, axis=self.axis,
                           grids=self.posed)
        self.origins, self.directions = o, d

    def _table_view(self):
        if not self.drop.any():
            return self.table
        from core.calib.pixels import PixelTable

        Q = self.table.Q.copy()
        Q[self.drop] = np.nan
        return PixelTable(self.table.pixels, Q, self.table.interpolated, self.table.image_ids)

    def seen(self):
        return self.table_seen & ~self.drop

    # recording ------------------------------------------------------------------------
    def record(self, action, ids, message, reproj=None):
        rms = _ray_point_rms_per_grid(self.table, self.R, self.t, self.origins,
                                      self.directions, self.posed, self.seen())
        self.steps.append(ChainStep(
            len(self.steps), action, tuple(str(self.table.image_ids[k]) for k in ids),
            tuple(str(self.table.image_ids[k]) for k in self.posed), rms, reproj,
            int(np.isfinite(self.directions).all(axis=1).sum()), message))

    # bundle adjustment ------------------------------------------------------------------
    def problem(self, kind=None, weights=False, include_dropped=False):
        kind = kind or self.kind
        has = np.isfinite(self.directions).all(axis=1)
        seen = self.table_seen if include_dropped else self.seen()
        rays = np.flatnonzero(has)
        ray_of = np.full(len(has), -1)
        ray_of[rays] = np.arange(len(rays))
        ri, gi, Q, obs = [], [], [], []
        for slot, k in enumerate(self.posed):
            p = np.flatnonzero(seen[k] & has)
            ri.append(ray_of[p])
            gi.append(np.full(len(p), slot))
            Q.append(self.table.Q[k, p])
            obs.append(np.column_stack([np.full(len(p), k), p]))
        prob = RayProblem.build(kind, np.concatenate(ri), np.concatenate(gi),
                                np.concatenate(Q), len(rays), len(self.posed), 0)
        st = RayState(kind, self.origins[rays], self.directions[rays], self.R[self.posed],
                      self.t[self.posed], center=self.center,
                      axis_point=None if self.axis is None else self.axis[0],
                      axis_dir=None if self.axis is None else self.axis[1])
        if weights:
            prob = prob.with_weights(reprojection_weights(prob, st, self.table.pixels[rays]))
        return prob, st, rays, np.concatenate(obs)

    def adopt(self, st: RayState, rays):
        self.origins[:] = np.nan
        self.directions[:] = np.nan
        self.origins[rays] = st.origins
        self.directions[rays] = st.directions
        self.R[self.posed] = st.R
        self.t[self.posed] = st.t
        if st.kind == "central":
            self.center = np.asarray(st.center, float)
        if st.kind == "axial":
            self.axis = (np.asarray(st.axis_point, float), np.asarray(st.axis_dir, float))

    def bundle(self, kind=None, weights=False, loss="linear", f_scale=1.0, max_nfev=50):
        prob, st, rays, obs = self.problem(kind, weights)
        sol = bundle_adjust(prob, st, loss=loss, f_scale=f_scale, max_nfev=max_nfev,
                            cancel=self.rep.cancel)
        self.adopt(sol.state, rays)
        return sol, prob, rays, obs


# --- the public entry point ----------------------------------------------------------------------
def _grids_of(matches: MatchSet, exclude) -> list:
    excl = {str(e) for e in exclude}
    unknown = excl - set(matches.ids())
    if unknown:
        raise CalibrationError(f"cannot exclude unknown image(s): {', '.join(sorted(unknown))}")
    grids = []
    for im in matches.accepted():
        if im.image_id in excl:
            continue
        px, X = im.active()
        grids.append((im.image_id, px, X))
    return grids


def _robust_scale(prob, st):
    """Robust per-coordinate scale of the current (weighted) residuals."""
    r = residuals(prob, st)
    return robust_sigma(np.linalg.norm(r, axis=1))


def calibrate_generic(matches: MatchSet, kind: str, *, image_size=None, reference=None,
                      exclude=(), bundle: bool = True, robust: bool = True,
                      pixel_mode: str = "auto", flips: tuple[str, ...] = (),
                      mirror: bool = False, init: Calibration | None = None,
                      progress=None, cancel=None) -> Calibration:
    """Complete generic calibration of a match set (see the module docstring).

    Axial and non-central runs start from their linear solution — or, on planar grids
    where one pixel coordinate is affine in the target coordinates, first from the
    plane-based linear pushbroom (:mod:`core.calib.pushbroom`: its rays meet two lines,
    and no linear start of the thesis exists for it; a sound pushbroom run is kept).
    The central initialisation with the chaining against the requested kind's rays
    ("central-init") is always run too — a noisy linear start can fit its three grids
    and still lead the chain into a wrong basin, and a stereo pair chained on one
    centre (§5.6) can end in one — and the §5.6 pipeline when both are suspect (more
    than ``SUSPECT_OUTLIERS`` of the observations flagged) or failed. The first start
    is kept unless a later one's median reprojection error over all observations
    (× ``SUSPECT_PENALTY`` when suspect) is clearly smaller, with a warning naming them.

    matches: images (grids) with pixel ↔ target point matches; kind: "central",
    "axial" or "noncentral"; image_size: (w, h) px (default ``matches.image_size``);
    reference: image id of the reference grid (default: the suggested one); exclude:
    image ids left out (the GUI's "remove a grid and re-run"); bundle: run bundle
    adjustment (during the chain and at the end); robust: RANSAC poses, robust loss
    and outlier rejection; pixel_mode: "auto" | "exact" | "interpolate" (see
    :func:`core.calib.pixels.build_pixel_table`); flips: image ids whose side the user
    flips after the automatic same-half-ray choice (central chaining, planar grids;
    the flipped grids are in ``info["flipped"]``, the steps' messages and a warning);
    mirror: the mirror convention of planar data — False: camera on the +z side of the
    reference grid, True: on its −z side (all poses and rays reflected through the
    reference grid's plane); init: a calibration of the same kind on these grids and
    more (a cross-validation fold's full-data fit): its poses replace the linear start
    and the chaining, then the final bundle adjustment runs on these grids alone;
    progress(done, total, message), cancel: see core.jobs.
    Returns a :class:`Calibration` in the reference grid's frame ("grid:0"), with a
    :class:`core.models.GenericModel`. Raises CalibrationError (or
    core.calib.degeneracy.DegenerateConfiguration) with a one-line reason.
    """
    kw = dict(image_size=image_size, reference=reference, exclude=exclude, bundle=bundle,
              robust=robust, pixel_mode=pixel_mode, flips=flips, mirror=mirror,
              progress=progress, cancel=cancel)
    if init is not None:
        if flips or mirror:
            raise CalibrationError("a warm start keeps the sides and the mirror convention of "
                                   "its calibration: no flips or mirror with init")
        try:
            return _calibrate_once(matches, kind, "linear", warm=init, **kw)
        except CalibrationError:
            pass                       # the warm poses do not fit this subset: start afresh
    if kind == "central" or flips:
        return _calibrate_once(matches, kind, "linear", **kw)
    t0 = time.perf_counter()
    starts = ((["pushbroom"] if _looks_pushbroom(matches, exclude) else [])
              + ["linear", "central-init", "central"])
    tried, notes, error, fell_back = [], [], None, False
    for start in starts:
        if start == "central" and (fell_back or any(not bad for _, _, bad in tried)):
            continue                   # the linear start fell back to it, or one is sound
        try:
            cal = _calibrate_once(matches, kind, start, **kw)
        except (CalibrationError, DegenerateConfiguration) as e:
            notes.append((start, f"the {kind} {start} start failed ({e})"))
            error = e
            continue
        frac = cal.n_outliers() / max(1, _n_active(matches, exclude))
        tried.append((cal, start, frac > SUSPECT_OUTLIERS))
        if start == "linear":
            fell_back = cal.info.get("pipeline", "").startswith("central")
        if frac > SUSPECT_OUTLIERS:
            notes.append((start, f"the {kind} {start} start led to a poor calibration ({frac:.0%}"
                          f" of the observations flagged as outliers, median error "
                          f"{_median_error(cal):.3g} px)"))
        elif start == "pushbroom":
            break
    if not tried:
        raise error

    def score(c):
        return _median_error(c[0]) * (SUSPECT_PENALTY if c[2] else 1.0)

    best = tried[0]
    for c in tried[1:]:                # a later start must be clearly better
        if score(c) < 0.9 * score(best) - 1e-9:
            best = c
    cal, start, _ = best
    before = starts[:starts.index(start)]           # the starts passed over, in order
    kept = [n for st, n in notes if st in before]
    if best is not tried[0] and not any(st == tried[0][1] for st, _ in notes):
        kept.append(f"the {kind} {tried[0][1]} start gave a median error of "
                    f"{_median_error(tried[0][0]):.3g} px")
    if kept:
        kept.append(f"kept the {start} start (median error {_median_error(cal):.3g} px"
                    + (", spec §5.6)" if start == "central" else ")"))
    return replace(cal, warnings=tuple(cal.warnings) + tuple(kept),
                   time_s=time.perf_counter() - t0)


def _looks_pushbroom(matches: MatchSet, exclude) -> bool:
    """Planar grids on which one pixel coordinate is affine in the target coordinates:
    a linear pushbroom's track (:func:`core.calib.pushbroom.track_coordinate`)."""
    from core.calib.pushbroom import MIN_POINTS, track_coordinate

    grids = _grids_of(matches, exclude)
    if len(grids) < 3 or any(len(px) < MIN_POINTS or np.any(X[:, 2] != 0)
                             for _, px, X in grids):
        return False
    return track_coordinate(grids) is not None


def _n_active(matches: MatchSet, exclude) -> int:
    excl = {str(e) for e in exclude}
    return int(sum(im.active_mask.sum() for im in matches.accepted()
                   if str(im.image_id) not in excl))


def _median_error(cal: Calibration) -> float:
    """Median reprojection error (px) over all observations, outliers included; an
    observation without a prediction counts as infinitely wrong."""
    e = np.concatenate([np.linalg.norm(r, axis=1) for r in cal.residuals_px.values()])
    return float(np.median(np.where(np.isfinite(e), e, np.inf))) if len(e) else np.inf


def _calibrate_once(matches: MatchSet, kind: str, start: str, *, image_size, reference,
                    exclude, bundle, robust, pixel_mode, flips, mirror, progress,
                    cancel, warm=None) -> Calibration:
    """One run of the pipeline; start: "linear" (the kind's own linear solution, with
    the §5.6 fallback when it is ill-conditioned), "central" (the §5.6 pipeline),
    "central-init" (central initialisation, then the centre constraint dropped and the
    chaining done with ``kind`` rays) or "pushbroom" (:func:`_pushbroom_start`, every
    grid posed at once); warm: a Calibration of the same kind whose poses replace
    steps 3–4."""
    from core.calib.pixels import build_pixel_table

    t_start = time.perf_counter()
    if kind not in KINDS:
        raise CalibrationError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    size = image_size if image_size is not None else matches.image_size
    if size is None:
        raise CalibrationError("image_size is unknown: give it or set it on the match set")
    grids = _grids_of(matches, exclude)
    if len(grids) < 3:
        raise CalibrationError(f"generic calibration needs at least 3 grids, got {len(grids)}")
    rep = Reporter(progress, cancel, total=len(grids) + 4)
    table = build_pixel_table(grids, mode=pixel_mode)
    rep.step("pixel table")
    K = len(grids)
    planar = table.planar
    seen = table.seen
    overlap = overlap_matrix(seen)
    areas = hull_areas(grids)
    suggested = suggest_reference(overlap, areas)
    ids = [str(i) for i in table.image_ids]
    if reference is None:
        ref = suggested
    else:
        if str(reference) not in ids:
            raise CalibrationError(f"reference grid {reference!r} is not among the calibrated images")
        ref = ids.index(str(reference))
    warnings: list[str] = []
    info: dict = {"reference": ids[ref], "suggested_reference": ids[suggested],
                  "overlap": overlap, "overlap_ids": ids, "areas_px2": areas,
                  "planar": planar, "requested_kind": kind,
                  "pixel_mode": "interpolate" if table.interpolated.any() else "exact"}

    flip_ids = {str(f) for f in flips}
    unknown = flip_ids - set(matches.ids())
    if unknown:
        raise CalibrationError(f"cannot flip unknown image(s): {', '.join(sorted(unknown))}")
    if flip_ids and not planar:
        raise CalibrationError("side flips apply to planar grids only: a 3D target has no "
                               "per-grid side ambiguity")
    if mirror and not planar:
        raise CalibrationError("the mirror option applies to planar grids only: a 3D target "
                               "has no mirror ambiguity")
    flip_set = {k for k in range(K)            # flipping the reference = flipping the others
                if k != ref and ((ids[k] in flip_ids) != (ids[ref] in flip_ids))}
    info["flips_requested"] = sorted(flip_ids & set(ids))
    info["flipped"] = []
    ch = _Chain(table, kind, planar, robust, rep)
    if robust:                 # wrong matches kept out of the linear start (judged again later)
        ch.drop = _suspects(table, grids)
        info["n_suspects"] = int(ch.drop.sum())
    view = ch._table_view()
    excluded = tuple(sorted({str(e) for e in exclude}))
    if excluded:
        ch.steps.append(ChainStep(0, "remove", excluded, (), {}, None, 0,
                                  f"excluded by the user: {', '.join(excluded)}"))
    if warm is not None:            # a fold of a cross-validation: start from the full fit
        chain_kind = _warm_start(ch, warm, ref, kind)
        info["pipeline"] = f"warm start → {kind} bundle adjustment"
        ch.record("init", ch.posed, "warm start from the poses of a calibration on more data")
    elif start == "pushbroom":
        chain_kind = _pushbroom_start(ch, grids, ref, kind, info)
        info["pipeline"] = f"linear pushbroom start → {kind} bundle adjustment"
        ch.record("init", ch.posed, info["init_method"])
    else:
        # 1. linear initialisation (with the §5.6 fallback for ill-conditioned non-central/axial)
        chain_kind = kind
        candidates = [k for k in range(K) if k != ref]
        upp = units_per_pixel(grids)
        info["units_per_px"] = upp
        threshold = 3.0 * upp if robust and np.isfinite(upp) else None
        init = ill = None
        if start == "linear":
            init = _try_init(view, kind, planar, ref, overlap, candidates, warnings, info,
                             threshold)
            if init is not None and init[2]:
                init, ill = None, init
        if init is None:
            chain_kind = "central"
            try:
                init = _try_init(view, "central", planar, ref, overlap, candidates, warnings,
                                 info, threshold)
            except (CalibrationError, DegenerateConfiguration) as e:
                if ill is None:
                    raise
                warnings.append(f"the central initialisation failed too ({e}): using the "
                                f"ill-conditioned {kind} linear start")
                init, chain_kind = ill, kind
                info["verdict"] = kind
        group, lin, _ = init
        _start(ch, group, lin, chain_kind)
        if chain_kind != "central":
            _polish(ch)
        poor = _init_rms_px(ch, upp)
        if chain_kind != "central" and poor > POOR_INIT_PX:
            warnings.append(f"the {kind} linear initialisation fits its grids poorly (ray–point RMS "
                            f"≈ {poor:.3g} px): outliers or near-degenerate data; using the central "
                            f"initialisation and chaining, then {kind} bundle adjustment (spec §5.6)")
            init = _try_init(view, "central", planar, ref, overlap, candidates, warnings, info,
                             threshold)
            chain_kind = "central"
            group, lin, _ = init
            del ch.steps[1 if excluded else 0:]
            _start(ch, group, lin, chain_kind)
        info["pipeline"] = ("linear " + kind) if chain_kind == kind else \
            f"central init → central chaining → {kind} bundle adjustment (spec §5.6)"
        info["singular_values"] = np.asarray(lin.singular_values, float)
        info["nullity"] = int(lin.nullity)
        info["init_method"] = lin.method
        if kind != "central":   # judged after the polish / the final BA: the linear fit's is moot
            lin_warnings = [w for w in lin.warnings if "model poorly" not in w]
        else:
            lin_warnings = list(lin.warnings)
        warnings += [w for w in lin_warnings if w not in warnings]
        if flip_set and chain_kind != "central":
            raise CalibrationError(f"side flips apply to the central chaining; the {kind} linear "
                                   "initialisation has no per-grid side ambiguity")
        flipped = _flip_sides(ch, [k for k in group if k in flip_set], info)
        if flipped:
            ch.refit_rays()
        ch.record("init", group, f"{lin.method} on {len(group)} grids "
                  f"({len(table.common(group))} common pixels)" + flipped)
        if bundle:
            _chain_bundle(ch)
        if start == "central-init" and chain_kind == "central":
            _switch_kind(ch, kind)   # chain against the requested kind's rays from here on
            chain_kind = kind
            info["pipeline"] = f"central init → {kind} chaining → {kind} bundle adjustment"
            ch.record("bundle", [], f"centre constraint dropped after the initial grids: "
                      f"rays refit as {kind} lines")
            if bundle:
                _chain_bundle(ch)
        rep.total = rep.done + 1 + (K - len(group)) + 3
        rep.step("initialisation")

        # 2. chaining
        unposable: dict[int, str] = {}
        while True:
            rep.check()
            has = np.isfinite(ch.directions).all(axis=1)
            left = [k for k in range(K) if k not in ch.posed and k not in unposable]
            if not left:
                break
            seen = ch.seen()
            counts = np.array([(seen[k] & has).sum() for k in left])
            j = int(np.argmax(counts))
            k, n = left[j], int(counts[j])
            if n < MIN_POSE[planar]:
                for kk, nn in zip(left, counts):
                    unposable[kk] = (f"grid {ids[kk]} not posed: only {int(nn)} of its points "
                                     f"lie on calibrated rays (at least {MIN_POSE[planar]} needed)")
                break
            p = np.flatnonzero(seen[k] & has)
            try:
                Rk, tk = _pose_grid(ch.origins[p], ch.directions[p], view.Q[k, p], ch.kind,
                                    _pose_threshold(grids[k], robust))
            except ValueError as e:
                unposable[k] = f"grid {ids[k]} not posed: {e}"
                continue
            ch.R[k], ch.t[k] = Rk, tk
            ch.posed.append(k)
            flipped = ""
            if flip_set:                  # the pose follows the rays, which flips may have turned
                if not _on_automatic_side(ch, k, flip_set):
                    _flip_sides(ch, [k])
                flipped = _flip_sides(ch, [k] if k in flip_set else [], info)
            ch.refit_rays()
            ch.record("add", [k], f"posed on {n} known rays" + flipped)
            rep.step(f"grid {ids[k]}")
            if bundle and len(ch.posed) >= CHAIN_BA_GROWTH * ch.last_ba_size:
                _chain_bundle(ch)
        for k, why in unposable.items():
            ch.steps.append(ChainStep(len(ch.steps), "remove", (ids[k],),
                                      tuple(ids[j] for j in ch.posed), {}, None,
                                      int(np.isfinite(ch.directions).all(axis=1).sum()), why))
        warnings += list(unposable.values())

    # 3. switch to the requested kind (§5.6) and final bundle adjustment
    if chain_kind != kind:
        _switch_kind(ch, kind)
        ch.record("bundle", [], f"centre constraint dropped: rays refit as {kind} lines")
    rep.step("chaining")
    n_params = n_res = None
    if bundle:
        sol, prob = _final_bundle(ch, robust)
        n_params, n_res = sol.n_params, sol.n_residuals
    rep.step("bundle adjustment")
    if info["flipped"]:
        warnings.append("side forced by the user for grid(s) " + ", ".join(info["flipped"])
                        + ": their points are on the other half-ray of the automatic choice")
    if mirror:
        _mirror(ch)
        warnings[:] = [MIRROR_NOTE_NEG if w == MIRROR_NOTE else w for w in warnings]
        if MIRROR_NOTE_NEG not in warnings:
            warnings.append(MIRROR_NOTE_NEG)
    info["mirror"] = bool(mirror)
    cal = _assemble(ch, matches, grids, size, warnings, info, t_start, n_params, n_res)
    rep.done = rep.total - 1
    rep.step("residuals")
    return cal


def _flip_sides(ch: _Chain, grids, info=None) -> str:
    """Reflect the poses of ``grids`` (indices) through the centre (the other half-ray
    solution): R' = R·SIDE_FLIP, t' = 2O − t (the rays are not refit). With ``info``, the
    grids are added to ``info["flipped"]``. Returns the step-message suffix ("" if none)."""
    if not grids:
        return ""
    O = np.asarray(ch.center, float)
    for k in grids:
        ch.R[k] = ch.R[k] @ SIDE_FLIP
        ch.t[k] = 2.0 * O - ch.t[k]
    if info is None:
        return ""
    names = [str(ch.table.image_ids[k]) for k in grids]
    info["flipped"] += names
    return f"; side flipped by the user: {', '.join(names)}"


def _on_automatic_side(ch: _Chain, k: int, flip_set) -> bool:
    """Is the just-posed grid k on the half-rays of the other posed grids, the flipped
    ones taken back to their automatic side (the same-half-ray rule, spec §3.3 step 5)?"""
    O = np.asarray(ch.center, float)
    seen = ch.seen()
    p = np.flatnonzero(seen[k] & np.isfinite(ch.directions).all(axis=1))
    toward = np.zeros((len(p), 3))
    for j in ch.posed:
        m = seen[j, p]
        if j == k or not m.any():
            continue
        y = ch.table.Q[j, p[m]] @ ch.R[j].T + ch.t[j] - O
        toward[m] += -y if j in flip_set else y
    y = ch.table.Q[k, p] @ ch.R[k].T + ch.t[k] - O
    return float(np.einsum("ij,ij->", y, toward)) >= 0.0


def _mirror(ch: _Chain):
    """Reflect the whole solution through the reference grid's plane z = 0 (spec §1):
    R → M R M, t → M t, rays, centre and axis → M (·); the reference pose stays (I, 0)."""
    ch.R, ch.t = mirror_poses(ch.R, ch.t)
    ch.origins = ch.origins @ MIRROR
    ch.directions = ch.directions @ MIRROR
    if ch.center is not None:
        ch.center = np.asarray(ch.center, float) @ MIRROR
    if ch.axis is not None:
        ch.axis = (ch.axis[0] @ MIRROR, ch.axis[1] @ MIRROR)


def _suspects(table, grids) -> np.ndarray:
    """(K, P) bool: table observations at matches that disagree with their neighbours
    (:func:`core.calib.outliers.local_inconsistency`)."""
    from core.calib.outliers import local_inconsistency

    index = {tuple(p): i for i, p in enumerate(np.round(table.pixels, 6))}
    drop = np.zeros(table.Q.shape[:2], bool)
    for k, (_, px, X) in enumerate(grids):
        bad = local_inconsistency(px, X)
        if bad.any():
            p = [index.get(tuple(q), -1) for q in np.round(px[bad], 6)]
            p = np.array([i for i in p if i >= 0], np.int64)
            drop[k, p] = True
    return drop & table.seen


def _warm_start(ch: _Chain, warm: Calibration, ref: int, kind: str) -> str:
    """Set the chain to the poses of ``warm`` (a calibration of ``kind`` on a superset
    of the grids), re-expressed in the frame of the reference grid ``ref``; rays refit.
    Returns the chain kind. Raises CalibrationError when ``warm`` does not fit."""
    if warm.kind != kind:
        raise CalibrationError(f"warm start: a {warm.kind} calibration cannot start a {kind} one")
    ids = [str(i) for i in ch.table.image_ids]
    pose = {str(i): (R, t) for i, R, t in zip(warm.image_ids, warm.R, warm.t)}
    if ids[ref] not in pose or sum(i in pose for i in ids) < 3:
        raise CalibrationError("warm start: the calibration does not pose the reference "
                               "grid and two others")
    Rr, tr = pose[ids[ref]]
    ch.posed = [ref] + [k for k in range(len(ids)) if k != ref and ids[k] in pose]
    for k in ch.posed:
        R, t = pose[ids[k]]
        ch.R[k], ch.t[k] = Rr.T @ R, Rr.T @ (t - tr)
    ch.kind = kind
    m = warm.model
    if kind == "central":
        ch.center = Rr.T @ (np.asarray(m.center, float) - tr)
    if kind == "axial":
        ch.axis = (Rr.T @ (np.asarray(m.axis_point, float) - tr), Rr.T @ np.asarray(m.axis_dir, float))
    ch.refit_rays()
    return kind


def _pushbroom_start(ch: _Chain, grids, ref: int, kind: str, info: dict) -> str:
    """Pose every grid by the plane-based linear pushbroom (:mod:`core.calib.pushbroom`),
    in the reference grid's frame with the camera on its +z side; the axis is the
    trajectory; rays refit as ``kind`` lines. Returns the chain kind. Raises
    CalibrationError when the data are not a linear pushbroom."""
    from core.calib.pushbroom import calibrate_pushbroom

    if kind == "central":
        raise CalibrationError("a linear pushbroom has no centre: calibrate it as axial")
    try:
        pb = calibrate_pushbroom(grids)
    except DegenerateConfiguration as e:
        raise CalibrationError(str(e)) from None
    Rr, tr = pb.R[ref], pb.t[ref]
    ch.R[:] = np.einsum("ji,kjl->kil", Rr, pb.R)
    ch.t[:] = (pb.t - tr) @ Rr
    ch.posed = list(range(len(grids)))
    track = np.concatenate([px[:, pb.track] for _, px, _ in grids])
    ch.axis = (-tr @ Rr, pb.axis_dir @ Rr)
    ch.center = None
    ch.kind = kind
    if (float(np.median(track)) * pb.velocity - tr) @ Rr[:, 2] < 0:
        _mirror(ch)                  # the camera (mid-track) on the +z side of the reference
    if kind != "axial":
        ch.axis = None
    ch.refit_rays()
    info.update(init_method=(f"linear pushbroom on {len(grids)} grids (track along "
                             f"{'uv'[pb.track]}, fy {pb.fy:.4g} px, cy {pb.cy:.4g} px, "
                             f"fit {pb.spread_px:.3g} px)"),
                pushbroom={"track": "uv"[pb.track], "fy": pb.fy, "cy": pb.cy,
                           "velocity": pb.velocity.tolist(), "spread_px": pb.spread_px},
                verdict=kind)
    return kind


def _start(ch, group, lin, chain_kind):
    """Set the chain to a linear initialisation: poses of its grids, centre / axis, rays."""
    ch.kind = chain_kind
    ch.R[:] = np.nan
    ch.t[:] = np.nan
    for slot, k in enumerate(group):
        ch.R[k], ch.t[k] = lin.R[slot], lin.t[slot]
    ch.posed = list(group)
    ch.center = None if lin.center is None else np.asarray(lin.center, float)
    ch.axis = None
    if lin.axis_point is not None:
        ch.axis = (np.asarray(lin.axis_point, float), np.asarray(lin.axis_dir, float))
    ch.refit_rays()


def _polish(ch: _Chain):
    """Ray–point bundle adjustment of the initial grids alone, before their fit is judged:
    a noisy axial / non-central linear start is often biased but inside the basin."""
    try:
        ch.bundle(max_nfev=30)
    except BundleError:
        return
    ch.refit_rays()


def _init_rms_px(ch, upp) -> float:
    """Largest per-grid ray–point RMS of the initial grids, in pixel equivalents."""
    rms = _ray_point_rms_per_grid(ch.table, ch.R, ch.t, ch.origins, ch.directions,
                                  ch.posed, ch.seen())
    worst = max((v for v in rms.values() if np.isfinite(v)), default=np.inf)
    return float(worst / upp) if np.isfinite(upp) and upp > 0 else float(worst)


def _pose_threshold(grid, robust):
    """RANSAC inlier distance for posing a grid: 3 px at the grid's own scale."""
    if not robust:
        return None
    upp = units_per_pixel([grid])
    return 3.0 * upp if np.isfinite(upp) and upp > 0 else None


def _try_init(table, kind, planar, ref, overlap, candidates, warnings, info, threshold):
    """Linear initialisation → (group, LinearResult, ill_conditioned), or None when it is
    degenerate for a non-central or axial request; the caller falls back to central
    when it is None or ill-conditioned (and back to the ill-conditioned one when the
    central initialisation fails too)."""
    from core.calib.degeneracy import DegenerateConfiguration

    try:
        group, res, extra = _init_linear(table, kind, planar, ref, overlap, candidates,
                                         threshold)
    except DegenerateConfiguration as e:
        if kind == "central":
            raise
        warnings.append(f"{kind} linear initialisation failed ({e}); using the central "
                        f"initialisation and pose chaining, then the {kind} bundle adjustment")
        info["init_error"] = str(e)
        return None
    info.update(extra)
    if kind != "central" and _ill_conditioned(res):
        info[f"{kind}_singular_values"] = np.asarray(res.singular_values, float)
        info[f"{kind}_nullity"] = int(res.nullity)
        warnings.append(
            f"the {kind} linear system is ill-conditioned (nullity {res.nullity}, smallest/"
            f"second singular value {_gap(res.singular_values):.2g}): data look central or "
            f"nearly central; using central initialisation and chaining, then {kind} "
            "bundle adjustment (spec §5.6)")
        info["verdict"] = "near-central"
        return group, res, True
    if kind != "central":
        info["verdict"] = kind
    return group, res, False


def _chain_bundle(ch: _Chain):
    if len(ch.posed) < 2:
        return
    loss, fs = "linear", 1.0
    prob, st, _, _ = ch.problem()
    try:
        if ch.robust:
            s = _robust_scale(prob, st)
            if np.isfinite(s) and s > 0:
                loss, fs = "soft_l1", 3.0 * s
        sol, _, _, _ = ch.bundle(loss=loss, f_scale=fs, max_nfev=30)
    except BundleError as e:
        ch.steps.append(ChainStep(len(ch.steps), "bundle", (), tuple(
            str(ch.table.image_ids[k]) for k in ch.posed), {}, None, 0,
            f"bundle adjustment skipped: {e}"))
        return
    ch.refit_rays()
    ch.last_ba_size = len(ch.posed)
    ch.record("bundle", [], f"ray–point bundle adjustment on {len(ch.posed)} grids "
              f"({sol.nfev} evaluations)")


def _switch_kind(ch: _Chain, kind: str):
    """Drop the centre constraint (spec §5.6 step 3): lines refit, axis fitted for axial."""
    from core.calib.rays import closest_point_to_lines

    ch.kind = "noncentral"
    ch.center = None
    ch.refit_rays("noncentral")
    if kind == "axial":
        has = np.isfinite(ch.directions).all(axis=1)
        ap, ad = fit_axis(ch.origins[has], ch.directions[has])
        ch.axis = (ap, ad)
        ch.kind = "axial"
        ch.refit_rays("axial")
    else:
        has = np.isfinite(ch.directions).all(axis=1)
        c = closest_point_to_lines(ch.origins[has], ch.directions[has])
        if np.all(np.isfinite(c)):
            ch.refit_rays("noncentral")


def _final_bundle(ch: _Chain, robust: bool):
    """Ray–point BA, then the reprojection-weighted BA (residuals in pixels).

    With ``robust``: each round solves with the soft-L1 loss (scale 2σ̂), re-evaluates
    every observation, the removed ones included, against the new solution, and sets the
    outliers to those beyond THRESHOLD_K·σ̂ (σ̂ from the inliers' residual lengths), so a
    wrongly removed observation comes back; it stops when the set no longer changes
    (at most 4 rounds). The last solve always uses the plain quadratic loss.
    """
    loss, fs = "linear", 1.0
    if robust:
        p0, st0, _, _ = ch.problem()
        s0 = _robust_scale(p0, st0)
        if np.isfinite(s0) and s0 > 0:
            loss, fs = "soft_l1", 3.0 * s0
    ch.bundle(loss=loss, f_scale=fs, max_nfev=50)
    ch.record("bundle", [], "ray–point bundle adjustment (all grids)")
    if robust:
        for _round in range(4):
            p2, st2, _, _ = ch.problem(weights=True)
            s = _robust_scale(p2, st2)
            ch.bundle(weights=True, loss="soft_l1", f_scale=max(2.0 * s, 1e-12), max_nfev=50)
            pa, sta, _, obs_all = ch.problem(weights=True, include_dropped=True)
            inl = ~ch.drop[obs_all[:, 0], obs_all[:, 1]]
            e = _studentized(np.linalg.norm(residuals(pa, sta), axis=1), obs_all[:, 1], inl,
                             ch.kind)
            s = robust_sigma(e[inl])
            bad = np.isfinite(e) & (e > max(THRESHOLD_K * s, MIN_OUTLIER_PX))
            new = ch.drop.copy()                 # observations without a ray stay out
            new[obs_all[:, 0], obs_all[:, 1]] = bad
            if np.array_equal(new, ch.drop):
                break
            n_in, n_out = int((~new & ch.drop).sum()), int((new & ~ch.drop).sum())
            ch.drop = new
            ch.refit_rays()
            ch.record("outliers", [], f"{int(bad.sum())} observations beyond "
                      f"{THRESHOLD_K:.2f}·σ̂ (σ̂ = {s:.3g} px): {n_out} removed, "
                      f"{n_in} restored")
    for _round in range(2):
        sol, prob, rays, obs = ch.bundle(weights=True, max_nfev=50)
    e = np.linalg.norm(sol.residuals, axis=1)
    ch.record("bundle", [], f"reprojection-weighted bundle adjustment ({sol.nfev} evaluations)",
              reproj=float(np.sqrt(np.mean(e ** 2))))
    return sol, prob


RAY_DOF = {"central": 2, "axial": 3, "noncentral": 4}


def _studentized(e: np.ndarray, pixel: np.ndarray, inlier: np.ndarray, kind: str) -> np.ndarray:
    """Studentized residual lengths (M,): a ray fitted to few points pulls them in, so their
    raw residuals understate the noise and a fixed k·σ̂ threshold flagged clean points of
    non-central fits. With h = the ray's dof / (2 m), m the inlier observations of its
    pixel (``pixel`` (M,) indices), an inlier's length is divided by √(1 − h) and a dropped
    one's (judged against a ray fitted without it) by √(1 + h). An inlier whose ray has no
    redundancy (h ≥ 1: a non-central ray on two points) gets NaN: it cannot be judged."""
    m = np.bincount(pixel[inlier], minlength=int(pixel.max()) + 1 if len(pixel) else 0)[pixel]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = RAY_DOF[kind] / (2.0 * m)
        return np.where(inlier, np.where(h < 1.0, e / np.sqrt(np.clip(1.0 - h, 1e-12, None)),
                                         np.nan), e / np.sqrt(1.0 + h))


# --- result assembly ---------------------------------------------------------------------------
def _assemble(ch: _Chain, matches, grids, size, warnings, info, t_start, n_params, n_res):
    from core.models import GenericModel
    from core.models.generic import search_project

    table = ch.table
    has = np.isfinite(ch.directions).all(axis=1)
    if has.sum() < 3:
        raise CalibrationError(f"only {int(has.sum())} pixels received rays")
    kw = {}
    if ch.kind == "central":
        kw["center"] = ch.center
    if ch.kind == "axial":
        kw["axis_point"], kw["axis_dir"] = ch.axis
    model = GenericModel(pixels=table.pixels[has], origins=ch.origins[has],
                         directions=ch.directions[has], kind=ch.kind, image_size=tuple(size), **kw)
    pix_index = {tuple(p): i for i, p in enumerate(np.round(table.pixels, 6))}
    ids = [str(i) for i in table.image_ids]
    residuals_px, ray_point, outliers, used = {}, {}, {}, {}
    todo = []                                   # (image id, rows, mapped points, pixels)
    for k in ch.posed:
        iid = ids[k]
        im = matches[iid]
        N = len(im)
        rp = np.full(N, np.nan)
        out = np.zeros(N, bool)
        p_idx = np.array([pix_index.get(tuple(q), -1) for q in np.round(im.pixels, 6)],
                         np.int64).reshape(-1)
        on = p_idx >= 0
        on[on] = has[p_idx[on]]                  # the observation's pixel has its own ray
        X = im.points @ ch.R[k].T + ch.t[k]
        if on.any():
            o = ch.origins[p_idx[on]]
            d = ch.directions[p_idx[on]]
            y = X[on] - o
            rp[on] = np.linalg.norm(y - np.einsum("ij,ij->i", y, d)[:, None] * d, axis=1)
            todo.append((iid, np.flatnonzero(on), X[on], im.pixels[on]))
        act = im.active_mask
        out[on] = ch.drop[k, p_idx[on]] & act[on]
        residuals_px[iid] = np.full((N, 2), np.nan)
        ray_point[iid] = rp
        outliers[iid] = out
        used[iid] = act & on & ~out
    if todo:                                    # one projection search for every image
        X = np.concatenate([t[2] for t in todo])
        px = np.concatenate([t[3] for t in todo])
        r = search_project(model.unproject, X, px, tol=1e-6) - px
        start = 0
        for iid, rows, _, _ in todo:
            residuals_px[iid][rows] = r[start:start + len(rows)]
            start += len(rows)
    if ch.kind != "central":
        single = int((ch.seen()[ch.posed].sum(axis=0) == 1).sum())
        if single:
            warnings.append(f"{single} pixels are seen by a single grid: too few grid points "
                            f"per ray for the {ch.kind} model, they get no ray")
    warnings += _trust_warnings(ch, info)
    lost = sum(int((used[i] & ~np.isfinite(residuals_px[i]).all(axis=1)).sum()) for i in used)
    info["n_not_projected"] = lost
    info["n_rays"] = int(has.sum())
    info["n_params"] = n_params
    info["n_residuals"] = n_res
    info["chain_order"] = [ids[k] for k in ch.posed]
    info["kind"] = ch.kind
    order = list(ch.posed)
    return Calibration(
        model=model, frame="grid:0", image_ids=tuple(ids[k] for k in order),
        R=ch.R[order].copy(), t=ch.t[order].copy(), residuals_px=residuals_px,
        ray_point=ray_point, outliers=outliers, steps=tuple(ch.steps),
        warnings=tuple(dict.fromkeys(warnings)), time_s=time.perf_counter() - t_start,
        info=info, used=used)


def _trust_warnings(ch: _Chain, info: dict) -> list[str]:
    """Spec §10.4 warnings 3, 4 and 11 on the final chain; the flagged pixels go to
    ``info`` (``fixed_line_pixels``, ``short_spread_pixels``, ``minimal_ray_pixels``)."""
    from core.calib import diagnostics as dg
    from core.calib.rays import posed_points

    out, ids, px = [], [str(i) for i in ch.table.image_ids], ch.table.pixels
    if ch.planar and len(ch.posed) >= 2:
        pairs, fl = dg.fixed_line_pairs(ch.R[ch.posed], ch.t[ch.posed], ch.table.Q[ch.posed],
                                        [ids[k] for k in ch.posed])
        if pairs:
            names = ", ".join(f"{a}–{b}" for a, b in pairs[:3]) + (" …" if len(pairs) > 3 else "")
            out.append(f"grid pair(s) {names} differ by a rotation about a line in the grid "
                       f"plane: the {int(fl.sum())} pixels that see that line get no "
                       "constraint from them")
            info["fixed_line_pixels"] = px[fl]
    X = posed_points(ch._table_view(), ch.R, ch.t, ch.posed)
    short = dg.short_spread_rays(X, ch.origins, ch.directions)
    n_rays = int(np.isfinite(ch.directions).all(axis=1).sum())
    w = dg.spread_warning(short, n_rays, ch.kind)
    if w:
        out.append(w)
        info["short_spread_pixels"] = px[short]
    minimal, w = dg.minimal_rays(np.isfinite(X).all(axis=-1).sum(axis=1), ch.kind)
    if w:
        out.append(w)
        info["minimal_ray_pixels"] = px[minimal]
    return out


def bundle_problem(cal: Calibration, matches: MatchSet, weights: bool = True):
    """The final bundle-adjustment problem of a generic calibration, rebuilt for analysis.

    Observations are the used (inlier) observations whose pixel is a calibrated pixel of
    ``cal.model``; the state is the model's rays and the calibration's poses (reference
    grid first, fixed). weights: reprojection weights (residuals in pixels).
    Returns (RayProblem, RayState, ray_pixels (n_rays, 2)), ready for
    :func:`core.calib.bundle.jacobian` / :func:`core.calib.bundle.covariance`.
    """
    m = cal.model
    index = {tuple(p): i for i, p in enumerate(np.round(np.asarray(m.pixels), 6))}
    ri, gi, Q = [], [], []
    for slot, iid in enumerate(cal.image_ids):
        im = matches[iid]
        r = np.array([index.get(tuple(p), -1) for p in np.round(im.pixels, 6)], np.int64)
        ok = (r >= 0) & np.asarray(cal.used.get(iid, im.active_mask), bool)
        ri.append(r[ok])
        gi.append(np.full(int(ok.sum()), slot))
        Q.append(im.points[ok])
    kind = m.kind
    prob = RayProblem.build(kind, np.concatenate(ri), np.concatenate(gi), np.concatenate(Q),
                            len(m.pixels), len(cal.image_ids), 0)
    st = RayState(kind, np.asarray(m.origins, float), np.asarray(m.directions, float),
                  np.asarray(cal.R, float), np.asarray(cal.t, float),
                  center=None if m.center is None else np.asarray(m.center, float),
                  axis_point=None if m.axis_point is None else np.asarray(m.axis_point, float),
                  axis_dir=None if m.axis_dir is None else np.asarray(m.axis_dir, float))
    if weights:
        prob = prob.with_weights(reprojection_weights(prob, st, np.asarray(m.pixels, float)))
    return prob, st, np.asarray(m.pixels, float)
