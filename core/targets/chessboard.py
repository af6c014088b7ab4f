"""Finding a chessboard with OpenCV and labelling its corners (the leaf both
:mod:`core.targets.detect` and :mod:`core.targets.rectify` build on).

    px, method = find_chessboard(gray, (9, 6))              # (54, 2) px or None, "classic"/"sb"
    grid = canonical_grid(gray, px.reshape(6, 9, 2))        # (6, 9, 2), the target's labelling
    w = edge_width(gray, (9, 6), grid.reshape(-1, 2))       # px, OpenCV's edge sharpness figure
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE


def find_chessboard(gray, size, sb_flags=SB_FLAGS, classic=True, refine=True, sb=True):
    """Corners (C*R, 2) of a C×R chessboard in ``gray`` or None, and the method name.

    The classic ``findChessboardCorners`` first (if ``classic``; + ``cornerSubPix``
    if ``refine``), then ``findChessboardCornersSB`` (if ``sb``). Order as OpenCV
    returns it (see :func:`canonical_grid`).
    """
    if classic:
        ok, c = cv2.findChessboardCorners(gray, size, flags=CLASSIC_FLAGS)
        if ok:
            c = c.reshape(-1, 2).astype(float)
            return (subpix(gray, c, size) if refine else c), "classic"
    if sb:
        ok, c = cv2.findChessboardCornersSB(gray, size, flags=sb_flags)
        if ok:
            return c.reshape(-1, 2).astype(float), "sb"
    return None, ""


SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.001)


def _spacing(px: np.ndarray, size) -> np.ndarray:
    """(N,) distance of each grid point to its nearest grid neighbour (px)."""
    c, r = size
    g = px.reshape(r, c, 2)
    big = np.full((r, c), np.inf)
    dx = np.linalg.norm(np.diff(g, axis=1), axis=2)
    dy = np.linalg.norm(np.diff(g, axis=0), axis=2)
    big[:, :-1] = np.minimum(big[:, :-1], dx)
    big[:, 1:] = np.minimum(big[:, 1:], dx)
    big[:-1, :] = np.minimum(big[:-1, :], dy)
    big[1:, :] = np.minimum(big[1:, :], dy)
    return big.ravel()


def _subpix_window(px: np.ndarray, size) -> int:
    """Half-window for cornerSubPix: half the smallest corner spacing, 2 … 15 px.

    (On rendered pinhole, fisheye and catadioptric views, half the spacing gave the
    smallest errors of 1/2 … 1/5: median 0.06-0.07 px against 0.08-0.09 at 1/3.)"""
    s = float(np.min(_spacing(px, size))) if size else 10.0
    return int(np.clip(s / 2.0, 2, 15))


def subpix(gray, px: np.ndarray, size, criteria=SUBPIX_CRITERIA) -> np.ndarray:
    """``cornerSubPix`` of corners (C*R, 2) of a C×R grid, window :func:`_subpix_window`."""
    win = _subpix_window(px, size)
    c = cv2.cornerSubPix(gray, px.astype(np.float32).reshape(-1, 1, 2), (win, win), (-1, -1),
                         criteria)
    return c.reshape(-1, 2).astype(float)


def edge_width(gray, size, px: np.ndarray) -> float:
    """OpenCV's chessboard edge width (``estimateChessboardSharpness``: the mean width in
    px of the black-to-white transitions across the square edges; smaller is sharper) of
    the C×R grid ``px`` (C*R, 2) in ``gray`` (H, W); NaN where OpenCV cannot measure it.
    Not part of detection (it costs as much as the corner refinement): asked for by
    Review for the image on show."""
    try:
        s, _ = cv2.estimateChessboardSharpness(gray, tuple(size),
                                               np.asarray(px, np.float32).reshape(-1, 1, 2))
    except cv2.error:
        return float("nan")
    return float(s[0])


def canonical_grid(gray, grid: np.ndarray, mirrored: bool = False,
                   colours: bool = True) -> np.ndarray:
    """Relabel a detected (R, C, 2) grid so its order follows the target's convention.

    Among the flips (and transposes when R == C) keeps the one whose even squares
    (square (0, 0) lies between corners 0, 1, C, C+1) are the dark ones (if
    ``colours``), then the one whose handedness in the image is ``mirrored``, then
    the one with corner 0 nearest the image's top-left corner. Returns (R, C, 2).

    A planar board relabelled by an in-plane flip is the same board turned over, so
    every choice is geometrically valid; the rule only makes the labels consistent.
    """
    r, c = grid.shape[:2]
    # the squares' grey levels are sampled once: reversing the columns (rows) of the
    # grid keeps the parity i + j of every square iff there is an odd number of columns
    # (rows) of squares, so a relabelling's even squares are the grid's even or odd
    # ones, and a transpose keeps them; a flip or a transpose reverses the handedness,
    # so it too is measured once
    if colours:
        lum, even = _square_means(gray, grid), _even_squares(r - 1, c - 1)
        m_even, m_odd = lum[even].mean(), lum[~even].mean()
        dark = {True: bool(m_even < m_odd), False: bool(m_odd < m_even)}   # by `same`
    keep_c, keep_r = (c - 1) % 2 == 1, (r - 1) % 2 == 1
    hand = _handedness(grid)
    whole, back = slice(None), slice(None, None, -1)
    cands = [(grid[f], same, sign * hand) for f, same, sign in (
        ((whole, whole), True, 1), ((whole, back), keep_c, -1), ((back, whole), keep_r, -1),
        ((back, back), keep_c == keep_r, 1))]
    if r == c:
        cands += [(g.transpose(1, 0, 2), same, -h) for g, same, h in cands]
    best, best_key = grid, None
    for g, same, h in cands:
        colour_bad = bool(colours) and not dark[same]
        hand_bad = (h < 0) != bool(mirrored)
        # ties (a board symmetric under a half turn): corner 0 nearest the image's top left
        key = (colour_bad, hand_bad, float(g[0, 0, 0] + g[0, 0, 1]))
        if best_key is None or key < best_key:
            best, best_key = g, key
    return np.ascontiguousarray(best)


def _handedness(g: np.ndarray) -> float:
    """Median sign of (x step) × (y step) over the grid: > 0 for a non-mirrored view."""
    a = g[:-1, 1:] - g[:-1, :-1]
    b = g[1:, :-1] - g[:-1, :-1]
    return float(np.median(np.sign(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])))


def _square_means(gray, g: np.ndarray) -> np.ndarray:
    """(R-1, C-1) grey level at the centre of each square of grid ``g`` (R, C, 2)
    (bilinear, in the image's own type: no full-image conversion)."""
    centres = 0.25 * (g[:-1, :-1] + g[:-1, 1:] + g[1:, :-1] + g[1:, 1:])
    return cv2.remap(gray, centres[..., 0].astype(np.float32), centres[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(float)


@lru_cache(maxsize=16)
def _even_squares(rows: int, cols: int) -> np.ndarray:
    """(rows, cols) bool: the squares (i + j) even; cached, read-only."""
    j, i = np.mgrid[0:rows, 0:cols]
    even = (i + j) % 2 == 0
    even.setflags(write=False)
    return even
