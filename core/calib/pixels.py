"""Matching target points to common pixels (docs/algorithms.md §6).

The linear solutions need, for one pixel, the target point it sees on each of
several grids. Dense matches (coded patterns, structured light, the
correspondences CSV) give those directly: identical pixels are grouped
("exact"). Sparse features (chessboard corners, dots) never fall on the same
pixel in two images, so each grid's target coordinates are interpolated at the
other grids' feature pixels by the homography of its 4 nearest features with no
3 collinear ("interpolate"), only inside the grid's covered region B_k.

Synopsis::

    table = build_pixel_table([(image_id, pixels (N,2), points (N,3)), ...])
    table.Q[k, p]            # target coordinates grid k shows at pixel p (NaN if unseen)
    ps = table.common([0, 1, 2])          # pixels seen by grids 0, 1 and 2
    Q0, Q1, Q2 = table.Q[[0, 1, 2]][:, ps]

Conventions: pixels (u, v), origin at the centre of the top-left pixel; target
coordinates in target units (Z = 0 for planar targets).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from core.calib.errors import CalibrationError
from core.jobs import Reporter

MODES = ("auto", "exact", "interpolate")


@dataclass(frozen=True)
class PixelTable:
    """Per-pixel target points of K grids at P pixels.

    pixels: (P, 2) float (u, v) px; Q: (K, P, 3) target coordinates of the point
    grid k shows at pixel p, NaN where not seen; interpolated: (K, P) bool, True
    where Q[k, p] was interpolated rather than observed; image_ids: (K,) str.
    """

    pixels: np.ndarray
    Q: np.ndarray
    interpolated: np.ndarray
    image_ids: np.ndarray

    @property
    def seen(self) -> np.ndarray:
        """(K, P) bool: grid k has a target point at pixel p."""
        return np.isfinite(self.Q).all(axis=-1)

    def common(self, ks) -> np.ndarray:
        """(P',) indices of the pixels seen by every grid in ks (indices into image_ids)."""
        return np.flatnonzero(self.seen[list(ks)].all(axis=0))

    def index(self, image_id: str) -> int:
        """Position of ``image_id`` in ``image_ids``."""
        hits = np.flatnonzero(self.image_ids == image_id)
        if not len(hits):
            raise KeyError(image_id)
        return int(hits[0])

    @property
    def planar(self) -> bool:
        """True when every seen target point has Z = 0."""
        z = self.Q[..., 2][self.seen]
        return bool(np.all(np.abs(z) <= 1e-12 * (1.0 + np.abs(self.Q[self.seen]).max(initial=0))))


def _exact(grids, decimals: int):
    keys = [np.round(np.asarray(px, float), decimals) for _, px, _ in grids]
    allpx = np.unique(np.concatenate(keys), axis=0) if keys else np.zeros((0, 2))
    K, P = len(grids), len(allpx)
    Q = np.full((K, P, 3), np.nan)
    lookup = {tuple(p): i for i, p in enumerate(allpx)}
    for k, ((_, _, pts), key) in enumerate(zip(grids, keys)):
        idx = np.fromiter((lookup[tuple(p)] for p in key), int, len(key))
        pts = np.asarray(pts, float)
        # the first observation of a pixel wins (one pixel sees one point of a grid)
        first = np.unique(idx, return_index=True)[1]
        Q[k, idx[first]] = pts[first]
    return allpx, Q


def coincident_fraction(grids, decimals: int = 6) -> float:
    """Fraction of the feature pixels of grids 1.. that coincide with a pixel of another grid."""
    if len(grids) < 2:
        return 1.0
    keys = [set(map(tuple, np.round(np.asarray(px, float), decimals))) for _, px, _ in grids]
    hit = tot = 0
    for k in range(len(keys)):
        others = set().union(*(keys[j] for j in range(len(keys)) if j != k))
        hit += len(keys[k] & others)
        tot += len(keys[k])
    return hit / max(tot, 1)


def _choose_four(px_nb: np.ndarray, q_nb: np.ndarray, rel_tol: float) -> np.ndarray:
    """Greedy choice, per query, of the 4 nearest neighbours with no 3 collinear.

    px_nb: (N, M, 2) neighbour pixels in distance order; q_nb: (N, M, 2) their
    target coordinates (collinearity is tested there, where grid rows are exactly
    straight). Returns (N, 4) neighbour positions into M, -1 where fewer than 4 fit.
    """
    N, M, _ = px_nb.shape
    chosen = np.full((N, 4), -1)
    count = np.zeros(N, int)
    span = np.ptp(q_nb.reshape(N, -1, 2), axis=1).max(axis=1) + 1e-300
    ar = np.arange(N)
    for m in range(M):
        cand = q_nb[:, m]
        ok = (count < 4) & np.isfinite(cand).all(1)
        for i in range(4):
            for j in range(i + 1, 4):
                have = (count > j)
                ci = q_nb[ar, np.maximum(chosen[:, i], 0)]
                cj = q_nb[ar, np.maximum(chosen[:, j], 0)]
                area = np.abs((ci[:, 0] - cand[:, 0]) * (cj[:, 1] - cand[:, 1])
                              - (ci[:, 1] - cand[:, 1]) * (cj[:, 0] - cand[:, 0]))
                ok &= ~have | (area > rel_tol * span ** 2)
        sel = np.flatnonzero(ok)
        chosen[sel, count[sel]] = m
        count[sel] += 1
    chosen[count < 4] = -1
    return chosen


def _homographies(src: np.ndarray, dst: np.ndarray):
    """Homographies of 4 point pairs src (N,4,2) → dst (N,4,2), per query.

    Solved as an 8×8 linear system per query in coordinates centred and scaled on
    the 4 points (normalised DLT with h33 = 1). Returns a function mapping points
    (N, M, 2) → (N, M, 2) (NaN for singular configurations).
    """
    cs = src.mean(1, keepdims=True)
    ss = np.sqrt(np.mean(np.sum((src - cs) ** 2, -1), 1))[:, None, None] + 1e-300
    cd = dst.mean(1, keepdims=True)
    sd = np.sqrt(np.mean(np.sum((dst - cd) ** 2, -1), 1))[:, None, None] + 1e-300
    s = (src - cs) / ss
    d = (dst - cd) / sd
    N = len(s)
    A = np.zeros((N, 8, 8))
    b = np.zeros((N, 8))
    x1, y1, x2, y2 = s[..., 0], s[..., 1], d[..., 0], d[..., 1]
    A[:, 0::2, 0], A[:, 0::2, 1], A[:, 0::2, 2] = x1, y1, 1
    A[:, 0::2, 6], A[:, 0::2, 7] = -x1 * x2, -y1 * x2
    A[:, 1::2, 3], A[:, 1::2, 4], A[:, 1::2, 5] = x1, y1, 1
    A[:, 1::2, 6], A[:, 1::2, 7] = -x1 * y2, -y1 * y2
    b[:, 0::2], b[:, 1::2] = x2, y2
    H = np.full((N, 3, 3), np.nan)
    good = np.abs(np.linalg.det(A)) > 1e-12
    if good.any():
        h = np.linalg.solve(A[good], b[good][..., None])[..., 0]
        H[good] = np.concatenate([h, np.ones((len(h), 1))], 1).reshape(-1, 3, 3)

    def apply(x):
        xs = (x - cs) / ss
        xh = np.einsum("nij,nmj->nmi", H, np.concatenate([xs, np.ones(xs.shape[:2] + (1,))], -1))
        return xh[..., :2] / xh[..., 2:] * sd + cd
    return apply


def _quadratic_basis(x: np.ndarray) -> np.ndarray:
    """(…, 6) monomials 1, x, y, x², xy, y² of points (…, 2)."""
    u, v = x[..., 0], x[..., 1]
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], -1)


def interpolate_grid(pixels: np.ndarray, points: np.ndarray, query: np.ndarray,
                     margin: float | None = None, neighbours: int = 10, order: int = 2,
                     max_misfit: float = 0.5) -> np.ndarray:
    """Target coordinates of one planar grid at query pixels (docs/algorithms.md §6).

    pixels (N, 2) / points (N, 3): the grid's features; query (Q, 2) px.
    Each query inside B_k — the convex hull of the features shrunk by ``margin`` px
    (default: half the median feature spacing) — gets the image of the homography
    of its 4 nearest features with no 3 collinear (docs/algorithms.md §6). order=2 adds a
    quadratic correction fitted to the homography's misfit at the ``neighbours``
    nearest features (a smooth local warp, exact where the map is a homography;
    it lowers the error of distorting lenses several times); order=1 is the plain
    4-point homography. A query whose 4-point homography misfits its neighbours
    by more than ``max_misfit`` grid pitches (an image discontinuity, e.g. the
    border between the tiles of a camera rig) is left undefined, as is a query
    outside the convex hull of its neighbours or farther than 2.5 feature
    spacings from its 4 features (no extrapolation, no bridging of gaps).
    Returns (Q, 3) with Z = 0, NaN outside B_k or where the local model fails.
    """
    px = np.asarray(pixels, float)
    pts = np.asarray(points, float)
    query = np.asarray(query, float)
    out = np.full((len(query), 3), np.nan)
    if len(px) < max(4, neighbours if order == 2 else 4) or len(query) == 0:
        return out
    tree = cKDTree(px)
    dnn = tree.query(px, k=2)[0][:, 1]
    if margin is None:
        margin = 0.5 * float(np.median(dnn))
    uq = np.unique(pts[:, :2], axis=0)              # a rig may show one point at several pixels
    pitch = float(np.median(cKDTree(uq).query(uq, k=2)[0][:, 1])) if len(uq) > 1 else 1.0
    hull = cv2.convexHull(px.astype(np.float32))
    inside = np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), True) >= margin
                       for u, v in query])
    if not inside.any():
        return out
    qi = np.flatnonzero(inside)
    k = min(neighbours, len(px))
    _, nb = tree.query(query[qi], k=k)
    nb = nb.reshape(len(qi), k)
    four = _choose_four(px[nb], pts[nb][..., :2], 1e-6)
    ok = (four >= 0).all(1)
    rows = np.flatnonzero(ok)
    nb = nb[rows]
    sel = np.take_along_axis(nb, four[rows], axis=1)
    H = _homographies(px[sel], pts[sel][..., :2])
    xq = query[qi[rows]][:, None, :]
    est = H(xq)[:, 0]
    pred = H(px[nb])                                          # (n, k, 2) at the neighbours
    miss = pts[nb][..., :2] - pred
    # an image discontinuity (rig tiles, mirror borders) breaks the local homography
    continuous = np.sqrt(np.mean(np.sum(miss ** 2, -1), 1)) <= max_misfit * pitch
    if order == 2:
        scale = np.sqrt(np.mean((px[nb] - xq) ** 2, 1))[:, None, :] + 1e-300   # per axis
        B = _quadratic_basis((px[nb] - xq) / scale)           # (n, k, 6)
        G = np.einsum("nki,nkj->nij", B, B) + 1e-12 * np.eye(6)
        coef = np.linalg.solve(G, np.einsum("nki,nkj->nij", B, miss))   # (n, 6, 2)
        # the basis at the query is e0; a correction larger than the homography's own
        # misfit at the neighbours is an unreliable extrapolation and is not applied
        corr = coef[:, 0, :]
        small = np.linalg.norm(corr, axis=1) <= np.sqrt(np.mean(np.sum(miss ** 2, -1), 1))
        est = est + np.where(small[:, None], corr, 0.0)
    # interpolation only: the query lies inside its neighbours' convex hull (their
    # directions leave no angular gap ≥ 180°) and close to its 4 features (≤ 2.5 local
    # feature spacings), so that no gap between image regions is bridged
    rel = px[nb] - xq
    ang = np.sort(np.arctan2(rel[..., 1], rel[..., 0]), axis=1)
    gaps = np.diff(np.concatenate([ang, ang[:, :1] + 2 * np.pi], 1), axis=1)
    enclosed = gaps.max(1) < np.pi
    near = (np.linalg.norm(px[sel] - xq, axis=-1) <= 2.5 * np.median(dnn[sel], 1)[:, None]).all(1)
    good = np.isfinite(est).all(1) & continuous & enclosed & near
    out[qi[rows[good]], :2] = est[good]
    out[qi[rows[good]], 2] = 0.0
    return out


def build_pixel_table(grids, mode: str = "auto", decimals: int = 6,
                      margin: float | None = None, order: int = 2, progress=None,
                      cancel=None) -> PixelTable:
    """Group or interpolate the grids' matches into per-pixel target points.

    grids: list of (image_id, pixels (N_k, 2), points (N_k, 3)) per grid (one image).
    mode: "exact" groups identical pixels (rounded to ``decimals``); "interpolate"
    (planar targets only) puts every grid's target coordinates, interpolated by
    local homographies, at the union of all feature pixels, inside each grid's
    region B_k (see :func:`interpolate_grid`, ``margin`` in px, ``order`` 1 for the
    plain 4-point homography, 2 with the quadratic correction); "auto" is "exact"
    when at least half of the feature pixels coincide across grids, else
    "interpolate". progress/cancel: see core.jobs (one step per grid).
    Returns a PixelTable with the grids in the given order.
    """
    if mode not in MODES:
        raise CalibrationError(f"unknown pixel-table mode {mode!r} (one of {', '.join(MODES)})")
    ids = np.array([str(g[0]) for g in grids])
    if mode == "auto":
        mode = "exact" if coincident_fraction(grids, decimals) >= 0.5 else "interpolate"
    allpx, Q = _exact(grids, decimals)
    interp = np.zeros(Q.shape[:2], bool)
    if mode == "interpolate":
        rep = Reporter(progress, cancel, total=len(grids))
        for k, (_, px, pts) in enumerate(grids):
            pts = np.asarray(pts, float)
            if len(pts) and np.abs(pts[:, 2]).max() > 1e-12 * (1 + np.abs(pts).max()):
                raise ValueError(f"grid {ids[k]}: interpolation needs a planar target (Z = 0)")
            miss = ~np.isfinite(Q[k]).all(1)
            if miss.any():
                Qi = interpolate_grid(px, pts, allpx[miss], margin=margin, order=order)
                got = np.isfinite(Qi).all(1)
                rows = np.flatnonzero(miss)[got]
                Q[k, rows] = Qi[got]
                interp[k, rows] = True
            rep.step(f"grid {ids[k]}")
    return PixelTable(allpx, Q, interp, ids)


def collinear_table(table: PixelTable, grids, center: np.ndarray, R: np.ndarray,
                    t: np.ndarray, neighbours: int = 12) -> PixelTable:
    """Collinearity-regularised interpolation for a central camera (docs/algorithms.md §6, E12).

    The plain interpolation (:func:`interpolate_grid`) works grid by grid in the image;
    here every interpolated entry is re-derived from the calibrated geometry instead:
    each feature of every grid gives a direction from the centre, ``unit(R_k Q + t_k − C)``,
    at its pixel; the direction field is fitted at each table pixel by a local quadratic
    over its ``neighbours`` nearest features of *all* grids, and the interpolated point
    of grid k becomes the intersection of that ray with grid k's plane — so the points
    of a pixel are collinear with the centre by construction (global collinearity).
    Observed entries are kept as they are.

    table: the interpolated PixelTable of ``grids`` (list of (id, pixels (N_k,2),
    points (N_k,3)), the same order); center (3,), R (K,3,3), t (K,3): a central
    calibration from that table (model frame). Returns a new PixelTable (same pixels,
    entries; one whose ray misses the grid's plane becomes undefined). Iterate with a
    recalibration for a fixed point.
    """
    C = np.asarray(center, float)
    fpx = np.concatenate([np.asarray(g[1], float) for g in grids])
    fd = np.concatenate([np.asarray(g[2], float) @ np.asarray(R[k]).T + t[k] - C
                         for k, g in enumerate(grids)])
    fd /= np.linalg.norm(fd, axis=1, keepdims=True)
    k_nb = min(neighbours, len(fpx))
    if k_nb < 6:
        raise ValueError("collinear interpolation needs at least 6 features")
    _, idx = cKDTree(fpx).query(table.pixels, k=k_nb)
    rel = fpx[idx] - table.pixels[:, None, :]
    scale = np.sqrt(np.mean(rel ** 2, 1))[:, None, :] + 1e-300
    B = _quadratic_basis(rel / scale)                         # (P, k, 6)
    G = np.einsum("pki,pkj->pij", B, B) + 1e-12 * np.eye(6)
    d = np.linalg.solve(G, np.einsum("pki,pkj->pij", B, fd[idx]))[:, 0, :]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    Q = table.Q.copy()
    for k in range(len(grids)):
        m = table.interpolated[k]
        n = R[k][:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = ((t[k] - C) @ n) / (d[m] @ n)
        q = (C + lam[:, None] * d[m] - t[k]) @ R[k]
        q[:, 2] = 0.0
        q[~(np.isfinite(lam) & (lam > 0))] = np.nan
        Q[k, m] = q
    return PixelTable(table.pixels, Q, table.interpolated, table.image_ids)
