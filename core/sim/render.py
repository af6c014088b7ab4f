"""Rendering a planar target as any camera sees it: images with exactly known corners.

Synopsis::

    img, corners, ids = render_board(camera, R, t, parse_target("chessboard:9x6:25mm"))
    img                  # (H, W) uint8
    corners              # (N, 2) px, true image of each target point; NaN if not visible
    ids                  # (N,) target point ids

Every pixel near the board (found by a coarse pass with one ray per 4×4 block) is
split into ``supersample``² sub-pixels (a sheared grid: stratified, with distinct
offsets along both axes); each sub-pixel's ray (from
``camera.unproject``: origins and directions, so non-central cameras work alike)
is intersected with the board plane (pose ``X = R X_board + t``); the board's
texture is evaluated at the hit point and the sub-pixels are averaged (box filter
= pixel area integration). Rays that miss the board or go backwards see a uniform grey
background; pixels the camera has no ray for (outside a fisheye's image circle)
are black, as with a real lens. The board is seen from both sides.

Textures (board frame, target units, Z = 0):

* chessboard C×R inner corners, square s: squares (i, j) for i = -1 … C-1,
  j = -1 … R-1 cover [i s, (i+1) s] × [j s, (j+1) s]; square (i, j) is black when
  i + j is even (so the square between corners 0, 1, C, C+1 is black), surrounded
  by a white margin one square wide;
* ChArUco: OpenCV's ``CharucoBoard.generateImage`` picture (black squares and
  markers), sampled bilinearly at ``texture_px`` pixels per square, with a white
  margin one square wide;
* circle grids: black discs of radius :data:`CIRCLE_RADIUS` × the distance between
  neighbouring centres, on white paper reaching one spacing beyond the centres.

Then optional Gaussian blur (``blur_sigma`` px), vignetting (brightness × (1 −
``vignetting`` · (r / r_corner)²)), Gaussian noise (``noise_sigma`` grey levels,
``seed``) and rounding to uint8.

Corners: ``camera.project(R @ X + t)``, NaN where the camera does not image the
point or it falls outside the image.
"""
from __future__ import annotations

import cv2
import numpy as np

from core.targets.targets import Charuco, Chessboard, CircleGrid, Target

BLACK, WHITE, BACKGROUND, OUTSIDE = 25.0, 230.0, 128.0, 0.0
CIRCLE_RADIUS = 0.3  # circle radius / distance between neighbouring centres


def _chessboard_texture(board: Chessboard):
    s, c, r = board.square, board.cols, board.rows

    def tex(x, y):
        i = np.floor(x / s)
        j = np.floor(y / s)
        on_squares = (i >= -1) & (i <= c - 1) & (j >= -1) & (j <= r - 1)
        on_paper = (i >= -2) & (i <= c) & (j >= -2) & (j <= r)
        black = on_squares & ((i + j) % 2 == 0)
        out = np.where(on_paper, WHITE, np.nan)
        return np.where(black, BLACK, out)
    return tex


def _charuco_texture(board: Charuco, texture_px: int):
    sx, sy, s = board.squares_x, board.squares_y, board.square
    picture = board.board().generateImage((sx * texture_px, sy * texture_px), marginSize=0,
                                          borderBits=1)
    picture = BLACK + (WHITE - BLACK) * (picture.astype(np.float64) / 255.0)
    scale = texture_px / s

    def tex(x, y):
        on_paper = (x >= -s) & (x <= (sx + 1) * s) & (y >= -s) & (y <= (sy + 1) * s)
        on_board = (x >= 0) & (x <= sx * s) & (y >= 0) & (y <= sy * s)
        v = _bilinear(picture, np.nan_to_num(x) * scale - 0.5, np.nan_to_num(y) * scale - 0.5)
        return np.where(on_board, v, np.where(on_paper, WHITE, np.nan))
    return tex


def _bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of img (H, W) at pixel coordinates x, y (any shape), edges clamped."""
    h, w = img.shape
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.int64), w - 2)
    y0 = np.minimum(np.floor(y).astype(np.int64), h - 2)
    fx, fy = x - x0, y - y0
    top = img[y0, x0] * (1 - fx) + img[y0, x0 + 1] * fx
    bottom = img[y0 + 1, x0] * (1 - fx) + img[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def _circles_texture(board: CircleGrid):
    s, c, r = board.spacing, board.cols, board.rows
    step = s * np.sqrt(2.0) if board.asymmetric else s       # nearest-neighbour distance
    radius = CIRCLE_RADIUS * step
    lo = board.points[:, :2].min(axis=0) - s
    hi = board.points[:, :2].max(axis=0) + s

    def tex(x, y):
        j = np.clip(np.round(y / s), 0, r - 1)                 # the nearest row suffices:
        odd = (j % 2) if board.asymmetric else 0               # radius < half the row step
        i = np.clip(np.round((x / s - odd) / (2 if board.asymmetric else 1)), 0, c - 1)
        cx = ((2 * i + odd) if board.asymmetric else i) * s
        inside = (x - cx) ** 2 + (y - j * s) ** 2 <= radius ** 2
        on_paper = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
        return np.where(on_paper, np.where(inside, BLACK, WHITE), np.nan)
    return tex


def board_texture(board: Target, texture_px: int = 96):
    """Function (x, y) board coordinates (any shape) → grey level, NaN off the board."""
    if isinstance(board, Chessboard):
        return _chessboard_texture(board)
    if isinstance(board, Charuco):
        return _charuco_texture(board, texture_px)
    if isinstance(board, CircleGrid):
        return _circles_texture(board)
    raise ValueError(f"cannot render target {board.spec}: only chessboards, ChArUco boards "
                     f"and circle grids are rendered")


def board_corners(camera, R, t, board: Target, image_size=None) -> np.ndarray:
    """(N, 2) true pixels of the board's points; NaN where not visible in the image."""
    w, h = image_size or camera.image_size
    X = np.asarray(board.points, float) @ np.asarray(R, float).T + np.asarray(t, float).reshape(3)
    px = np.asarray(camera.project(X), float).reshape(-1, 2)
    ok = (np.isfinite(px).all(axis=1) & (px[:, 0] >= -0.5) & (px[:, 0] <= w - 0.5)
          & (px[:, 1] >= -0.5) & (px[:, 1] <= h - 0.5))
    px[~ok] = np.nan
    return px


def render_board(camera, R, t, board: Target, image_size=None, supersample: int = 3,
                 blur_sigma: float = 0.0, vignetting: float = 0.0, noise_sigma: float = 0.0,
                 seed=None, texture_px: int = 96, chunk: int = 1 << 20):
    """Render ``board`` at pose (R (3, 3), t (3,)) through ``camera`` (any CameraModel).

    image_size: (width, height) px, default ``camera.image_size``.
    Returns (image (H, W) uint8, true corners (N, 2) px with NaN rows where not
    visible, ids (N,) int64) — see the module docstring.
    """
    R = np.asarray(R, float).reshape(3, 3)
    t = np.asarray(t, float).reshape(3)
    w, h = (int(v) for v in (image_size or camera.image_size))
    s = int(supersample)
    if s < 1 or w < 1 or h < 1:
        raise ValueError("supersample and image size must be positive")
    tex = board_texture(board, texture_px)

    def shade(pixels):
        """(M, 2) sample positions → (M,) grey levels (board, background or outside)."""
        o, d = camera.unproject(pixels)
        o = np.asarray(o, float)
        d = np.asarray(d, float)
        with np.errstate(invalid="ignore", divide="ignore"):
            lam = ((t - o) @ R[:, 2]) / (d @ R[:, 2])
            xb = (o + lam[:, None] * d - t) @ R                 # board coordinates
            val = tex(xb[:, 0], xb[:, 1])
        val = np.where(np.isfinite(lam) & (lam > 0) & np.isfinite(val), val, BACKGROUND)
        return np.where(np.isfinite(d).all(axis=1), val, OUTSIDE)

    # coarse pass (one ray per g×g block) to find where the board is, then every pixel
    # of the blocks that see it or touch one that does, supersampled
    g = 4
    cu = np.minimum(np.arange(0, w, g) + (g - 1) / 2, w - 1)
    cv_ = np.minimum(np.arange(0, h, g) + (g - 1) / 2, h - 1)
    cuu, cvv = np.meshgrid(cu, cv_)
    coarse = shade(np.stack([cuu.ravel(), cvv.ravel()], 1)).reshape(cuu.shape)
    hit = (coarse != BACKGROUND) & (coarse != OUTSIDE)
    hit = cv2.dilate(hit.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    mask = np.kron(hit, np.ones((g, g), bool))[:h, :w]
    img = np.full((h, w), BACKGROUND)
    vs, us = np.nonzero(~mask)                 # off the board: one ray per pixel
    for k in range(0, len(us), chunk):
        pu, pv = us[k:k + chunk], vs[k:k + chunk]
        o, d = camera.unproject(np.stack([pu, pv], 1).astype(float))
        img[pv, pu] = np.where(np.isfinite(np.asarray(d, float)).all(axis=1), BACKGROUND, OUTSIDE)
    vs, us = np.nonzero(mask)
    # sheared s×s grid ("n-rooks"): stratified, and all s² offsets distinct along u and
    # along v, so an edge parallel to the pixel grid is resolved to 1/s² px, not 1/s
    i, j = (a.ravel() for a in np.meshgrid(np.arange(s), np.arange(s)))
    ou = (i * s + j + 0.5) / (s * s) - 0.5
    ov = (j * s + i + 0.5) / (s * s) - 0.5
    step = max(1, chunk // (s * s))
    for k in range(0, len(us), step):
        pu, pv = us[k:k + step], vs[k:k + step]
        sub = np.stack([(pu[:, None] + ou[None, :]).ravel(),
                        (pv[:, None] + ov[None, :]).ravel()], axis=1)
        img[pv, pu] = shade(sub).reshape(len(pu), s * s).mean(1)
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), float(blur_sigma))
    if vignetting > 0:
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2
                                                                   + ((h - 1) / 2) ** 2)
        img = img * (1.0 - float(vignetting) * r2)
    if noise_sigma > 0:
        img = img + np.random.default_rng(seed).normal(0.0, float(noise_sigma), img.shape)
    image = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return image, board_corners(camera, R, t, board, (w, h)), board.ids.copy()


def facing_pose(board: Target, direction, distance: float, tilt=(0.0, 0.0, 0.0)):
    """Pose (R (3, 3), t (3,)) putting the board's centre at ``distance`` along
    ``direction`` (3,) from the origin, facing it, then rotated by ``tilt`` (3,)
    degrees (a rotation vector in the board frame)."""
    z = np.asarray(direction, float).reshape(3)
    z = z / np.linalg.norm(z)
    a = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1) @ cv2.Rodrigues(np.radians(
        np.asarray(tilt, float).reshape(3)))[0]
    centre = 0.5 * (board.points.min(axis=0) + board.points.max(axis=0))
    return R, z * float(distance) - R @ centre


def direction(theta_deg: float, phi_deg: float) -> np.ndarray:
    """Unit vector (3,) at polar angle theta from +z, azimuth phi from +x (degrees)."""
    th, ph = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
