"""Clough–Tocher patches with analytic gradients, evaluated in a known triangle.

scipy's :class:`~scipy.interpolate.CloughTocher2DInterpolator` evaluates the
interpolant only (no derivatives) and locates every query by a walk through the
triangulation. :class:`CTPatches` holds the same piecewise cubic (the
Clough–Tocher split of each triangle at its centroid, vertex gradients given,
cross-boundary derivatives made affine-invariant with the neighbours' centroids)
as Bernstein ordinates per sub-triangle, and evaluates value and gradient in a
given triangle; :meth:`CTPatches.locate` finds the triangle by walking from a
nearby one, all points at once::

    ct = CTPatches(tri, values, grads)          # Delaunay, (N, C), (N, C, 2)
    s = ct.locate(px, guess)                    # (M,) triangle of px (M, 2), -1 outside
    f, df = ct.evaluate(px, s)                  # (M, C), (M, C, 2) d f / d(u, v)
"""
from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.spatial import Delaunay

#: exponents of the 6 quadratic Bernstein terms in sub-triangle barycentrics, their multinomials
QUAD = np.array([e for e in itertools.product(range(3), repeat=3) if sum(e) == 2])
QMULT = np.array([2 // (math.factorial(j) * math.factorial(k) * math.factorial(l))
                  for j, k, l in QUAD], float)
CHUNK = 16384


def barycentric_transforms(points: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """(T, 3, 2) affine maps to barycentric coordinates, laid out as scipy's
    ``Delaunay.transform``: ``[:, :2]`` inverts the matrix of columns (p0 - p2, p1 - p2),
    ``[:, 2]`` is p2; NaN for degenerate triangles."""
    p = points[simplices]                                            # (T, 3, 2)
    a, c = p[:, 0, 0] - p[:, 2, 0], p[:, 0, 1] - p[:, 2, 1]          # column p0 - p2
    b, d = p[:, 1, 0] - p[:, 2, 0], p[:, 1, 1] - p[:, 2, 1]          # column p1 - p2
    det = a * d - b * c
    scale = np.maximum(np.abs(a) + np.abs(c), 1e-300) * np.maximum(np.abs(b) + np.abs(d), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.stack([np.stack([d, -b], axis=1), np.stack([-c, a], axis=1)], axis=1) / det[:, None, None]
    inv[np.abs(det) <= np.finfo(float).eps * scale] = np.nan
    return np.concatenate([inv, p[:, 2][:, None, :]], axis=1)


def _ordinates(tri: Delaunay, f: np.ndarray, df: np.ndarray) -> dict:
    """Bernstein ordinates c[(i, j, k, l)] (T, C) of every triangle's Clough–Tocher
    macro-element (indices: vertex 1, 2, 3, centroid)."""
    s = tri.simplices
    P = tri.points[s]                                                # (T, 3, 2)
    F, G = f[s], df[s]                                               # (T, 3, C), (T, 3, C, 2)
    e12, e23, e31 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 1], P[:, 0] - P[:, 2]

    def dd(i, e):                                                    # gradient at vertex i along e
        return np.einsum("tcx,tx->tc", G[:, i], e)

    c = {(3, 0, 0, 0): F[:, 0], (0, 3, 0, 0): F[:, 1], (0, 0, 3, 0): F[:, 2]}
    c[2, 1, 0, 0] = F[:, 0] + dd(0, e12) / 3
    c[2, 0, 1, 0] = F[:, 0] - dd(0, e31) / 3
    c[1, 2, 0, 0] = F[:, 1] - dd(1, e12) / 3
    c[0, 2, 1, 0] = F[:, 1] + dd(1, e23) / 3
    c[1, 0, 2, 0] = F[:, 2] + dd(2, e31) / 3
    c[0, 1, 2, 0] = F[:, 2] - dd(2, e23) / 3
    c[2, 0, 0, 1] = (c[2, 1, 0, 0] + c[2, 0, 1, 0] + c[3, 0, 0, 0]) / 3
    c[0, 2, 0, 1] = (c[1, 2, 0, 0] + c[0, 3, 0, 0] + c[0, 2, 1, 0]) / 3
    c[0, 0, 2, 1] = (c[1, 0, 2, 0] + c[0, 1, 2, 0] + c[0, 0, 3, 0]) / 3
    g = _cross_weights(tri)                                          # (T, 3)
    c[0, 1, 1, 1] = (g[:, 0, None] * (-c[0, 3, 0, 0] + 3 * c[0, 2, 1, 0] - 3 * c[0, 1, 2, 0]
                                      + c[0, 0, 3, 0])
                     + (-c[0, 3, 0, 0] + 2 * c[0, 2, 1, 0] - c[0, 1, 2, 0] + c[0, 0, 2, 1]
                        + c[0, 2, 0, 1])) / 2
    c[1, 0, 1, 1] = (g[:, 1, None] * (-c[0, 0, 3, 0] + 3 * c[1, 0, 2, 0] - 3 * c[2, 0, 1, 0]
                                      + c[3, 0, 0, 0])
                     + (-c[0, 0, 3, 0] + 2 * c[1, 0, 2, 0] - c[2, 0, 1, 0] + c[2, 0, 0, 1]
                        + c[0, 0, 2, 1])) / 2
    c[1, 1, 0, 1] = (g[:, 2, None] * (-c[3, 0, 0, 0] + 3 * c[2, 1, 0, 0] - 3 * c[1, 2, 0, 0]
                                      + c[0, 3, 0, 0])
                     + (-c[3, 0, 0, 0] + 2 * c[2, 1, 0, 0] - c[1, 2, 0, 0] + c[2, 0, 0, 1]
                        + c[0, 2, 0, 1])) / 2
    c[1, 0, 0, 2] = (c[1, 1, 0, 1] + c[1, 0, 1, 1] + c[2, 0, 0, 1]) / 3
    c[0, 1, 0, 2] = (c[1, 1, 0, 1] + c[0, 1, 1, 1] + c[0, 2, 0, 1]) / 3
    c[0, 0, 1, 2] = (c[1, 0, 1, 1] + c[0, 1, 1, 1] + c[0, 0, 2, 1]) / 3
    c[0, 0, 0, 3] = (c[1, 0, 0, 2] + c[0, 1, 0, 2] + c[0, 0, 1, 2]) / 3
    return c


def _cross_weights(tri: Delaunay) -> np.ndarray:
    """(T, 3) g_k: the cross-boundary derivative of edge k (opposite vertex k) is taken
    along the line from this triangle's centroid to the neighbour's, written in this
    triangle's barycentric coordinates (-1/2, the centroid direction, without one)."""
    s, nb = tri.simplices, tri.neighbors
    cent = tri.points[s].mean(axis=1)                                # (T, 2)
    T = tri.transform
    y = cent[np.maximum(nb, 0)] - T[:, None, 2]                      # (T, 3, 2)
    b01 = np.einsum("tij,tkj->tki", T[:, :2], y)                     # (T, 3, 2)
    bc = np.concatenate([b01, 1 - b01.sum(axis=2, keepdims=True)], axis=2)  # (T, 3, 3)
    g = np.empty(nb.shape)
    for k, (p, q) in enumerate(((2, 1), (0, 2), (1, 0))):
        cp, cq = bc[:, k, p], bc[:, k, q]
        with np.errstate(divide="ignore", invalid="ignore"):
            g[:, k] = (2 * cp + cq - 1) / (2 - 3 * cp - 3 * cq)
    g[nb < 0] = -0.5
    return g


class CTPatches:
    """The Clough–Tocher interpolant of ``values`` (N, C) with vertex gradients
    ``grads`` (N, C, 2) over the triangulation ``tri`` of N 2-D points.

    Sub-triangle m of a triangle is the one opposite vertex m; its barycentric
    coordinates x are those of the two other vertices (in order) and the centroid.
    The cubic there is stored by its gradient in x: ``D`` (T × 3, 6, 3 C), the
    quadratic Bernstein ordinates of d f / d x_a; f = x · (d f / d x) / 3 (Euler);
    ``dx`` (T × 3, 3, 2): d x / d(u, v) in each sub-triangle.
    """

    def __init__(self, tri: Delaunay, values: np.ndarray, grads: np.ndarray):
        self.tri = tri
        c = _ordinates(tri, np.asarray(values, float), np.asarray(grads, float))
        T, C = len(tri.simplices), values.shape[1]
        self._T = np.ascontiguousarray(tri.transform)
        self._nb = tri.neighbors
        db = np.concatenate([self._T[:, :2], -self._T[:, :2].sum(axis=1, keepdims=True)], axis=1)
        D = np.empty((T, 3, len(QUAD), 3, C))
        dx = np.empty((T, 3, 3, 2))
        for m in range(3):
            a, b = [i for i in range(3) if i != m]
            dx[:, m, 0], dx[:, m, 1] = db[:, a] - db[:, m], db[:, b] - db[:, m]
            dx[:, m, 2] = 3 * db[:, m]
            for q, e in enumerate(QUAD):
                for k in range(3):
                    j = e.copy()
                    j[k] += 1
                    key = [0, 0, 0, j[2]]
                    key[a], key[b] = j[0], j[1]
                    D[:, m, q, k] = 3 * QMULT[q] * c[tuple(key)]
        self.D = D.reshape(T * 3, len(QUAD), 3 * C)                   # flat (triangle, sub)
        self.dx = dx.reshape(T * 3, 3, 2)

    def barycentric(self, px: np.ndarray, s: np.ndarray) -> np.ndarray:
        """(M, 3) barycentric coordinates of pixels (M, 2) in triangles s (M,) (>= 0)."""
        T = self._T[s]
        r = px - T[:, 2]
        b0 = T[:, 0, 0] * r[:, 0] + T[:, 0, 1] * r[:, 1]
        b1 = T[:, 1, 0] * r[:, 0] + T[:, 1, 1] * r[:, 1]
        return np.column_stack([b0, b1, 1 - b0 - b1])

    def locate(self, px: np.ndarray, guess: np.ndarray, walk: int = 8,
               eps: float = 1e-10) -> np.ndarray:
        """(M,) triangle containing each pixel (M, 2), -1 outside the triangulation:
        a walk of up to ``walk`` steps from ``guess`` (M,) (-1: none) toward the point
        (leaving through a hull edge proves it outside: the hull is convex), then
        scipy's search for the points not reached."""
        s = np.where(guess >= 0, guess, 0).astype(np.intp)
        todo = np.flatnonzero(np.isfinite(px[:, 0]) & np.isfinite(px[:, 1]))
        out = np.full(len(px), -1, np.intp)
        for _ in range(walk):
            if len(todo) == 0:
                return out
            worst, least = _argmin3(self.barycentric(px[todo], s[todo]))
            inside = least >= -eps
            out[todo[inside]] = s[todo[inside]]
            todo, worst = todo[~inside], worst[~inside]
            nxt = self._nb[s[todo], worst]
            todo, nxt = todo[nxt >= 0], nxt[nxt >= 0]
            s[todo] = nxt
        if len(todo):
            out[todo] = self.tri.find_simplex(px[todo])
        return out

    def evaluate(self, px: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values (M, C) and gradients (M, C, 2) d/d(u, v) at pixels (M, 2) in
        triangles s (M,) (all >= 0)."""
        C = self.D.shape[-1] // 3
        f, df = np.empty((len(px), C)), np.empty((len(px), C, 2))
        for i in range(0, len(px), CHUNK):
            sl = slice(i, i + CHUNK)
            f[sl], df[sl] = self._evaluate(px[sl], s[sl])
        return f, df

    def _evaluate(self, px, s):
        n = len(px)
        b = self.barycentric(px, s)
        m, bm = _argmin3(b)
        x = np.empty((n, 3))
        x[:, 0] = np.where(m == 0, b[:, 1], b[:, 0]) - bm
        x[:, 1] = np.where(m == 2, b[:, 1], b[:, 2]) - bm
        x[:, 2] = 3 * bm
        Q = np.column_stack([x[:, 2] ** 2, x[:, 1] * x[:, 2], x[:, 1] ** 2,   # QUAD's order
                             x[:, 0] * x[:, 2], x[:, 0] * x[:, 1], x[:, 0] ** 2])
        k = s * 3 + m                                                # flat (triangle, sub)
        G = np.einsum("mq,mqk->mk", Q, self.D[k]).reshape(n, 3, -1)  # (M, 3, C) df/dx
        dx = self.dx[k]                                              # (M, 3, 2)
        f = (x[:, 0, None] * G[:, 0] + x[:, 1, None] * G[:, 1] + x[:, 2, None] * G[:, 2]) / 3
        return f, np.matmul(G.transpose(0, 2, 1), dx)   # Σ_a G[:, a, :, None] dx[:, a]


def _argmin3(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index (M,), value (M,)) of the smallest of each row of b (M, 3), the first of
    equal ones (``argmin`` and ``min`` along an axis of 3 are slow in numpy)."""
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    m = (b1 < b0).astype(np.intp)
    low = np.minimum(b0, b1)
    m[b2 < low] = 2
    return m, np.minimum(low, b2)
