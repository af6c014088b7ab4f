"""Maps over the image that show where a calibration is supported and where it is biased.

* :func:`binned_residuals`: the mean residual vector per image cell (mrcal's binned
  residuals): a model's systematic error shows as a smooth field, noise averages out;
* :func:`coverage`: detections per cell over the sensor and the image corners that no
  observation reaches (what MATLAB's and caliscope's coverage views warn about);
* :func:`projection_difference`: how far two models project the same rays apart
  (mrcal's ``show-projection-diff``), after the rotation that best aligns their frames.

Pixels are ``(u, v)`` with the origin at the centre of the top-left pixel
(docs/conventions.md); cells are ``cell_px`` squares from the image's top-left corner.

Synopsis::

    b = binned_residuals(pixels, residuals, (w, h), cell_px=50)   # b.mean (ny, nx, 2) px
    c = coverage(pixels, (w, h))                                  # c.counts, c.warning
    d = projection_difference(cal_a.model, cal_b.model, step=16)  # d.diff_px (H', W')
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.calib.errors import CalibrationError

#: a corner region is this fraction of the image width and height
CORNER_FRACTION = 0.15
CORNER_NAMES = ("top-left", "top-right", "bottom-left", "bottom-right")


@dataclass(frozen=True)
class CellGrid:
    """u_edges (nx+1,), v_edges (ny+1,) px: the cells' boundaries."""

    u_edges: np.ndarray
    v_edges: np.ndarray

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(nx,), (ny,) cell centres px."""
        return ((self.u_edges[1:] + self.u_edges[:-1]) / 2,
                (self.v_edges[1:] + self.v_edges[:-1]) / 2)


def cell_grid(image_size, cell_px: float) -> CellGrid:
    """Square cells of ``cell_px`` px over an image of ``image_size`` (w, h) px; the last
    row and column are cut at the image border."""
    w, h = (int(x) for x in image_size)
    if w <= 0 or h <= 0:
        raise CalibrationError(f"the image size must be positive, got {tuple(image_size)}")
    if not np.isfinite(cell_px) or cell_px <= 0:
        raise CalibrationError(f"the cell size must be a positive px value, got {cell_px!r}")

    def edges(n):
        e = np.arange(0.0, n, cell_px) - 0.5
        return np.append(e, n - 0.5)

    return CellGrid(edges(w), edges(h))


def _points(a, dim: int, what: str) -> np.ndarray:
    p = np.asarray(a, float).reshape(-1, dim) if np.size(a) else np.zeros((0, dim))
    if p.ndim != 2 or p.shape[1] != dim:
        raise CalibrationError(f"{what} must have shape (N, {dim})")
    return p


@dataclass(frozen=True)
class BinnedResiduals:
    """grid: the cells; mean (ny, nx, 2) px: mean residual vector (projected − observed)
    per cell, NaN where fewer than ``min_count`` observations fall; count (ny, nx)."""

    grid: CellGrid
    mean: np.ndarray
    count: np.ndarray
    min_count: int

    def magnitude(self) -> np.ndarray:
        """(ny, nx) length px of the mean vectors."""
        return np.linalg.norm(self.mean, axis=-1)


def binned_residuals(pixels, residuals, image_size, cell_px: float = 50.0,
                     min_count: int = 3) -> BinnedResiduals:
    """Mean residual vector per cell of the observed ``pixels`` (N, 2) px, residuals
    (N, 2) px; rows with a non-finite entry are left out."""
    p, r = _points(pixels, 2, "pixels"), _points(residuals, 2, "residuals")
    if len(p) != len(r):
        raise CalibrationError(f"{len(p)} pixels but {len(r)} residuals")
    ok = np.isfinite(p).all(axis=1) & np.isfinite(r).all(axis=1)
    p, r = p[ok], r[ok]
    g = cell_grid(image_size, cell_px)
    count = np.histogram2d(p[:, 1], p[:, 0], bins=(g.v_edges, g.u_edges))[0]
    sums = [np.histogram2d(p[:, 1], p[:, 0], bins=(g.v_edges, g.u_edges), weights=r[:, k])[0]
            for k in (0, 1)]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.stack(sums, axis=-1) / count[..., None]
    mean[count < max(1, int(min_count))] = np.nan
    return BinnedResiduals(g, mean, count.astype(int), int(min_count))


@dataclass(frozen=True)
class Coverage:
    """grid: the cells; counts (ny, nx): detections per cell; corners: name → number of
    detections in that corner region (CORNER_FRACTION of w and h); covered: fraction of
    cells with at least one detection."""

    grid: CellGrid
    counts: np.ndarray
    corners: dict
    covered: float

    def empty_corners(self) -> list[str]:
        return [n for n in CORNER_NAMES if self.corners[n] == 0]

    @property
    def warning(self) -> str | None:
        """"no observations near the corners: …" when a corner region has none."""
        empty = self.empty_corners()
        return f"no observations near the corners: {', '.join(empty)}" if empty else None


def coverage(pixels, image_size, cell_px: float = 40.0,
             corner_fraction: float = CORNER_FRACTION) -> Coverage:
    """Where the detections ``pixels`` (N, 2) px fall over an image of ``image_size``."""
    p = _points(pixels, 2, "pixels")
    p = p[np.isfinite(p).all(axis=1)]
    g = cell_grid(image_size, cell_px)
    counts = np.histogram2d(p[:, 1], p[:, 0], bins=(g.v_edges, g.u_edges))[0].astype(int)
    w, h = (float(x) for x in image_size)
    left, top = p[:, 0] < corner_fraction * w - 0.5, p[:, 1] < corner_fraction * h - 0.5
    right, bottom = p[:, 0] > (1 - corner_fraction) * w - 0.5, p[:, 1] > (1 - corner_fraction) * h - 0.5
    masks = (top & left, top & right, bottom & left, bottom & right)
    corners = {n: int(m.sum()) for n, m in zip(CORNER_NAMES, masks)}
    return Coverage(g, counts, corners, float(np.mean(counts > 0)))


@dataclass(frozen=True)
class ProjectionDiff:
    """u (W',), v (H',) sample pixels; diff_px (H', W'): distance between a pixel and
    where model b projects model a's ray through it (NaN where either model has no
    ray there); rotation (3, 3): the a → b frame rotation (or reflection) fitted;
    distance: where the rays were compared (None: at infinity)."""

    u: np.ndarray
    v: np.ndarray
    diff_px: np.ndarray
    rotation: np.ndarray
    distance: float | None


def best_orthogonal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) orthogonal Q minimising Σ‖Q aᵢ − bᵢ‖² over the rows of a, b (N, 3): a
    rotation, or a reflection when b is a's mirror image (a generic model solved on the
    wrong side of its reference board, docs/algorithms.md)."""
    U, _s, Vt = np.linalg.svd(b.T @ a)
    return U @ Vt


def projection_difference(model_a, model_b, step: int = 16,
                          distance: float | None = None) -> ProjectionDiff:
    """Projection difference between two models of the same image size.

    Rays of a at sample pixels every ``step`` px are turned into b's frame by the
    orthogonal transform that best aligns a's directions to b's at the same pixels
    (:func:`best_orthogonal`; the models' frames differ: a generic model's is a
    board's), then projected by b. distance
    None compares directions (central models); a number compares the points at that
    distance along each ray (the models' length unit), needed for non-central models.
    """
    if tuple(model_a.image_size) != tuple(model_b.image_size):
        raise CalibrationError(f"the models have different image sizes: "
                               f"{tuple(model_a.image_size)} and {tuple(model_b.image_size)}")
    if int(step) < 1:
        raise CalibrationError(f"the sample step must be at least 1 px, got {step!r}")
    w, h = model_a.image_size
    u, v = np.arange(step / 2, w, step, dtype=float), np.arange(step / 2, h, step, dtype=float)
    uu, vv = np.meshgrid(u, v)
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    oa, da = model_a.unproject(pix)
    ob, db = model_b.unproject(pix)
    both = np.isfinite(da).all(axis=1) & np.isfinite(db).all(axis=1)
    if both.sum() < 3:
        raise CalibrationError("the two models share fewer than 3 calibrated sample pixels")
    R = best_orthogonal(da[both], db[both])
    if distance is None:
        X = ob[both] + 1e6 * np.linalg.norm(ob[both], axis=1, keepdims=True).clip(1.0) * (da[both] @ R.T)
    else:
        X = ob[both] + float(distance) * (da[both] @ R.T)
    diff = np.full(len(pix), np.nan)
    q = model_b.project(X)
    diff[both] = np.linalg.norm(q - pix[both], axis=1)
    return ProjectionDiff(u, v, diff.reshape(uu.shape), R, distance)


def calibrated_outline(model, step: int = 8) -> tuple[float, list[np.ndarray]]:
    """(fraction of the image where ``model`` has a ray, outlines of that area as closed
    polylines (K, 2) px), from samples every ``step`` px (outlines accurate to a step)."""
    w, h = model.image_size
    u, v = np.arange(step / 2, w, step), np.arange(step / 2, h, step)
    uu, vv = np.meshgrid(u, v)
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    if hasattr(model, "in_area"):
        ok = model.in_area(pix)
    else:
        ok = np.isfinite(model.unproject(pix)[1]).all(axis=1)
    mask = ok.reshape(uu.shape).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    lines = [np.column_stack([u[c[:, 0, 0]], v[c[:, 0, 1]]]) for c in contours if len(c) >= 3]
    return float(ok.mean()), lines
