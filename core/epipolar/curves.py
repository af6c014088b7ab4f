"""Epipolar curves (lines, circles, conics), epipoles, and distances to curves in pixels.

docs/epipolar.md §2.4. A curve in an image is the vector ``c = F @ l2`` (in image 1) or
``c = F.T @ l1`` (in image 2), read according to that image's lifting:

* plain (3,): the line ``c1 u + c2 v + c3 = 0``;
* sturm4 (4,): the circle ``c1 (u²+v²) + c2 u + c3 v + c4 = 0`` (a line when c1 = 0);
* veronese6 (6,): the conic ``c · (u², uv, v², u, v, 1) = 0`` (a line pair for the
  perspective side of a hyperbolic pair).

Synopsis::

    d1, d2, e = epipolar_residuals(fund, px1, px2)       # (N,) px each
    curve = epipolar_curve(fund, (u, v), source=1, image_size=(w, h))
    curve.kind, curve.polylines                            # "circle", [(K,2), ...]
    epipoles(fund, image=2)                                # (k,2) px
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.geometry import skew

from .errors import Degenerate
from .fundamental import Fundamental
from .lifting import conic_from_lifted, homogeneous, lift


# --- distances ---------------------------------------------------------------------------
def distance_to_lines(pixels: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(N,) distances of pixels (N,2) to lines (N,3), NaN for degenerate lines."""
    p = homogeneous(pixels)
    n = np.hypot(lines[:, 0], lines[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.abs((p * lines).sum(axis=1)) / n, np.nan)


def distance_to_circles(pixels: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """(N,) exact distances of pixels (N,2) to circles ``c1|p|² + c2 u + c3 v + c4 = 0`` (N,4).

    Written as ``|f(p)| / (|c1 p + g/2| + sqrt(|g|²/4 − c1 c4))`` with g = (c2, c3), which
    equals ``| |p − centre| − radius |`` and tends to the line distance when c1 → 0.
    """
    p = np.asarray(pixels, float).reshape(-1, 2)
    c1, g, c4 = circles[:, 0], circles[:, 1:3], circles[:, 3]
    f = c1 * (p ** 2).sum(axis=1) + (g * p).sum(axis=1) + c4
    rad = (g ** 2).sum(axis=1) / 4 - c1 * c4
    den = np.linalg.norm(c1[:, None] * p + g / 2, axis=1) + np.sqrt(np.maximum(rad, 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((den > 0) & (rad >= 0), np.abs(f) / den, np.nan)


def distance_to_conics(pixels: np.ndarray, conics: np.ndarray, iterations: int = 6) -> np.ndarray:
    """(N,) distances of pixels (N,2) to conics given as lifted 6-vectors (N,6).

    The foot point is found by Newton projection onto the conic (``x ← x − f ∇f / |∇f|²``)
    alternated with sliding along the tangent towards the pixel, which converges to the
    orthogonal foot point; the distance is ``|p − foot|``. NaN where the gradient vanishes.
    """
    p0 = np.asarray(pixels, float).reshape(-1, 2)
    a, b, c, d, e, f0 = (conics[:, i] for i in range(6))

    def f_grad(p):
        u, v = p[:, 0], p[:, 1]
        f = a * u * u + b * u * v + c * v * v + d * u + e * v + f0
        return f, np.column_stack([2 * a * u + b * v + d, b * u + 2 * c * v + e])

    def project(p, steps=2):
        for _ in range(steps):
            f, g = f_grad(p)
            g2 = (g * g).sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                p = p - np.where(g2 > 0, f / g2, np.nan)[:, None] * g
        return p

    x = project(p0.copy(), 3)
    for _ in range(iterations):
        _, g = f_grad(x)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.column_stack([-g[:, 1], g[:, 0]]) / np.linalg.norm(g, axis=1, keepdims=True)
        x = project(x + ((p0 - x) * t).sum(axis=1, keepdims=True) * t)
    return np.linalg.norm(x - p0, axis=1)


def distance_to_curves(pixels: np.ndarray, coeffs: np.ndarray, lifting: str) -> np.ndarray:
    """(N,) pixel distances of pixels (N,2) to curves (N, m) of the given lifting."""
    coeffs = np.asarray(coeffs, float).reshape(len(np.atleast_2d(pixels)), -1)
    if lifting == "plain":
        return distance_to_lines(pixels, coeffs)
    if lifting == "sturm4":
        return distance_to_circles(pixels, coeffs)
    return distance_to_conics(pixels, coeffs)


def epipolar_residuals(fund: Fundamental, px1: np.ndarray, px2: np.ndarray, lifted=None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances to the epipolar curves, in pixels, for N correspondences.

    Returns ``(d1, d2, e)`` (N,) each: d1 = distance of px1 to the curve of px2 in image 1,
    d2 likewise in image 2, and the combined geometric residual
    ``e = d1 d2 / sqrt(d1² + d2²)`` — the first-order distance of the correspondence
    (u1,v1,u2,v2) to the epipolar variety, which has RMS σ under isotropic noise σ on all
    four coordinates; NaN where a curve is undefined (imaginary circle or conic). ``lifted``: optional precomputed ``(lift(px1), lift(px2))``.
    """
    s = fund.spec
    l1, l2 = lifted if lifted is not None else (lift(px1, s.lift1), lift(px2, s.lift2))
    d1 = distance_to_curves(px1, l2 @ fund.F.T, s.lift1)
    d2 = distance_to_curves(px2, l1 @ fund.F, s.lift2)
    with np.errstate(invalid="ignore", divide="ignore"):
        h = np.hypot(d1, d2)
        e = np.where(h > 0, d1 * d2 / h, np.where(h == 0, 0.0, np.nan))
    return d1, d2, e


# --- conic helpers -----------------------------------------------------------------------
def split_line_pair(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a degenerate (rank ≤ 2) conic C (3,3) into its two lines (3,) (docs/epipolar.md §2.4).

    ``B = adj(C)``; i = argmax |B_ii| (B_ii < 0 for real lines); ``p = B[:, i]/sqrt(−B_ii)``;
    ``D = C + [p]x``; the lines are row a and column b of D at its largest entry.
    Raises ValueError for a conic that is not a real line pair.
    """
    C = np.asarray(C, float)
    C = (C + C.T) / 2
    B = np.array([[np.linalg.det(np.delete(np.delete(C, j, 0), i, 1)) * (-1) ** (i + j)
                   for j in range(3)] for i in range(3)])
    i = int(np.argmax(np.abs(np.diag(B))))
    scale = np.abs(C).max() ** 2
    if B[i, i] > 1e-12 * scale:
        raise Degenerate("conic is not a pair of real lines")
    if B[i, i] > -1e-14 * scale:  # a double line: C = l l^T
        w, V = np.linalg.eigh(C)
        k = int(np.argmax(np.abs(w)))
        line = V[:, k] * np.sqrt(abs(w[k]))
        return line, line
    p = B[:, i] / np.sqrt(-B[i, i])
    D = C + skew(p)
    a, b = np.unravel_index(np.argmax(np.abs(D)), D.shape)
    return D[a, :].copy(), D[:, b].copy()


def _real_roots(coeffs: np.ndarray, tol: float = 1e-7) -> np.ndarray:
    r = np.roots(coeffs)
    scale = max(1.0, np.abs(r).max()) if len(r) else 1.0
    return np.real(r[np.abs(np.imag(r)) <= tol * scale])


def intersect_line_conic(line: np.ndarray, C: np.ndarray) -> list[np.ndarray]:
    """Real intersections (homogeneous 3-vectors) of a line (3,) with a conic (3,3)."""
    line = np.asarray(line, float)
    # two points spanning the line: null space of line^T
    _, _, Vt = np.linalg.svd(line[None, :])
    a, b = Vt[1], Vt[2]
    qa, qab, qb = a @ C @ a, a @ C @ b, b @ C @ b
    out = []
    for t in _real_roots(np.array([qb, 2 * qab, qa])):
        out.append(a + t * b)
    if abs(qb) < 1e-14 * (abs(qa) + abs(qab) + abs(qb) + 1e-300):
        out.append(b)
    return out


def intersect_conics(C1: np.ndarray, C2: np.ndarray) -> np.ndarray:
    """Real intersection points of two conics (3,3) as pixels (k,2), k ≤ 4.

    A degenerate member ``C1 + λ C2`` of the pencil (a real root of the cubic det) is split
    into two lines, which are intersected with C1.
    """
    C1 = np.asarray(C1, float) / np.linalg.norm(C1)
    C2 = np.asarray(C2, float) / np.linalg.norm(C2)
    lam = np.array([-1.0, 0.0, 1.0, 2.0])
    dets = [np.linalg.det(C1 + x * C2) for x in lam]
    cubic = np.polyfit(lam, dets, 3)
    pts: list[np.ndarray] = []
    for mu in _real_roots(cubic, 1e-9):
        try:
            lines = split_line_pair(C1 + mu * C2)
        except Degenerate:
            continue
        for ln in lines:
            pts.extend(intersect_line_conic(ln, C1))
        if pts:
            break
    out = []
    for q in pts:
        if abs(q[2]) > 1e-12 * np.linalg.norm(q):
            p = q[:2] / q[2]
            if not any(np.linalg.norm(p - o) < 1e-6 * (1 + np.linalg.norm(p)) for o in out):
                out.append(p)
    return np.array(out).reshape(-1, 2)


# --- epipoles ----------------------------------------------------------------------------
def _null_space(M: np.ndarray, dim: int) -> np.ndarray:
    """(n, dim) basis of the right null space of rank-(n − dim) M."""
    _, _, Vt = np.linalg.svd(M)
    return Vt[-dim:].T


def epipoles(fund: Fundamental, image: int) -> np.ndarray:
    """Finite epipoles of image 1 or 2 in pixels, (k,2).

    plain side: the (left or right) null vector (k = 1; k = 0 at infinity);
    sturm4 side: the 2-D null space meets the lifted quadric ``v1 v4 = v2² + v3²`` in the
    images of the other centre and of its antipode (k = 2);
    veronese6 side: the common real points of the conics spanning F's row (column) space.
    """
    if image not in (1, 2):
        raise ValueError("image must be 1 or 2")
    M = fund.F.T if image == 1 else fund.F  # epipole side is the right factor of M
    lifting = fund.spec.lift1 if image == 1 else fund.spec.lift2
    r = fund.spec.rank
    m = M.shape[1]
    if lifting == "plain":
        e = _null_space(M, m - r)[:, 0] if m - r >= 1 else None
        if e is None or abs(e[2]) < 1e-12 * np.linalg.norm(e):
            return np.zeros((0, 2))
        return (e[:2] / e[2])[None, :]
    if lifting == "sturm4":
        N = _null_space(M, m - r)
        a, b = N[:, 0], N[:, 1]

        def g2(x, y):  # polarised quadric v1 v4 − v2² − v3²
            return (x[0] * y[3] + x[3] * y[0]) / 2 - x[1] * y[1] - x[2] * y[2]

        out = []
        for al in _real_roots(np.array([g2(b, b), 2 * g2(a, b), g2(a, a)])):
            v = a + al * b
            if abs(v[3]) > 1e-12 * np.linalg.norm(v):
                out.append(v[1:3] / v[3])
        return np.array(out).reshape(-1, 2)
    # veronese6: conics spanning the row space of M
    _, s, Vt = np.linalg.svd(M)
    conics = [conic_from_lifted(Vt[i]) for i in range(r)]
    ranks = [np.linalg.matrix_rank(C, tol=1e-9 * np.abs(C).max()) for C in conics]
    if max(ranks) <= 2:  # line pairs through one point (perspective side of a hyperbolic pair)
        e = _null_space(conics[0], 1)[:, 0]
        return (e[:2] / e[2])[None, :] if abs(e[2]) > 1e-12 else np.zeros((0, 2))
    cand = intersect_conics(conics[0], conics[1])
    keep = []
    for p in cand:
        h = np.append(p, 1.0)
        ok = all(abs(h @ C @ h) <= 1e-6 * np.linalg.norm(C) * (h @ h) for C in conics[2:])
        if ok:
            keep.append(p)
    return np.array(keep).reshape(-1, 2)


# --- curves as polylines (for drawing) ----------------------------------------------------
@dataclass(frozen=True)
class EpipolarCurve:
    """The epipolar curve of one clicked pixel, in the other image.

    kind: "line", "circle", "conic" or "line_pair"; coeffs: the curve vector (m,) of that
    image's lifting; conic: its (3,3) point-conic matrix; polylines: list of (K,2) pixel
    arrays clipped to the image rectangle (empty when the curve misses the image).
    """

    kind: str
    coeffs: np.ndarray
    conic: np.ndarray
    polylines: list = field(default_factory=list)


def curve_conic(coeffs: np.ndarray, lifting: str) -> np.ndarray:
    """(3,3) point-conic matrix of a curve vector of the given lifting."""
    c = np.asarray(coeffs, float)
    if lifting == "plain":
        a, b, d = c
        return np.array([[0, 0, a / 2], [0, 0, b / 2], [a / 2, b / 2, d]])
    if lifting == "sturm4":
        x1, x2, x3, x4 = c
        return np.array([[x1, 0, x2 / 2], [0, x1, x3 / 2], [x2 / 2, x3 / 2, x4]])
    return conic_from_lifted(c)


def _clip_line(line: np.ndarray, w: float, h: float) -> list[np.ndarray]:
    a, b, c = line
    lo, hi = np.array([-0.5, -0.5]), np.array([w - 0.5, h - 0.5])
    pts = []
    if abs(b) > 1e-300:
        for u in (lo[0], hi[0]):
            pts.append((u, -(a * u + c) / b))
    if abs(a) > 1e-300:
        for v in (lo[1], hi[1]):
            pts.append((-(b * v + c) / a, v))
    pts = [p for p in pts if lo[0] - 1e-9 <= p[0] <= hi[0] + 1e-9 and lo[1] - 1e-9 <= p[1] <= hi[1] + 1e-9]
    if len(pts) < 2:
        return []
    pts = np.array(pts)
    d = pts @ np.array([-b, a])
    return [np.array([pts[np.argmin(d)], pts[np.argmax(d)]])]


def _clip_polyline(P: np.ndarray, w: float, h: float, closed: bool) -> list[np.ndarray]:
    inside = ((P[:, 0] >= -0.5) & (P[:, 0] <= w - 0.5) & (P[:, 1] >= -0.5) & (P[:, 1] <= h - 0.5)
              & np.isfinite(P).all(axis=1))
    if inside.all():
        return [np.vstack([P, P[:1]]) if closed else P]
    if closed and inside.any():  # rotate so the polyline starts outside
        k = int(np.argmin(inside))
        P, inside = np.roll(P, -k, axis=0), np.roll(inside, -k)
    runs, start = [], None
    for i, ok in enumerate(inside):
        if ok and start is None:
            start = i
        if (not ok or i == len(P) - 1) and start is not None:
            end = i if ok else i - 1
            if end > start:
                runs.append(P[start:end + 1])
            start = None
    return runs


def _conic_samples(C: np.ndarray, w: float, h: float, n: int) -> tuple[list[np.ndarray], bool]:
    """Sample a non-degenerate conic: ellipse (closed) or both branches of a hyperbola."""
    A, bvec, c = C[:2, :2], C[:2, 2], C[2, 2]
    evals, V = np.linalg.eigh(A)
    if np.abs(evals).min() < 1e-12 * np.abs(evals).max():  # parabola: sample along the axis
        i = int(np.argmax(np.abs(evals)))
        ax, perp = V[:, i], V[:, 1 - i]
        span = 2 * np.hypot(w, h)
        ref = np.array([w / 2, h / 2])
        t = np.linspace(-span, span, n)
        pts = []
        for ti in t:  # points ref + ti*perp + s*ax on the conic: quadratic in s
            p0 = ref + ti * perp
            qa = ax @ A @ ax
            qb = 2 * (ax @ A @ p0 + bvec @ ax)
            qc = p0 @ A @ p0 + 2 * bvec @ p0 + c
            disc = qb * qb - 4 * qa * qc
            pts.append(p0 + ((-qb + np.sqrt(disc)) / (2 * qa) if disc >= 0 else np.nan) * ax)
        return [np.array(pts)], False
    x0 = -np.linalg.solve(A, bvec)
    k = bvec @ np.linalg.solve(A, bvec) - c  # y^T A y = k around x0
    a1, a2 = k / evals[0], k / evals[1]
    if a1 > 0 and a2 > 0:
        # sample only the arc that can be visible: the image rectangle, in the ellipse's
        # normalised frame, is a parallelogram; unless it contains the centre, its corners
        # span an angular sector narrower than π
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        Z = (corners - x0) @ V / np.sqrt([a1, a2])
        ang = np.arctan2(Z[:, 1], Z[:, 0])
        cross = [Z[i, 0] * Z[(i + 1) % 4, 1] - Z[i, 1] * Z[(i + 1) % 4, 0] for i in range(4)]
        if all(c > 0 for c in cross) or all(c < 0 for c in cross):  # centre inside
            t, closed = np.linspace(0, 2 * np.pi, n, endpoint=False), True
        else:
            ref = ang[0]
            rel = (ang - ref + np.pi) % (2 * np.pi) - np.pi
            t, closed = ref + np.linspace(rel.min(), rel.max(), n), False
        Y = np.column_stack([np.sqrt(a1) * np.cos(t), np.sqrt(a2) * np.sin(t)])
        return [x0 + Y @ V.T], closed
    if a1 < 0 and a2 < 0:
        return [], False  # imaginary ellipse
    if a2 > 0:  # make axis 0 the transverse one
        a1, a2, V = a2, a1, V[:, ::-1]
    smax = np.arcsinh(2 * np.hypot(w, h) / np.sqrt(-a2) + 1)
    s = np.linspace(-smax, smax, n)
    out = []
    for sign in (1, -1):
        Y = np.column_stack([sign * np.sqrt(a1) * np.cosh(s), np.sqrt(-a2) * np.sinh(s)])
        out.append(x0 + Y @ V.T)
    return out, False


def curve_polylines(coeffs: np.ndarray, lifting: str, image_size, n: int = 1001,
                    line_pair: bool = False) -> tuple[str, list]:
    """(kind, polylines) of a curve vector in an image of size (w, h), clipped to it.

    line_pair: the curve is a pair of lines (the perspective side of a hyperbolic pair);
    the nearest rank-2 conic (smallest eigenvalue zeroed) is split into its two lines.
    """
    w, h = (float(x) for x in image_size)
    c = np.asarray(coeffs, float)
    C = curve_conic(c, lifting)
    scale = np.abs(C).max()
    if lifting == "plain" or (lifting == "sturm4" and abs(c[0]) <= 1e-14 * scale):
        line = c if lifting == "plain" else c[1:]
        return "line", _clip_line(line, w, h)
    if line_pair:
        wv, V = np.linalg.eigh(C)
        wv[np.argmin(np.abs(wv))] = 0.0
        try:
            l1, l2 = split_line_pair((V * wv) @ V.T)
        except Degenerate:
            return "conic", []
        return "line_pair", _clip_line(l1, w, h) + _clip_line(l2, w, h)
    samples, closed = _conic_samples(C, w, h, n)
    polys = []
    for P in samples:
        polys.extend(_clip_polyline(P, w, h, closed))
    return ("circle" if lifting == "sturm4" else "conic"), polys


def epipolar_curve(fund: Fundamental, pixel, source: int = 1, image_size=None,
                   n: int = 1001) -> EpipolarCurve:
    """The epipolar curve, in the *other* image, of a pixel (2,) of image ``source``.

    image_size: (w, h) of the other image, for the clipped polylines (none without it).
    """
    if source not in (1, 2):
        raise ValueError("source must be 1 or 2")
    s = fund.spec
    src_lift, dst_lift = (s.lift1, s.lift2) if source == 1 else (s.lift2, s.lift1)
    l = lift(np.asarray(pixel, float).reshape(1, 2), src_lift)[0]
    coeffs = l @ fund.F if source == 1 else fund.F @ l
    conic = curve_conic(coeffs, dst_lift)
    if image_size is None:
        kind = {"plain": "line", "sturm4": "circle", "veronese6": "conic"}[dst_lift]
        if dst_lift == "veronese6" and (s.kind2 if source == 1 else s.kind1) == "persp":
            kind = "line_pair"
        return EpipolarCurve(kind, coeffs, conic, [])
    dst_kind = s.kind2 if source == 1 else s.kind1
    pair = dst_kind == "persp" and dst_lift == "veronese6"
    kind, polys = curve_polylines(coeffs, dst_lift, image_size, n, line_pair=pair)
    return EpipolarCurve(kind, coeffs, conic, polys)
