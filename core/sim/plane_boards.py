"""Chessboard-like views of a plane by a radially symmetric camera: sparse corner matches
on short arcs of the distortion circles, as real calibration boards give (for the
distortion-centre search of docs/algorithms.md §9.4).

Synopsis::

    cam, fr = radial_camera("fisheye", (1024, 768), centre_offset=(3, -2))
    corners = board_corners(cam, fr, n_views=6, seed=0, noise_px=0.3)   # [(N_j, 2)] px, NaN unseen
    pairs = consecutive_pairs(corners)                  # ViewPairs of every view with the next
    arcs = arc_spans_deg(corners, fr.centre)            # (n_views,) azimuth span of each board

The board (``cols`` × ``rows`` corners, pitch ``pitch`` model units) lies on the world
plane Z = 0 of :func:`~.plane_views.plane_views`, off the symmetry axis (its near edge
``offset`` units from it, at the first view's distance of 6 units): each view, tilted and
displaced, sees it in one sector of the image, a short arc of most distortion circles.
"""
from __future__ import annotations

import numpy as np

from ..models.base import CameraModel
from ..selfcal import ViewPair
from .plane_views import ThesisFrame, plane_views


def board_corners(camera: CameraModel, frame: ThesisFrame, n_views: int = 6, seed: int = 0,
                  noise_px: float = 0.0, cols: int = 9, rows: int = 6, pitch: float = 0.8,
                  offset: float = 0.8, tilt_deg: float = 35.0) -> list[np.ndarray]:
    """Per view the board's corner pixels (cols · rows, 2) px, in one corner order, with
    Gaussian noise ``noise_px`` per coordinate; NaN where a corner is not seen."""
    views = plane_views(camera, frame, n_views, seed=seed, tilt_deg=tilt_deg)
    rng = np.random.default_rng(seed + 1000)
    u, v = np.meshgrid(offset + pitch * np.arange(cols), pitch * (np.arange(rows) - (rows - 1) / 2))
    X = np.column_stack([u.ravel(), v.ravel(), np.zeros(u.size)])
    out = []
    for R, t in zip(views.R, views.t):
        Xc = X @ R.T + t
        px = camera.project(Xc)
        o, d = camera.unproject(px)
        with np.errstate(invalid="ignore"):
            seen = camera.in_image(px) & (np.einsum("ij,ij->i", Xc - o, d) > 0)
        px = px + noise_px * rng.standard_normal(px.shape)
        px[~seen] = np.nan
        out.append(px)
    return out


def consecutive_pairs(corners: list[np.ndarray], min_common: int = 12) -> list[ViewPair]:
    """Every view with the next, matched by corner index (those seen in both); pairs
    with fewer than ``min_common`` common corners are skipped."""
    out = []
    for a, b in zip(corners[:-1], corners[1:]):
        ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
        if ok.sum() >= min_common:
            out.append(ViewPair(a[ok], b[ok]))
    return out


def arc_spans_deg(corners: list[np.ndarray], centre) -> np.ndarray:
    """(n_views,) deg: the azimuth range about ``centre`` that each view's board covers
    (the longest arc of a distortion circle it can hold)."""
    spans = []
    for px in corners:
        d = px[np.isfinite(px).all(axis=1)] - np.asarray(centre, float)
        az = np.sort(np.arctan2(d[:, 1], d[:, 0]))
        gaps = np.diff(np.concatenate([az, az[:1] + 2 * np.pi]))
        spans.append(np.degrees(2 * np.pi - gaps.max()) if len(az) > 1 else 0.0)
    return np.array(spans)
