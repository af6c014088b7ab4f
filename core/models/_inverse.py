"""Projection of a central generic model by an inverse table (direction → pixel).

The forward map pixel → direction is known everywhere in the calibrated area; its
inverse is built by scattering it: the rays of a dense pixel lattice of the area
(plus points along the area's border) are placed on a
stereographic chart of the unit sphere about a central direction (so fields of
view beyond 180° stay in one chart), triangulated there, and resampled onto a
regular grid of the chart, twice as fine as the lattice; each node is then refined to
the exact pixel of its direction. A point is looked up in that grid (Catmull–Rom;
bilinear or from the nearest node near the area's border), refined by Gauss–Newton on
the model's own Clough–Tocher interpolant with its analytic gradient, and accepted when
its ray passes within the model's ``project_tol``; a direction whose grid cell has no
node in or near the triangulated area is rejected at once. On a smooth dense model the
start is ~4e-5 px from the pixel and one step ends the search; on a model of sparse
corners the interpolant's seams (C1 only) leave ~1e-3 px and it takes two. Remap
tables may take the table's own value where its cells were measured close enough
(``table_tol``)::

    inv = CentralInverse(model)        # built lazily, cached on the model
    px, start = inv.project(X)         # (N, 3) -> (N, 2) NaN where not imaged, (N, 2) starts
"""
from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay, QhullError

from ._ct import barycentric_transforms
from .base import ModelError

LATTICE_POINTS = 12000   # pixels of the forward lattice (the pixel step follows from it)
GRID_NODES = 250000      # cap of the chart grid's size
# grid nodes per lattice edge along each chart axis: the nodes are exact, so a finer
# grid makes the Catmull–Rom start more accurate (error ~ spacing³)
NODES_PER_EDGE = 2
NEAR_NODES = 2.0         # a start is taken from a valid node at most this many nodes away
ITERATIONS = 8           # Gauss–Newton iterations at most
# px: a Gauss–Newton step this small is the last (the next would be ~ its square / the
# map's scale of variation, far below 1e-6 px)
STEP_DONE = 1e-4
HALVINGS = 2             # a step leaving the calibrated area is halved this many times


def chart_frame(d: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose third column is the chart's centre: of the mean of unit
    directions d (N, 3) and the direction at the pixel nearest to the centroid of
    their pixels px (N, 2), the one farthest from the directions' widest angle (a
    camera seeing beyond 180° has a mean direction pointing backwards)."""
    mean = d.mean(axis=0)
    cands = [d[np.argmin(np.linalg.norm(px - px.mean(axis=0), axis=1))]]
    if np.linalg.norm(mean) > 1e-6:
        cands.append(mean / np.linalg.norm(mean))
    z = max(cands, key=lambda c: float((d @ c).min()))
    a = np.eye(3)[np.argmin(np.abs(z))]
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def stereographic(d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N, 2) stereographic chart of unit directions d (N, 3) about R's third column
    (from its antipode); NaN for the antipode itself."""
    e = d @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(e[:, 2] > -1 + 1e-12, 1.0 / (1.0 + e[:, 2]), np.nan)
    return e[:, :2] * s[:, None]


def unstereographic(q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(N, 3) unit directions of chart points q (N, 2): the inverse of :func:`stereographic`."""
    r2 = np.einsum("ij,ij->i", q, q)[:, None]
    return np.column_stack([2 * q, 1 - r2]) / (1 + r2) @ R.T


#: Catmull–Rom: the coefficients of t⁰..t³ (rows) of the weights of nodes -1, 0, 1, 2
CATMULL_ROM = 0.5 * np.array([[0, 2, 0, 0], [-1, 0, 1, 0], [2, -5, 4, -1], [-1, 3, -3, 1]], float)


def _border_points(model, step: float) -> np.ndarray:
    """(K, 2) pixels every ``step`` px along the edges of the calibrated area's border."""
    tri, ok = model._tri, model._simplex_ok
    s, nb = tri.simplices, tri.neighbors
    edges = []
    for k in range(3):
        out = ok & ((nb[:, k] < 0) | ~ok[np.maximum(nb[:, k], 0)])
        edges.append(s[out][:, [(k + 1) % 3, (k + 2) % 3]])
    e = np.concatenate(edges)
    a, b = model.pixels[e[:, 0]], model.pixels[e[:, 1]]
    n = np.maximum(np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(int), 1)
    t = np.concatenate([np.arange(k) / k for k in n])
    return np.repeat(a, n, axis=0) + t[:, None] * np.repeat(b - a, n, axis=0)


class CentralInverse:
    """The inverse table of a central :class:`~core.models.generic.GenericModel`.

    R (3, 3): chart frame; q0 (2,), h: the grid's origin and node spacing in chart
    units; pix (Gv, Gu, 2): source pixel of each node (NaN off the triangulated
    area); tri_id (Gv, Gu): a pixel triangle near it (walk start); near (Gv, Gu):
    flat index of the nearest valid node within ``NEAR_NODES``, -1 if none; coef, cell,
    cell_err: the Catmull–Rom cells (:meth:`_cubic_cells`, :attr:`cell_err`).
    """

    def __init__(self, model):
        self.model = model
        px = self._samples(model)
        s = model._tri.find_simplex(px)
        f, _ = model._ct.evaluate(px, s)
        d = f / np.linalg.norm(f, axis=1, keepdims=True)
        self.R = chart_frame(d, px)
        q = stereographic(d, self.R)
        fin = np.isfinite(q).all(axis=1)
        px, s, q = px[fin], s[fin], q[fin]
        try:
            qt = Delaunay(q)
        except QhullError:   # a flat or wildly spread set of directions (a bad fit)
            raise ModelError("generic model: its ray directions cannot be charted "
                             "(degenerate or folded directions)") from None
        good = self._good_triangles(model, px, q, qt.simplices)
        self._grid(q, px, s, qt.simplices[good])
        self._refine_nodes()

    @staticmethod
    def _samples(model) -> np.ndarray:
        """(N, 2) lattice pixels in the area and points along its border (with its corners)."""
        lo, hi = model.pixels.min(axis=0), model.pixels.max(axis=0)
        step = max(float(np.sqrt(np.prod(hi - lo) / LATTICE_POINTS)), 1e-3)
        uu, vv = np.meshgrid(np.arange(lo[0], hi[0] + step, step), np.arange(lo[1], hi[1] + step, step))
        lat = np.column_stack([uu.ravel(), vv.ravel()])
        px = np.concatenate([lat[model.in_area(lat)], _border_points(model, step)])
        px = px[model.in_area(px)]
        return np.unique(px, axis=0)

    @staticmethod
    def _good_triangles(model, px, q, tris) -> np.ndarray:
        """(T,) bool: chart triangles that image a triangle of the area without a fold
        (same orientation as most) and no edge longer than the area's edge limit."""
        P, Q = px[tris], q[tris]
        cross = lambda A: ((A[:, 1, 0] - A[:, 0, 0]) * (A[:, 2, 1] - A[:, 0, 1])  # noqa: E731
                           - (A[:, 1, 1] - A[:, 0, 1]) * (A[:, 2, 0] - A[:, 0, 0]))
        orient = np.sign(cross(P) * cross(Q))
        longest = np.max([np.linalg.norm(P[:, i] - P[:, (i + 1) % 3], axis=1) for i in range(3)], axis=0)
        main = 1.0 if (orient > 0).sum() >= (orient < 0).sum() else -1.0
        ok = (orient == main) & (longest <= model._edge_limit)
        return ok & model.in_area(P.mean(axis=1))

    def _grid(self, q, px, s, tris) -> None:
        """Scatter the good chart triangles onto a regular grid (barycentric pixels)."""
        Q = q[tris]
        edge = np.median(np.linalg.norm(Q[:, 1] - Q[:, 0], axis=1)) if len(Q) else 1.0
        lo, hi = q.min(axis=0), q.max(axis=0)
        h = max(float(edge) / NODES_PER_EDGE, float(np.sqrt(np.prod(hi - lo + 1e-12) / GRID_NODES)),
                1e-12)
        self.q0, self.h = lo - 2 * h, h
        gu, gv = (np.ceil((hi - lo) / h).astype(int) + 5)
        self.pix = np.full((gv, gu, 2), np.nan)
        self.tri_id = np.full((gv, gu), -1, np.intp)
        G = (Q - self.q0) / h                                        # (T, 3, 2) grid units
        i0, i1 = np.ceil(G.min(axis=1)).astype(int), np.floor(G.max(axis=1)).astype(int)
        nu, nv = np.maximum(i1 - i0 + 1, 0).T
        cnt = nu * nv
        t = np.repeat(np.arange(len(G)), cnt)
        k = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        iu, iv = i0[t, 0] + k % nu[t], i0[t, 1] + k // nu[t]
        B = barycentric_transforms(G.reshape(-1, 2), np.arange(3 * len(G)).reshape(-1, 3))[t]
        r = np.column_stack([iu, iv]) - B[:, 2]
        b = np.column_stack([B[:, 0, 0] * r[:, 0] + B[:, 0, 1] * r[:, 1],
                             B[:, 1, 0] * r[:, 0] + B[:, 1, 1] * r[:, 1]])
        bc = np.column_stack([b, 1 - b.sum(axis=1)])
        inside = (bc >= -1e-12).all(axis=1)
        t, iu, iv, bc, B = t[inside], iu[inside], iv[inside], bc[inside], B[inside]
        P = px[tris[t]]                                              # (K, 3, 2)
        self.pix[iv, iu] = np.einsum("kj,kjc->kc", bc, P)
        self.jac = np.full((gv, gu, 2, 2), np.nan)
        self.jac[iv, iu] = np.stack([P[:, 0] - P[:, 2], P[:, 1] - P[:, 2]], axis=2) @ B[:, :2]
        self.tri_id[iv, iu] = s[tris[t, 0]]
        invalid = ~np.isfinite(self.pix[:, :, 0])
        dist, (jv, ju) = ndimage.distance_transform_edt(invalid, return_indices=True)
        self.near = np.where(dist <= NEAR_NODES, jv * gu + ju, -1)

    def _refine_nodes(self) -> None:
        """Each valid node's pixel (linear in its lattice triangle, ~1e-2 px off) replaced by
        the exact pixel of its direction (:meth:`project`) where that converges; then
        the cubic cells (:meth:`_cubic_cells`)."""
        gu = self.pix.shape[1]
        k = np.flatnonzero(np.isfinite(self.pix[:, :, 0]).ravel())
        q = self.q0 + self.h * np.column_stack([k % gu, k // gu])
        self.cell = np.full(self.pix.shape[:2], -1, np.intp)     # bilinear starts until then
        self.coef = np.zeros((0, 2, 4, 4))
        exact, _ = self.project(self.model.center + unstereographic(q, self.R))
        ok = np.isfinite(exact[:, 0])
        self.pix.reshape(-1, 2)[k[ok]] = exact[ok]
        self._cubic_cells()

    def _cubic_cells(self) -> None:
        """``coef`` (K, 2, 4, 4): the Catmull–Rom polynomial of each cell whose 4 × 4 nodes
        are all valid, in powers of (fv, fu) per pixel coordinate; ``cell`` (Gv, Gu): its
        row in ``coef`` for the cell of lower-left node (iu, iv), -1 if none."""
        gv, gu = self.pix.shape[:2]
        win = np.lib.stride_tricks.sliding_window_view(self.pix, (4, 4), axis=(0, 1))
        ok = np.isfinite(win).all(axis=(2, 3, 4))                   # (Gv - 3, Gu - 3)
        jv, ju = np.nonzero(ok)
        B = CATMULL_ROM
        self.coef = np.ascontiguousarray(B @ win[jv, ju] @ B.T)
        self.cell = np.full((gv, gu), -1, np.intp)
        self.cell[jv + 1, ju + 1] = np.arange(len(jv))
        self._cell_nodes = (ju + 1, jv + 1)

    @cached_property
    def cell_err(self) -> np.ndarray:
        """(K,) the largest distance (px) of the Catmull–Rom value at the
        centre of each cubic cell and of its neighbours from the exact pixel there (inf
        where one is not imaged or not a cubic cell); measured on first use."""
        iu, iv = self._cell_nodes
        half = np.full(len(iu), 0.5)
        dirs = unstereographic(self.q0 + self.h * np.column_stack([iu + 0.5, iv + 0.5]), self.R)
        exact, _ = self._refine(dirs, STEP_DONE)
        err = np.linalg.norm(self._catmull_rom(iu, iv, half, half) - exact, axis=1)
        grid = np.full(self.cell.shape, np.inf)
        grid[iv, iu] = np.nan_to_num(err, nan=np.inf)
        # the largest over the cell and its 8 neighbours: the error varies smoothly from
        # cell to cell, but may pass near zero at one centre
        return ndimage.maximum_filter(grid, size=3, mode="nearest")[iv, iu]

    def _cells(self, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(grid coordinates (N, 2), (N,) bool: inside the grid) of unit directions (N, 3)."""
        g = (stereographic(dirs, self.R) - self.q0) / self.h
        gv, gu = self.pix.shape[:2]
        with np.errstate(invalid="ignore"):
            ok = (g[:, 0] >= 0) & (g[:, 0] < gu - 1) & (g[:, 1] >= 0) & (g[:, 1] < gv - 1)
        return g, ok

    def node_start(self, dirs: np.ndarray, extrapolate: bool = False, cells=None):
        """(pixels (N, 2), triangle guesses (N,)) of the valid node nearest to each unit
        direction (N, 3), within ``NEAR_NODES`` nodes, NaN (and -1) where there is none;
        ``extrapolate``: moved to first order (the node's chart triangle) to the direction.
        cells: :meth:`_cells` of dirs, if known."""
        g, ok = self._cells(dirs) if cells is None else cells
        near = np.full(len(dirs), -1, np.intp)
        near[ok] = self.near[np.rint(g[ok, 1]).astype(int), np.rint(g[ok, 0]).astype(int)]
        k = np.maximum(near, 0)
        px = np.where((near >= 0)[:, None], self.pix.reshape(-1, 2)[k], np.nan)
        if extrapolate:
            gu = self.pix.shape[1]
            dg = g - np.column_stack([k % gu, k // gu])
            px = px + np.einsum("nij,nj->ni", self.jac.reshape(-1, 2, 2)[k], dg)
        return px, np.where(near >= 0, self.tri_id.ravel()[k], -1)

    def start(self, dirs: np.ndarray, cells=None) -> tuple[np.ndarray, np.ndarray]:
        """(start pixels (N, 2), triangle guesses (N,)) of unit directions (N, 3):
        Catmull–Rom in the grid where the 4 × 4 nodes about the cell are valid, else
        bilinear where its 4 nodes are, else extrapolated from the nearest valid node;
        NaN (and -1) where no valid node is near: not imaged. cells: :meth:`_cells` of
        dirs, if known."""
        g, ok = self._cells(dirs) if cells is None else cells
        out = np.full((len(dirs), 2), np.nan)
        tid = np.full(len(dirs), -1, np.intp)
        idx = np.flatnonzero(ok)
        iu, iv = np.floor(g[idx, 0]).astype(int), np.floor(g[idx, 1]).astype(int)
        fu, fv = g[idx, 0] - iu, g[idx, 1] - iv
        out[idx] = self._catmull_rom(iu, iv, fu, fv)
        tid[idx] = self.tri_id[iv, iu]
        b = np.flatnonzero(~np.isfinite(out[idx, 0]))
        if len(b):
            iu, iv, fu, fv = iu[b], iv[b], fu[b, None], fv[b, None]
            P = self.pix
            out[idx[b]] = ((1 - fv) * ((1 - fu) * P[iv, iu] + fu * P[iv, iu + 1])
                           + fv * ((1 - fu) * P[iv + 1, iu] + fu * P[iv + 1, iu + 1]))
        gap = np.flatnonzero(~np.isfinite(out[:, 0]) | (tid < 0))
        out[gap], tid[gap] = self.node_start(dirs[gap], True, (g[gap], ok[gap]))
        return out, tid

    def _catmull_rom(self, iu, iv, fu, fv) -> np.ndarray:
        """(M, 2) Catmull–Rom interpolation of the node pixels in cells (iu, iv) (M,) at
        fractions (fu, fv) (M,); NaN where one of the cell's 4 × 4 nodes is invalid."""
        k = self.cell[iv, iu]
        out = np.full((len(k), 2), np.nan)
        c = np.flatnonzero(k >= 0)
        pu, pv = (np.column_stack([np.ones(len(c)), f, f * f, f * f * f]) for f in (fu[c], fv[c]))
        t = np.einsum("mcij,mj->mci", self.coef[k[c]], pu)
        out[c] = np.einsum("mci,mi->mc", t, pv)
        return out

    def project(self, points: np.ndarray, step_done: float = STEP_DONE,
                table_tol: float = 0.0):
        """(pixels (N, 2), starts (N, 2)) of model-frame points (N, 3).

        Pixels: NaN where not imaged; a Gauss–Newton step shorter than ``step_done`` px
        is the last (the pixel is then off by about its square over the map's scale of
        variation). Starts, for a search where Gauss–Newton did not converge inside the
        area: NaN where the point was rejected: no table node near; or a step, halved
        ``HALVINGS`` times, still left the calibrated area; or two steps had to be cut
        short at the area's border (or one, and it did not converge): its pixel lies
        beyond the border. table_tol > 0 (px): the table's own value where it is known
        to be that close (:meth:`table_value`), without refinement."""
        w = points - self.model.center
        with np.errstate(invalid="ignore", divide="ignore"):
            dirs = w / np.sqrt(np.einsum("ij,ij->i", w, w))[:, None]   # NaN at the centre
        cells = self._cells(dirs)
        if table_tol <= 0:
            return self._refine(dirs, step_done, cells)
        out = self.table_value(dirs, table_tol, cells)
        start = out.copy()
        todo = np.flatnonzero(np.isnan(out[:, 0]))
        out[todo], start[todo] = self._refine(dirs[todo], step_done,
                                              (cells[0][todo], cells[1][todo]))
        return out, start

    def table_value(self, dirs: np.ndarray, tol: float, cells=None) -> np.ndarray:
        """(N, 2) the table's Catmull–Rom pixels of unit directions (N, 3) in the cells
        whose value at the centre (where the interpolation error peaks), and at their
        neighbours', is within tol / 2 px of the exact pixel; NaN elsewhere. cells:
        :meth:`_cells` of dirs, if known."""
        g, ok = self._cells(dirs) if cells is None else cells
        out = np.full((len(dirs), 2), np.nan)
        idx = np.flatnonzero(ok)
        iu, iv = np.floor(g[idx, 0]).astype(int), np.floor(g[idx, 1]).astype(int)
        k = self.cell[iv, iu]
        sure = np.flatnonzero(k >= 0)
        sure = sure[self.cell_err[k[sure]] <= tol / 2]
        idx, iu, iv = idx[sure], iu[sure], iv[sure]
        out[idx] = self._catmull_rom(iu, iv, g[idx, 0] - iu, g[idx, 1] - iv)
        return out

    def _refine(self, dirs: np.ndarray, step_done: float, cells=None):
        """:meth:`project` of unit directions (N, 3) from the table's start, refined;
        those with no table node near are rejected first (most of a wide view's).
        cells: :meth:`_cells` of dirs, if known."""
        g, ok = self._cells(dirs) if cells is None else cells
        ok = ok.copy()
        ok[ok] = self.near[np.rint(g[ok, 1]).astype(int), np.rint(g[ok, 0]).astype(int)] >= 0
        if not ok.all():
            out, start = np.full((len(dirs), 2), np.nan), np.full((len(dirs), 2), np.nan)
            k = np.flatnonzero(ok)
            if len(k):
                out[k], start[k] = self._refine(dirs[k], step_done, (g[k], ok[k]))
            return out, start
        m = self.model
        start, s = self.start(dirs, (g, ok))
        p, out = start.copy(), np.full(start.shape, np.nan)
        act = np.flatnonzero(np.isfinite(p[:, 0]) & np.isfinite(p[:, 1]))
        s[act] = m._ct.locate(p[act], s[act])
        out_start = act[~self._inside(s[act])]   # bilinear across the area's border
        p[out_start], s[out_start] = self.node_start(dirs[out_start],
                                                     cells=(g[out_start], ok[out_start]))
        start[out_start] = p[out_start]
        s[out_start] = m._ct.locate(p[out_start], s[out_start])
        act = act[self._inside(s[act])]          # a node outside (a concave area): searched
        pressed = np.zeros(len(p), int)
        for _ in range(ITERATIONS):
            if len(act) == 0:
                break
            r, J = m._direction_residual(p[act], s[act], dirs[act])
            step = gauss_newton_step(J, r)
            left = r + np.einsum("mij,mj->mi", J, step)              # predicted residual
            done = ((np.maximum(np.abs(step[:, 0]), np.abs(step[:, 1])) < step_done)
                    & (np.einsum("ij,ij->i", left, left) < m.project_tol ** 2))
            out[act[done]] = p[act[done]] + step[done]
            keep = ~done & np.isfinite(step[:, 0]) & np.isfinite(step[:, 1])
            act, step = act[keep], step[keep]
            moved, halved = self._advance(p, s, act, step)
            pressed[act[halved]] += 1              # a step cut short at the area's border
            start[act[~moved]] = np.nan
            act = act[moved & (pressed[act] < 2)]
        start[pressed >= 1] = np.nan               # not converged: its pixel is beyond the border
        hit = np.flatnonzero(np.isfinite(out[:, 0]))               # the last step stays inside?
        out[hit[~self._inside(m._ct.locate(out[hit], s[hit]))]] = np.nan
        return out, start

    def _inside(self, s: np.ndarray) -> np.ndarray:
        """(M,) bool: triangles s (M,) (-1: none) belong to the calibrated area."""
        return (s >= 0) & self.model._simplex_ok[np.maximum(s, 0)]

    def _advance(self, p, s, act, step) -> tuple[np.ndarray, np.ndarray]:
        """Move pixels p[act] (in triangles s[act]) by ``step`` (M, 2), halved up to
        ``HALVINGS`` times while the move leaves the calibrated area; (M,) bool: moved,
        (M,) bool: the step was halved."""
        moved, halved = np.zeros(len(act), bool), np.zeros(len(act), bool)
        todo = np.arange(len(act))
        for _ in range(HALVINGS + 1):
            cand = p[act[todo]] + step[todo]
            t = self.model._ct.locate(cand, s[act[todo]])
            ok = self._inside(t)
            p[act[todo[ok]]], s[act[todo[ok]]] = cand[ok], t[ok]
            moved[todo[ok]] = True
            todo = todo[~ok]
            step[todo] *= 0.5
            halved[todo] = True
            if len(todo) == 0:
                break
        return moved, halved


def gauss_newton_step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(M, 2) steps minimising |r + J δ|: J (M, 3, 2), r (M, 3); NaN where singular.
    The normal equations entry by entry (a batched ``Jᵀ J`` over axes of 2 and 3 is
    slow in numpy), solved by Cramer's rule."""
    Ju, Jv = J[:, :, 0], J[:, :, 1]
    a, b, c = (np.einsum("nk,nk->n", x, y) for x, y in ((Ju, Ju), (Ju, Jv), (Jv, Jv)))
    gu, gv = np.einsum("nk,nk->n", Ju, r), np.einsum("nk,nk->n", Jv, r)
    with np.errstate(invalid="ignore", divide="ignore"):
        det = a * c - b * b
        return np.column_stack([(b * gv - c * gu) / det, (b * gu - a * gv) / det])
