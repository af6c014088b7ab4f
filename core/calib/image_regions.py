"""Image regions of a rig recorded as one image (a stereo pair side by side, a
multi-sensor frame): the rectangles each imaged by one sub-camera, found from the data
or given by the user (the smooth line models fit one field per region:
:mod:`core.models.spline_lines`).

The rule (:func:`find_regions`), from the observations alone:

* a target point observed twice in one image is seen by two sub-cameras: the two
  pixels (a *duplicate pair*) lie in different regions;
* neighbouring target points (target distance the board's spacing) observed close
  together (a *short link*: at most ``LINK_RATIO`` × the image's median link length)
  are seen by the same sub-camera: a sub-camera images a board smoothly, so its lattice
  has no jumps, while a link between two sub-cameras' images jumps across the frame;
* a region holding at least ``MIN_PAIRS`` duplicate pairs is split by an axis-aligned
  line, at the position cutting the fewest short links and, among those, separating the
  most duplicate pairs (in the widest gap between observations; on a pixel edge when
  one lies in it); the split is kept when it cuts at most ``CUT_FRACTION`` of the
  region's short links (else the duplicates do not come from tiles: no split), and
  each side is split again the same way.

A single camera has no duplicate pairs: no regions. Sub-cameras whose views do not
overlap give no duplicates either: the user gives the regions (:func:`parse_regions`).

Rectangles are (u0, v0, u1, v1) px in pixel-edge coordinates (the image is
[−0.5, w − 0.5] × [−0.5, h − 0.5]).
"""
from __future__ import annotations

import re

import numpy as np
from scipy.spatial import cKDTree

from core.calib.errors import CalibrationError
from core.models.base import ModelError
from core.models.spline_lines import check_regions

#: a link longer than this × the image's median link is a jump between sub-cameras
#: (a smooth camera's lattice varies slowly: neighbouring squares differ by far less)
LINK_RATIO = 2.0
#: duplicate pairs a region must hold to be split (one or two could be mislabelled
#: corners; two overlapping sub-cameras share dozens)
MIN_PAIRS = 3
#: short links a split may cut, as a fraction of the region's (corners within the
#: noise of the seam, detected on its far side)
CUT_FRACTION = 0.01


def duplicate_pairs(pixels: np.ndarray, points: np.ndarray, image_index: np.ndarray) -> np.ndarray:
    """(P, 2, 2) pixel pairs of the same target point (points (N, 3)) observed twice in
    one image (image_index (N,)); pixels (N, 2)."""
    key = np.column_stack([image_index, points])
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = []
    for g in np.flatnonzero(counts > 1):
        m = np.flatnonzero(inv == g)
        out += [(pixels[a], pixels[b]) for i, a in enumerate(m) for b in m[i + 1:]]
    return np.array(out, float).reshape(-1, 2, 2)


def short_links(pixels: np.ndarray, points: np.ndarray, image_index: np.ndarray) -> np.ndarray:
    """(L, 2) index pairs of the observations of neighbouring target points (their distance within 1 % of
    the image's target spacing, the median nearest-neighbour distance) in one image —
    each observation linked to the nearest observation of each neighbour (a point seen
    twice links to the image beside it) — at most ``LINK_RATIO`` × the image's median
    link apart."""
    out = []
    for k in np.unique(image_index):
        m = np.flatnonzero(image_index == k)
        X, px = points[m], pixels[m]
        uniq, uid = np.unique(X, axis=0, return_inverse=True)
        uid = uid.ravel()
        if len(uniq) < 2:
            continue
        spacing = float(np.median(cKDTree(uniq).query(uniq, k=2)[0][:, 1]))
        pairs = cKDTree(X).query_pairs(1.01 * spacing, output_type="ndarray")
        if not len(pairs):
            continue
        pairs = pairs[np.linalg.norm(X[pairs[:, 0]] - X[pairs[:, 1]], axis=1) > 0.99 * spacing]
        pairs = np.concatenate([pairs, pairs[:, ::-1]])
        length = np.linalg.norm(px[pairs[:, 0]] - px[pairs[:, 1]], axis=1)
        order = np.lexsort((length, uid[pairs[:, 1]], pairs[:, 0]))
        pairs, length = pairs[order], length[order]
        key = pairs[:, 0] * len(uniq) + uid[pairs[:, 1]]
        first = np.r_[True, key[1:] != key[:-1]]          # the nearest image of each neighbour
        pairs, length = np.sort(pairs[first], axis=1), length[first]
        pairs, idx = np.unique(pairs, axis=0, return_index=True)
        length = length[idx]
        if len(length):
            out.append(m[pairs[length <= LINK_RATIO * np.median(length)]])
    return np.concatenate(out) if out else np.zeros((0, 2), int)


def _inside(pairs: np.ndarray, rect) -> np.ndarray:
    u0, v0, u1, v1 = rect
    p = pairs.reshape(-1, 2)
    ok = (p[:, 0] >= u0) & (p[:, 0] <= u1) & (p[:, 1] >= v0) & (p[:, 1] <= v1)
    return ok.reshape(-1, 2).all(axis=1)


def _best_split(rect, pixels, dups, links):
    """(cuts, -separated, axis, position) of the best split of ``rect`` (module
    docstring), or None when no position separates a duplicate pair."""
    best = None
    for axis in (0, 1):
        lo_r, hi_r = rect[axis], rect[axis + 2]
        x = np.unique(pixels[(pixels[:, axis] > lo_r) & (pixels[:, axis] < hi_r), axis])
        if len(x) < 2:
            continue
        c = 0.5 * (x[1:] + x[:-1])
        gap = np.diff(x)
        dl, dh = np.sort(dups[:, :, axis], axis=1).T
        ll, lh = np.sort(links[:, :, axis], axis=1).T
        sep = (np.searchsorted(np.sort(dl), c) - np.searchsorted(np.sort(dh), c))
        cut = (np.searchsorted(np.sort(ll), c) - np.searchsorted(np.sort(lh), c))
        ok = sep > 0
        if not ok.any():
            continue
        score = np.where(ok, cut, np.inf)
        m = score == score.min()
        m &= sep == sep[m].max()
        j = np.flatnonzero(m)[np.argmax(gap[m])]
        pos = c[j]
        edge = np.round(pos + 0.5) - 0.5                 # a pixel edge in the gap, if any
        if x[j] < edge < x[j + 1]:
            pos = float(edge)
        cand = (int(cut[j]), -int(sep[j]), axis, float(pos))
        if best is None or cand[:2] < best[:2]:
            best = cand
    return best


def split_regions(rect, pixels, dups, links) -> list[tuple]:
    """The rectangles of ``rect`` after the recursive splits of the module docstring
    (pixels (N, 2) every observation; dups, links (·, 2, 2) pixel pairs)."""
    inside = _inside(dups, rect)
    if inside.sum() < MIN_PAIRS:
        return [rect]
    u0, v0, u1, v1 = rect
    pm = ((pixels[:, 0] >= u0) & (pixels[:, 0] <= u1) & (pixels[:, 1] >= v0) & (pixels[:, 1] <= v1))
    lk = links[_inside(links, rect)]
    best = _best_split(rect, pixels[pm], dups[inside], lk)
    if best is None or best[0] > CUT_FRACTION * len(lk):
        return [rect]
    _, _, axis, pos = best
    a, b = list(rect), list(rect)
    a[axis + 2], b[axis] = pos, pos
    return (split_regions(tuple(a), pixels, dups, links)
            + split_regions(tuple(b), pixels, dups, links))


def find_regions(pixels: np.ndarray, points: np.ndarray, image_index: np.ndarray,
                 size) -> tuple:
    """The regions (tuple of rectangles) the observations call for (module docstring);
    () when the image is one region. pixels (N, 2) px, points (N, 3) target
    coordinates, image_index (N,), size (w, h) px."""
    w, h = size
    dups = duplicate_pairs(pixels, points, image_index)
    if len(dups) < MIN_PAIRS:
        return ()
    links = pixels[short_links(pixels, points, image_index)]
    rects = split_regions((-0.5, -0.5, w - 0.5, h - 0.5), pixels, dups, links)
    return tuple(rects) if len(rects) > 1 else ()


def parse_regions(spec, size) -> tuple | None:
    """The user's regions: None or "auto" → None (found from the data); "none" or "1x1"
    → () (one region); "CxR" → C × R equal tiles (C across, R down, boundaries on pixel
    edges); a sequence of rectangles (u0, v0, u1, v1) px, checked as the model checks
    them (:func:`core.models.spline_lines.check_regions`). Raises
    CalibrationError on anything else."""
    if spec is None or (isinstance(spec, str) and spec.strip().lower() == "auto"):
        return None
    w, h = size
    if isinstance(spec, str):
        s = spec.strip().lower()
        if s == "none":
            return ()
        m = re.fullmatch(r"(\d+)\s*x\s*(\d+)", s)
        if not m or int(m[1]) < 1 or int(m[2]) < 1:
            raise CalibrationError(f"regions must be 'auto', 'none', tiles 'CxR' (e.g. '2x1') "
                                   f"or rectangles (u0, v0, u1, v1), got {spec!r}")
        nc, nr = int(m[1]), int(m[2])
        if nc == nr == 1:
            return ()
        eu = [round(i * w / nc) - 0.5 for i in range(nc + 1)]
        ev = [round(j * h / nr) - 0.5 for j in range(nr + 1)]
        return tuple((eu[i], ev[j], eu[i + 1], ev[j + 1]) for j in range(nr) for i in range(nc))
    try:
        return check_regions(spec, size, "the")
    except ModelError as e:
        raise CalibrationError(str(e)) from None


def stray_observations(pixels: np.ndarray, points: np.ndarray, image_index: np.ndarray,
                       regions) -> np.ndarray:
    """(N,) bool: observations in another region than most of their short links lead to
    (a corner within the noise of a seam, found on its far side: the region's field
    cannot fit it); none without regions."""
    stray = np.zeros(len(pixels), bool)
    if not regions:
        return stray
    reg = np.full(len(pixels), -1)
    for r, rect in reversed(list(enumerate(regions))):
        reg[_inside(np.repeat(pixels, 2, axis=0).reshape(-1, 2, 2), rect)] = r
    links = short_links(pixels, points, image_index)
    both = np.concatenate([links, links[:, ::-1]])
    across = reg[both[:, 0]] != reg[both[:, 1]]
    n_all = np.bincount(both[:, 0], minlength=len(pixels))
    n_across = np.bincount(both[:, 0], across.astype(int), minlength=len(pixels))
    return 2 * n_across > n_all
