"""Remap tables: from an output image's pixel rays to source pixels, applied with ``cv2.remap``.

Every synthesised view in :mod:`core.synth` (pinhole views, panoramas, cube faces,
fixed-depth views of non-central cameras) is a :class:`RemapTable`: for each output
pixel ``(u, v)`` the source pixel ``(map_x, map_y)`` that sees the same scene point,
found with the source model's ``project``. Synopsis::

    table = map_from_points(model, (w, h), points_fn, step=1)   # points_fn(u, v) -> (N, 3)
    view_img = table.apply(image, interpolation="bicubic", border="constant")

``step > 1`` projects only every ``step``-th output pixel and interpolates the map
in between (Catmull–Rom, separable, as sparse matrix products). Where the estimated
interpolation error exceeds ``tol`` px, where the map jumps (the seam between two
cameras of a rig) and near the edge of the model's field of view (where
interpolation would mix defined and undefined nodes), it is redone from 4 times
denser nodes and finally by projecting single pixels. ``DEFAULT_STEP`` is the usual
choice; it keeps a 1280×720 map of a parametric model near 10 ms.

The camera frame of a model (:func:`camera_frame`): centre at the optical centre, z
along the ray of the image centre (or the mean viewing direction), x toward increasing
u, y toward increasing v (down in the image) — a reflection of the model frame for a
mirror-image solution. For parametric models it is the model frame itself.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable, NamedTuple

import cv2
import numpy as np
from scipy import sparse

from core.errors import RaycalError
from core.models.base import CameraModel, ParametricModel

# Map sampling step (px) unless told otherwise: on smooth maps, Catmull–Rom
# interpolation from nodes this far apart agrees with exact projection to ~1e-3 px
# (benchmarks/synthesis.py), and it keeps search-based projection interactive.
DEFAULT_STEP = 8
DEFAULT_TOL = 0.01  # px: estimated interpolation error above which nodes are refined
JUMP_PX = 1.0     # estimated interpolation error (px) taken as a discontinuity of the map
DENSER_SHARE = 0.02  # pixels to redo, as a share of the image, from which denser nodes are used

INTERPOLATIONS = {"nearest": cv2.INTER_NEAREST, "bilinear": cv2.INTER_LINEAR,
                  "bicubic": cv2.INTER_CUBIC, "lanczos": cv2.INTER_LANCZOS4}
BORDERS = {"constant": cv2.BORDER_CONSTANT, "replicate": cv2.BORDER_REPLICATE,
           "reflect": cv2.BORDER_REFLECT_101, "wrap": cv2.BORDER_WRAP}

PointsFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


class SynthError(RaycalError):
    """A view cannot be synthesised as asked (one-line reason)."""


@dataclass(frozen=True, eq=False)
class RemapTable:
    """Source-pixel lookup table of an output image.

    map_x, map_y: (H, W) float32, source pixel (u, v) of each output pixel
        (-1e6 where ``valid`` is False, so that ``cv2.remap`` samples the border).
    valid: (H, W) bool, the output pixel's ray is imaged inside the source image.
    """

    map_x: np.ndarray
    map_y: np.ndarray
    valid: np.ndarray

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the output image."""
        return (self.map_x.shape[1], self.map_x.shape[0])

    def apply(self, image: np.ndarray, interpolation: str = "bilinear",
              border: str = "constant", border_value: float = 0) -> np.ndarray:
        """The output image: ``cv2.remap`` of ``image`` (H_src, W_src[, C]), any dtype
        OpenCV remaps (uint8, uint16, float32, ...), same dtype and channels out.

        interpolation: one of ``nearest``, ``bilinear``, ``bicubic``, ``lanczos``.
        border: how source pixels outside the image are read (``constant``,
        ``replicate``, ``reflect``, ``wrap``); output pixels whose ray the model does
        not image at all are always ``border_value``.
        """
        if interpolation not in INTERPOLATIONS:
            raise SynthError(f"unknown interpolation {interpolation!r}; "
                             f"use one of {', '.join(INTERPOLATIONS)}")
        if border not in BORDERS:
            raise SynthError(f"unknown border mode {border!r}; use one of {', '.join(BORDERS)}")
        img = np.asarray(image)
        if img.ndim not in (2, 3) or img.size == 0:
            raise SynthError(f"image must be (H, W) or (H, W, C), got shape {img.shape}")
        out = cv2.remap(img, self.map_x, self.map_y, INTERPOLATIONS[interpolation],
                        borderMode=BORDERS[border], borderValue=_scalar(border_value, img))
        if border != "constant":
            out[~self.valid] = border_value
        return out


#: the two tones (RGB, 0-255) of the hatch over the part of a view a model does not image
UNIMAGED_RGB = ((92, 70, 128), (58, 46, 82))


def mark_unimaged(image: np.ndarray, valid: np.ndarray, period: int = 8) -> np.ndarray:
    """A copy of a view ``image`` (H, W[, C]) whose pixels where ``valid`` (H, W) is False
    — rays the model does not image: uncalibrated, or outside the source image — are
    hatched in two violet tones (:data:`UNIMAGED_RGB`; their grey levels for a grey
    image), never plain black, so that they do not read as dark scenery."""
    img = np.array(image, copy=True)
    bad = ~np.asarray(valid, bool)
    if not bad.any():
        return img
    channels = img.shape[2] if img.ndim == 3 else 0
    hatch = _hatch(*bad.shape, channels, img.dtype.str, period)
    try:
        return cv2.copyTo(hatch, bad.view(np.uint8), img)         # ~50× numpy's masked copy
    except cv2.error:                                           # a dtype OpenCV lacks (int64)
        np.copyto(img, hatch, where=bad[:, :, None] if img.ndim == 3 else bad)
        return img


@lru_cache(maxsize=4)
def _hatch(h: int, w: int, channels: int, dtype: str, period: int) -> np.ndarray:
    """(h, w[, channels]) the hatch of :func:`mark_unimaged` in ``dtype`` (read only):
    diagonal stripes of the two tones, RGB in the first 3 channels and opaque alpha in
    any after them, or the tones' grey levels (0 channels: an (h, w) image)."""
    dt = np.dtype(dtype)
    scale = np.iinfo(dt).max / 255.0 if np.issubdtype(dt, np.integer) else 1 / 255.0
    vv, uu = np.mgrid[0:h, 0:w]
    first = ((uu + vv) // max(1, period // 2)) % 2 == 0
    tones = np.asarray(UNIMAGED_RGB, float) * scale                  # (2, 3)
    if channels >= 3:
        px = np.concatenate([tones, np.full((2, channels - 3), 255 * scale)], axis=1)
    else:
        px = np.repeat((tones @ [0.299, 0.587, 0.114])[:, None], max(channels, 1), axis=1)
    out = px.astype(dt)[np.where(first, 0, 1)]                      # (h, w, C)
    out = out if channels else out[:, :, 0]
    out.flags.writeable = False
    return out


def _scalar(value: float, img: np.ndarray):
    channels = 1 if img.ndim == 2 else img.shape[2]
    return (float(value),) * max(channels, 1) + (0.0,) * (4 - max(channels, 1))


def map_from_points(model: CameraModel, size: tuple[int, int], points_fn: PointsFn,
                    step: int = 1, tol: float = DEFAULT_TOL,
                    project: Callable[[np.ndarray], np.ndarray] | None = None,
                    edge: bool = True,
                    inside: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                    nodes: dict | None = None) -> RemapTable:
    """Remap table of an output image of ``size = (W, H)``.

    points_fn(u, v): output pixel coordinates (N,), (N,) -> (N, 3) scene points in
        the model frame seen by those output pixels.
    step: project every ``step``-th pixel and interpolate (see module docstring);
    tol: where the estimated interpolation error exceeds it (px), denser nodes;
    project: points (N, 3) -> source pixels (N, 2), default ``model.project``;
    edge: redo the pixels near the edge of the field of view from denser nodes (else
    they stay invalid, up to 2 ``step`` px wide);
    inside(u, v) -> (N,) bool: source pixels (N,), (N,) where ``project`` is defined
    (a generic model's calibrated area). Given, the nodes beyond the edge of the field
    of view are extrapolated (:func:`_extend`) and a pixel whose interpolation reads one
    is valid where its interpolated source pixel is ``inside``: the edge costs no
    denser nodes, and the valid area's border is off by the map's interpolation error.
    nodes: a dict kept between calls with the same ``size``, ``points_fn`` and
    ``project`` (maps of one view at several ``tol``): the projected nodes of every
    level, so that a finer map only projects the nodes a coarser one did not (the map
    is the same as without it).
    """
    project = model.project if project is None else project
    w, h = int(size[0]), int(size[1])
    if w <= 0 or h <= 0:
        raise SynthError(f"output size must be positive, got {size!r}")
    step = max(1, int(step))
    if step == 1:
        uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        src = project(points_fn(uu.ravel(), vv.ravel())).astype(np.float32)
        map_x, map_y = src[:, 0].reshape(h, w), src[:, 1].reshape(h, w)
    else:
        map_x, map_y = _coarse_map(project, w, h, points_fn, step, float(tol), edge,
                                   inside=inside, nodes=nodes)
    sw, sh = model.image_size
    map_x, map_y = np.ascontiguousarray(map_x), np.ascontiguousarray(map_y)
    # inside the source image (bounds included; NaN is outside: undefined rays are
    # invalid too), in OpenCV: numpy's comparisons and masked writes cost ~10× more
    ok = cv2.inRange(map_x, -0.5, sw - 0.5)
    cv2.bitwise_and(ok, cv2.inRange(map_y, -0.5, sh - 0.5), dst=ok)
    off, far = cv2.bitwise_not(ok), np.full(map_x.shape, -1e6, np.float32)
    cv2.copyTo(far, off, map_x)
    cv2.copyTo(far, off, map_y)
    return RemapTable(map_x, map_y, ok > 0)


@lru_cache(maxsize=16)
def _catmull_rom_weights(n: int, step: int, pad: int) -> tuple[np.ndarray, np.ndarray]:
    """(cols (n, 4) node indices, weights (n, 4)) interpolating pixels 0..n-1 from nodes
    at pixels ``(k - pad) * step`` (Catmull–Rom: exact for quadratics, C1)."""
    s = np.arange(n) / step + pad
    i0 = np.floor(s).astype(int)
    t = (s - i0)[:, None]
    wts = np.hstack([(-t ** 3 + 2 * t ** 2 - t) / 2, (3 * t ** 3 - 5 * t ** 2 + 2) / 2,
                     (-3 * t ** 3 + 4 * t ** 2 + t) / 2, (t ** 3 - t ** 2) / 2])
    return i0[:, None] + np.arange(-1, 3)[None, :], wts


@lru_cache(maxsize=16)
def _catmull_rom(n: int, step: int, pad: int) -> sparse.csr_matrix:
    """(n, n_nodes) sparse matrix of :func:`_catmull_rom_weights`."""
    cols, wts = _catmull_rom_weights(n, step, pad)
    rows = np.repeat(np.arange(n), 4)
    n_nodes = -(-(n - 1) // step) + 1 + 2 * pad
    m = sparse.csr_matrix((wts.ravel().astype(np.float32), (rows, cols.ravel())),
                          shape=(n, n_nodes))
    m.eliminate_zeros()       # a zero weight must not read (and spread) a NaN node
    return m


def _cubic_error(coarse: np.ndarray) -> np.ndarray:
    """(gh, gw) estimate of the Catmull–Rom interpolation error (px) around each node:
    its largest error is about 1/50 of the third difference of the data; 1/32 is used."""
    e = np.zeros(coarse.shape[:2])
    with np.errstate(invalid="ignore"):
        # per channel, then the larger (a max over the last axis of 2 is a slow strided reduction)
        du, dv = (np.maximum(*[np.abs(np.diff(coarse[:, :, k], 3, axis=a)) for k in range(2)])
                  for a in (1, 0))
    e[:, 1:-2] = np.fmax(e[:, 1:-2], np.nan_to_num(du))
    e[:, 2:-1] = np.fmax(e[:, 2:-1], np.nan_to_num(du))
    e[1:-2] = np.fmax(e[1:-2], np.nan_to_num(dv))
    e[2:-1] = np.fmax(e[2:-1], np.nan_to_num(dv))
    return e / 32.0


#: node layers beyond the field of view's edge that :func:`_extend` fills: a pixel's
#: Catmull–Rom stencil reaches 2 nodes past its cell, and the cell past the last valid
#: node may still hold valid pixels
EXTEND_LAYERS = 5


#: weights of the 3 (quadratic) or 4 (cubic) nodes in line that extrapolate the next
EXTRAPOLATE = {2: (3.0, -3.0, 1.0), 3: (4.0, -6.0, 4.0, -1.0)}


def _extend(coarse: np.ndarray, computed: np.ndarray | None = None,
            orders: tuple[int, ...] = (2,)) -> list[np.ndarray]:
    """Copies of node values (gh, gw, 2), one per extrapolation order (2 or 3), with the
    NaN nodes up to :data:`EXTEND_LAYERS` nodes beyond finite ones (among the
    ``computed`` ones, (gh, gw) bool, None: all) filled, layer by layer, by polynomial
    extrapolation along the grid's rows and columns (``3 a - 3 b + c`` from the 3 nodes
    in line, or the cubic from 4; the mean over the directions that have them): the
    continuation that Catmull–Rom, exact for quadratics, reads as it would the map
    itself. Where the quadratic and the cubic continuations differ, the map is not
    quadratic at the nodes' scale there (the difference estimates the quadratic's
    error). The orders share one pass over the candidate nodes."""
    fin = np.isfinite(coarse[:, :, 0])
    r = 2 * EXTEND_LAYERS + 1
    cand = (cv2.dilate(fin.astype(np.uint8), np.ones((r, r), np.uint8)) > 0) & ~fin
    if computed is not None:
        cand &= computed
    cv, cu = np.nonzero(cand)
    m = max(len(EXTRAPOLATE[o]) for o in orders)
    n = len(orders)
    # channels 2j, 2j + 1: the values extended to order orders[j]
    pad = np.pad(np.tile(coarse, (1, 1, n)), ((m, m), (m, m), (0, 0)), constant_values=np.nan)
    w = pad.shape[1]
    flat = pad.reshape(-1, 2 * n)                      # a view: writes reach pad
    at = (cv + m) * w + cu + m                         # flat index of each candidate
    offsets = np.outer([w, -w, 1, -1], np.arange(1, m + 1)).ravel()   # 4 directions × m in line
    todo, open_ = at, np.ones((len(at), n), bool)      # candidates, orders still unfilled
    for _ in range(EXTEND_LAYERS):
        g = flat[todo[:, None] + offsets].reshape(len(todo), 4, m, 2 * n)
        filled = False
        for j, order in enumerate(orders):
            wts = np.asarray(EXTRAPOLATE[order])
            e = np.einsum("kdmc,m->kdc", g[:, :, :len(wts), 2 * j:2 * j + 2], wts)
            ok = np.isfinite(e[:, :, 0])
            cnt = ok.sum(axis=1)
            new = (cnt > 0) & open_[:, j]
            mean = np.einsum("kdc,kd->kc", np.nan_to_num(e[new]), ok[new]) / cnt[new, None]
            flat[todo[new], 2 * j:2 * j + 2] = mean
            open_[new, j] = False
            filled |= bool(new.any())
        left = open_.any(axis=1)
        todo, open_ = todo[left], open_[left]
        if not filled or len(todo) == 0:
            break
    out = []
    for j in range(n):
        o = coarse.copy()
        o[cv, cu] = flat[at, 2 * j:2 * j + 2]
        out.append(o)
    return out


def _nodes(project, points_fn, cu, cv, want, store) -> np.ndarray:
    """(gh, gw, 2) source pixels of the nodes at pixels (cu, cv) (gh, gw) where ``want``
    (gh, gw) bool, NaN elsewhere; ``store`` (values (gh, gw, 2), known (gh, gw) bool) or
    None: nodes projected before are read from it, the new ones are added to it."""
    coarse = np.full(cu.shape + (2,), np.nan)
    if store is None:
        coarse[want] = project(points_fn(cu[want], cv[want]))
        return coarse
    values, known = store
    new = want & ~known
    if new.any():
        values[new] = project(points_fn(cu[new], cv[new]))
        known |= new                      # after the values: a reader never sees it early
    coarse[want] = values[want]
    return coarse


class _Level(NamedTuple):
    """What one level of :func:`_coarse_map` finds before the tolerance is applied.

    out: the two (h, w) float32 interpolated maps (NaN where not imaged or not wanted);
    redo: (h, w) bool pixels to redo near the edge of the field of view, or None;
    extra: (rows, cols) lists of pixels to redo; unsure: (rows, cols, estimated error px)
    of the pixels reading an extrapolated node, or None; imaged: (h, w) bool, where nodes
    beyond the edge of the field of view were extrapolated, the pixels not yet found
    outside it (the others are not refined: a finer level finds them outside too), else
    None; error: (gh, gw) estimated interpolation error
    (px) about each node; iv, iu: the node row / column of each pixel row / column.
    """

    out: list
    redo: np.ndarray | None
    extra: list
    unsure: tuple | None
    imaged: np.ndarray | None
    error: np.ndarray
    iv: np.ndarray
    iu: np.ndarray


def _coarse_map(project, w, h, points_fn, step, tol, edge=True,
                need=None, inside=None, nodes=None) -> tuple[np.ndarray, np.ndarray]:
    """(map_x, map_y) (h, w) float32 from nodes every ``step`` px, Catmull–Rom between.

    need: (h, w) bool, the pixels wanted (None: all, the first level); others may stay
    NaN. Pixels whose interpolation error is estimated above ``tol`` px (at the first
    level; above ``JUMP_PX`` below it), and if ``edge`` pixels that read a NaN node
    near the edge of the field of view, are redone from nodes 4 times denser; below
    step 4 they are projected exactly. nodes: None, or a dict {step: (values, known)}
    of the nodes projected so far (:func:`_nodes`), shared by maps of the same
    ``points_fn`` and ``project`` (of one view at other tolerances), filled in place;
    it keeps the first level's :class:`_Level` too (under ``("level", step)``: it does
    not depend on ``tol``), so that a map at another tolerance starts from it.
    """
    key, keep = ("level", step), nodes is not None and need is None
    lv = nodes.get(key) if keep else None
    if lv is None:
        lv = _level(project, w, h, points_fn, step, edge, need, inside, nodes)
        if keep:
            nodes[key] = lv
    # a kept level is only read
    out = [lv.out[0].copy(), lv.out[1].copy()] if keep else lv.out
    extra = list(lv.extra)
    if lv.unsure is not None:
        vv, uu, err = lv.unsure
        unsure = ~(err <= tol)
        extra.append((vv[unsure], uu[unsure]))
    redo = lv.redo.copy() if keep and lv.redo is not None else lv.redo
    # refine where the map is rough (at the first level; below it only where the map
    # jumps, e.g. across the seam between two cameras of a rig)
    rough = lv.error > (tol if need is None else JUMP_PX)
    if rough.any():
        rough = cv2.dilate(rough.astype(np.uint8), np.ones((3, 3), np.uint8))[lv.iv][:, lv.iu] > 0
        if lv.imaged is not None:
            rough &= lv.imaged
        redo = rough if redo is None else redo | rough
    if redo is None:
        # few pixels, as lists (a mask of the whole image costs more than they do)
        idx = np.unique(np.concatenate([v * w + u for v, u in extra] or [np.zeros(0, int)]))
        vv, uu = np.divmod(idx, w)
        if need is not None:
            vv, uu = vv[need[vv, uu]], uu[need[vv, uu]]
    else:
        for v, u in extra:
            redo[v, u] = True
        if need is not None:
            redo &= need
        vv, uu = np.nonzero(redo)
    if len(vv):
        # a denser level costs ~10 ns a pixel of the whole image plus a projection a node;
        # a pixel projected alone ~1 µs: the level pays off above ~1 % of the pixels
        if step >= 4 and len(vv) > DENSER_SHARE * w * h:
            if redo is None:
                redo = np.zeros((h, w), bool)
                redo[vv, uu] = True
            fx, fy = _coarse_map(project, w, h, points_fn, step // 4, tol, edge, redo, inside,
                                 nodes)
            out[0][vv, uu], out[1][vv, uu] = fx[vv, uu], fy[vv, uu]
        else:
            q = project(points_fn(uu.astype(float), vv.astype(float)))
            out[0][vv, uu], out[1][vv, uu] = q[:, 0], q[:, 1]
    return out[0], out[1]


def _level(project, w, h, points_fn, step, edge, need, inside, nodes) -> _Level:
    """One level of :func:`_coarse_map` up to its tolerance (same arguments)."""
    pad = 2
    gw, gh = -(-(w - 1) // step) + 1 + 2 * pad, -(-(h - 1) // step) + 1 + 2 * pad
    cu, cv = np.meshgrid((np.arange(gw) - pad) * float(step), (np.arange(gh) - pad) * float(step))
    if need is None:
        want = np.ones((gh, gw), bool)
    else:
        want = np.zeros((gh, gw), np.uint8)
        vv, uu = np.nonzero(need)
        want[vv // step + pad, uu // step + pad] = 1          # the cells of the wanted pixels
        # and their Catmull–Rom stencils: nodes -1..+2 of each cell along each axis
        want = cv2.dilate(want, np.ones((4, 4), np.uint8), anchor=(2, 2)) > 0
    store = None if nodes is None else nodes.setdefault(
        step, (np.full((gh, gw, 2), np.nan), np.zeros((gh, gw), bool)))
    coarse = _nodes(project, points_fn, cu, cv, want, store)
    Wu, Wv = _catmull_rom(w, step, pad), _catmull_rom(h, step, pad)
    fin = np.isfinite(coarse[:, :, 0]) & np.isfinite(coarse[:, :, 1])
    computed = None if need is None else want
    grid, cubic = (_extend(coarse, computed, (2, 3)) if inside is not None and not fin.all()
                   else (coarse, None))
    # along u on the node rows (small), then along v to every pixel; float32 like the maps
    c32 = grid.astype(np.float32)
    out = [Wv @ np.ascontiguousarray((Wu @ c32[:, :, c].T).T) for c in range(2)]
    iv = np.floor(np.arange(h) / step).astype(int) + pad
    iu = np.floor(np.arange(w) / step).astype(int) + pad
    redo, extra = None, []      # a (h, w) mask and (rows, cols) lists of pixels to redo
    if edge and not fin.all() and grid is coarse:
        near = cv2.dilate(fin.astype(np.uint8), np.ones((5, 5), np.uint8))
        redo = np.isnan(out[0]) & (near[iv][:, iu] > 0)
    elif edge and grid is not coarse:
        # where too few nodes were in line to extrapolate (a sliver): the cells next to a
        # valid node whose stencil still reads a NaN node
        gap = _stencil_cells(~np.isfinite(grid[:, :, 0]))
        gap &= cv2.dilate(fin.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        extra.append(_cell_pixels(*np.nonzero(gap), step, w, h, pad))
    unsure = imaged = None
    if grid is not coarse:
        # pixels reading an extrapolated node: valid where their source pixel is inside
        added = np.isfinite(grid[:, :, 0]) & ~fin
        band = _stencil_cells(added)
        # beyond 2 nodes from a valid one nothing is imaged (as the edge refinement
        # assumes): not tested
        near = cv2.dilate(fin.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        vv, uu = _cell_pixels(*np.nonzero(band & ~near), step, w, h, pad)
        out[0][vv, uu], out[1][vv, uu] = np.nan, np.nan
        vv, uu = _cell_pixels(*np.nonzero(band & near), step, w, h, pad)
        keep = np.isfinite(out[0][vv, uu])
        if need is not None:
            keep &= need[vv, uu]
        vv, uu = vv[keep], uu[keep]
        outside = ~inside(out[0][vv, uu], out[1][vv, uu])
        # the valid ones whose continuation is uncertain are redone: a node's error is
        # about the quadratic's difference from the cubic (where too few nodes are in line
        # for the cubic, its neighbours' largest), a pixel's at most Σ |weight| × error
        d = np.hypot(*(grid - cubic).transpose(2, 0, 1)).astype(np.float32)
        known = np.isfinite(d)
        k3 = np.ones((3, 3), np.uint8)
        near_d = cv2.dilate(np.where(known, d, 0.0).astype(np.float32), k3)
        d = np.where(known, d, np.where(cv2.dilate(known.astype(np.uint8), k3) > 0, near_d, np.inf))
        d[~np.isfinite(grid[:, :, 0])] = 0.0                    # not read by a finite pixel
        on = ~outside
        err = _interpolate_at(d, vv[on], uu[on], abs(Wu), (h, step, pad), absolute=True)
        unsure = (vv[on], uu[on], err)
        vv, uu = vv[outside], uu[outside]
        out[0][vv, uu], out[1][vv, uu] = np.nan, np.nan
        imaged = np.isfinite(out[0])
    return _Level(out, redo, extra, unsure, imaged, _cubic_error(grid), iv, iu)


def _interpolate_at(nodes: np.ndarray, vv: np.ndarray, uu: np.ndarray, Wu, rows,
                    absolute: bool = False) -> np.ndarray:
    """(K,) Catmull–Rom interpolation of node values (gh, gw) at output pixels (vv, uu)
    (K,): along u on every node row (``Wu``), then along v at those pixels only (``rows``
    = (h, step, pad) of the v weights; ``absolute``: their absolute values); a node of
    zero weight is not read."""
    T = np.ascontiguousarray((Wu @ nodes.T).T).ravel()           # (gh × w)
    cols, wts = _catmull_rom_weights(*rows)
    c, wv = cols[vv], (np.abs(wts) if absolute else wts)[vv]
    w = Wu.shape[0]
    vals = T[np.clip(c, 0, len(T) // w - 1) * w + uu[:, None]]
    with np.errstate(invalid="ignore"):
        return np.where(wv != 0, wv * vals, 0.0).sum(axis=1)


def _stencil_cells(nodes: np.ndarray) -> np.ndarray:
    """(gh, gw) bool: the cells (by lower-left node) whose Catmull–Rom stencil (nodes
    -1..+2 along each axis) holds one of ``nodes`` (gh, gw) bool."""
    return cv2.dilate(nodes.astype(np.uint8), np.ones((4, 4), np.uint8), anchor=(1, 1)) > 0


def _cell_pixels(cv: np.ndarray, cu: np.ndarray, step: int, w: int, h: int, pad: int):
    """(rows, cols) of the output pixels (in the w × h image) of the grid cells whose
    lower-left nodes are at node indices (cv, cu) (K,) of a grid with ``pad`` nodes
    before pixel 0, nodes ``step`` px apart."""
    cv, cu = cv - pad, cu - pad
    o = np.arange(step)
    v = (cv[:, None, None] * step + o[None, :, None]).repeat(step, axis=2).ravel()
    u = (cu[:, None, None] * step + o[None, None, :]).repeat(step, axis=1).ravel()
    ok = (v >= 0) & (v < h) & (u >= 0) & (u < w)
    return v[ok], u[ok]


# --- camera frame of a model -----------------------------------------------------------
def camera_frame(model: CameraModel, samples: int = 33) -> tuple[np.ndarray, np.ndarray]:
    """Optical centre and camera axes of a model, in the model frame.

    Returns (center (3,), R (3, 3)) with ``X_model = center + R @ X_camera``: the
    columns of R are the camera's x (image right), y (image down) and z (forward) axes.
    Parametric models: (0, I). Others: the point nearest (least squares) to rays sampled
    on a ``samples`` x ``samples`` pixel grid; z the ray of the image centre (when it is
    not calibrated: the mean viewing direction of the sampled rays); x and y the
    changes of the ray with u and with v, made orthogonal to z (and y to x).

    R is a rotation when the model has the camera's handedness; for a mirror-image
    solution (planar grids: the camera put on the wrong side of the reference grid) it
    is a reflection, so that a view along R still shows what the camera saw, upright
    and unmirrored.
    """
    if isinstance(model, ParametricModel):
        return np.zeros(3), np.eye(3)
    w, h = model.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, samples), np.linspace(0, h - 1, samples))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = model.unproject(px)
    fin = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    if fin.sum() < 3:
        raise SynthError("the model has too few defined rays to find its camera frame")
    given = getattr(model, "center", None)
    center = (np.asarray(given, float) if given is not None
              else nearest_point_to_rays(o[fin], d[fin]))
    z, du, dv = _centre_ray_and_slopes(model, px[fin], d[fin], max((w - 1) / (samples - 1), 1e-9))
    z = z / np.linalg.norm(z)
    x = du - (du @ z) * z
    x = x / np.linalg.norm(x)
    y = dv - (dv @ z) * z - (dv @ x) * x
    n = np.linalg.norm(y)
    y = np.cross(z, x) if not np.isfinite(n) or n < 1e-12 else y / n
    return center, np.column_stack([x, y, z])


def _centre_ray_and_slopes(model, px, d, step):
    """(direction at the image centre, its change per pixel along u, along v): by central
    differences when the centre and its four neighbours are calibrated, else the mean
    of the sampled unit directions ``d`` (at pixels ``px``) and a least-squares linear
    fit of them over the pixels."""
    w, h = model.image_size
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    offs = np.array([[0, 0], [step, 0], [-step, 0], [0, step], [0, -step]])
    _o, dc = model.unproject(c + offs)
    if np.isfinite(dc).all():
        dc = dc / np.linalg.norm(dc, axis=1, keepdims=True)
        return dc[0], dc[1] - dc[2], dc[3] - dc[4]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    A = np.column_stack([np.ones(len(px)), px - px.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(A, d, rcond=None)
    return d.mean(axis=0), coef[1], coef[2]


def nearest_point_to_rays(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Point (3,) minimising the summed squared distance to rays (N, 3) + (N, 3) unit.

    Solves ``Σ (I - d dᵀ) X = Σ (I - d dᵀ) o``; for rays through one point it is that
    point. With (near-)parallel rays the system is singular and the minimum-norm
    least-squares solution is returned.
    """
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(axis=0)
    b = np.einsum("nij,nj->i", P, origins)
    return np.linalg.lstsq(A, b, rcond=1e-12)[0]


# --- cache ---------------------------------------------------------------------------
class MapCache:
    """Least-recently-used cache of remap tables keyed by (model, parameters).

    The model is keyed by identity (models are immutable) and a reference to it is
    kept with the entry, so an id is never reused while its entry lives. Safe to
    share between threads (two threads may build the same entry once each).
    """

    def __init__(self, maxsize: int = 8):
        self.maxsize = int(maxsize)
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, model, key, build: Callable[[], object]):
        k = (id(model), key)
        with self._lock:
            hit = self._d.get(k)
            if hit is not None and hit[0] is model:
                self._d.move_to_end(k)
                return hit[1]
        value = build()
        with self._lock:
            self._d[k] = (model, value)
            self._d.move_to_end(k)
            while len(self._d) > self.maxsize:
                self._d.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._d.clear()

    def __len__(self) -> int:
        return len(self._d)


DEFAULT_CACHE = MapCache(maxsize=16)


def model_frame(model: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """:func:`camera_frame`, cached in ``DEFAULT_CACHE`` for models without a closed form."""
    if isinstance(model, ParametricModel):
        return camera_frame(model)
    return DEFAULT_CACHE.get(model, ("camera_frame",), lambda: camera_frame(model))
