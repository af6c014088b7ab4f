"""Point clouds as ASCII PLY files, written atomically.

    write_ply("recon/points.ply", points, colors=None)   # (N, 3) float, (N, 3) uint8
    points, colors = read_ply("recon/points.ply")          # colors None when absent

The file holds one ``vertex`` element with ``x y z`` (double, 17 significant digits so
that reading back is exact) and optionally ``red green blue`` (uchar). Non-finite points
are refused: PLY readers do not agree on NaN.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.io.atomic import atomic_write_text


class PlyError(RaycalError):
    """A point cloud that cannot be written, or a PLY file this reader does not handle."""


def write_ply(path, points: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Write ``points`` (N, 3) and optional ``colors`` (N, 3) 0–255 as ASCII PLY at ``path``.

    Raises PlyError for a wrong shape or a non-finite point; ``core.io.atomic.WriteError``
    when the file cannot be written."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PlyError(f"points must be (N, 3), got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise PlyError(f"{int((~np.isfinite(pts).all(1)).sum())} points are not finite")
    head = ["ply", "format ascii 1.0", "comment written by Raycal", f"element vertex {len(pts)}",
            "property double x", "property double y", "property double z"]
    rows = [" ".join(f"{v:.17g}" for v in p) for p in pts]
    if colors is not None:
        col = np.asarray(colors)
        if col.shape != pts.shape:
            raise PlyError(f"colors must be (N, 3) like the points, got shape {col.shape}")
        col = np.clip(np.round(col), 0, 255).astype(int)
        head += ["property uchar red", "property uchar green", "property uchar blue"]
        rows = [f"{r} {c[0]} {c[1]} {c[2]}" for r, c in zip(rows, col)]
    return atomic_write_text(path, "\n".join(head + ["end_header"] + rows) + "\n")


def read_ply(path) -> tuple[np.ndarray, np.ndarray | None]:
    """(points (N, 3), colors (N, 3) uint8 or None) of an ASCII PLY written by :func:`write_ply`
    (or any ASCII PLY whose first element is ``vertex`` with x, y, z first)."""
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise PlyError(f"cannot read {path}: {e}") from None
    if not lines or lines[0].strip() != "ply" or "end_header" not in lines:
        raise PlyError(f"{path} is not an ASCII PLY file")
    end = lines.index("end_header")
    header = lines[1:end]
    if "format ascii 1.0" not in header:
        raise PlyError(f"{path}: only ASCII PLY is read")
    count = next((int(h.split()[2]) for h in header if h.startswith("element vertex")), None)
    props = [h.split()[-1] for h in header if h.startswith("property")]
    if count is None or props[:3] != ["x", "y", "z"]:
        raise PlyError(f"{path}: no vertex element with x, y, z")
    rows = [r.split() for r in lines[end + 1:end + 1 + count]]
    if len(rows) != count or any(len(r) != len(props) for r in rows):
        raise PlyError(f"{path}: expected {count} vertices of {len(props)} values")
    try:
        data = np.array(rows, float).reshape(count, len(props))
    except ValueError:
        raise PlyError(f"{path}: a vertex row is not numbers") from None
    colors = None
    if {"red", "green", "blue"} <= set(props):
        colors = data[:, [props.index(c) for c in ("red", "green", "blue")]].astype(np.uint8)
    return data[:, :3].copy(), colors
