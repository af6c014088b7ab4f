"""Figures of a reconstruction for the step and the command line (numpy only, no Qt).

    err = reprojection_px(rec, models, tracks)          # (M,) px per observation, NaN if unused
    starts, ends, values = observation_rays(rec, models, tracks)   # world segments, px
    centres = view_positions(rec, models, tracks)      # (V, 3) world, NaN if not posed

``rec`` is a :class:`core.sfm.reconstruct.Reconstruction` of ``tracks`` (its ``used`` is
aligned with the observations); the world is view 0's model frame, X = R[v] X_view + t[v].
"""
from __future__ import annotations

import numpy as np


def _rows(rec, tracks):
    """(used observation rows (K,), their point rows in rec.points (K,))."""
    rows = np.flatnonzero(rec.used)
    index = np.searchsorted(rec.point_ids, tracks.point[rows])
    return rows, index


def reprojection_px(rec, models, tracks) -> np.ndarray:
    """(M,) distance (px) between each used observation's pixel and the projection of its
    reconstructed point by its view's model; NaN where unused or not projectable."""
    out = np.full(len(tracks.view), np.nan)
    rows, index = _rows(rec, tracks)
    for v, model in enumerate(models):
        sel = rows[tracks.view[rows] == v]
        if not len(sel) or not np.isfinite(rec.R[v]).all():
            continue
        X = rec.points[index[tracks.view[rows] == v]]
        px = model.project((X - rec.t[v]) @ rec.R[v])
        out[sel] = np.linalg.norm(px - tracks.pixel[sel], axis=1)
    return out


def reprojection_rms(rec, models, tracks) -> float | None:
    """RMS (px) of :func:`reprojection_px` over the observations that have one, or None."""
    err = reprojection_px(rec, models, tracks)
    err = err[np.isfinite(err)]
    return float(np.sqrt(np.mean(err ** 2))) if len(err) else None


def observation_rays(rec, models, tracks):
    """(starts (K, 3), ends (K, 3), values (K,)): for every used observation, the segment
    from its ray's origin (world) to its reconstructed point, and its re-projection error
    (px): the ray bundle of each camera (meeting at the centre of a central one)."""
    rows, index = _rows(rec, tracks)
    starts = np.full((len(rows), 3), np.nan)
    for v, model in enumerate(models):
        sel = tracks.view[rows] == v
        if sel.any() and np.isfinite(rec.R[v]).all():
            o, _ = model.unproject(tracks.pixel[rows[sel]])
            starts[sel] = o @ rec.R[v].T + rec.t[v]
    return starts, rec.points[index], reprojection_px(rec, models, tracks)[rows]


def view_positions(rec, models, tracks) -> np.ndarray:
    """(V, 3) world position of each view: the mean origin of its observations' rays (the
    centre of a central camera); NaN when not posed."""
    out = np.full((len(models), 3), np.nan)
    for v, model in enumerate(models):
        if not np.isfinite(rec.R[v]).all():
            continue
        sel = tracks.view == v
        o, _ = model.unproject(tracks.pixel[sel]) if sel.any() else (np.zeros((1, 3)), None)
        c = np.nanmean(o, axis=0) if np.isfinite(o).any() else np.zeros(3)
        out[v] = rec.R[v] @ c + rec.t[v]
    return out


def format_rows(rows) -> str:
    """Rows as the text :func:`parse_rows` reads, runs written as ranges: "0-20, 25"."""
    rows = sorted({int(r) for r in rows})
    runs, start = [], None
    for k, r in enumerate(rows):
        if start is None:
            start = r
        if k + 1 == len(rows) or rows[k + 1] != r + 1:
            runs.append(f"{start}-{r}" if r > start else f"{r}")
            start = None
    return ", ".join(runs)


def parse_rows(text: str, n: int) -> np.ndarray:
    """Sorted unique rows from "0-20, 25 31" (ranges inclusive) within 0..n-1; ValueError
    naming the bad item."""
    rows: set[int] = set()
    for item in text.replace(",", " ").split():
        lo, _, hi = item.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"{item!r} is not a point number or a range a-b") from None
        if not (0 <= a <= b < n):
            raise ValueError(f"{item!r}: the points are numbered 0 to {n - 1}")
        rows.update(range(a, b + 1))
    return np.array(sorted(rows), int)


def view_frusta(rec, models, depth: float) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """Per view, (origins (K, 3), ends (K, 3)) world of the rays through the outline of its
    calibrated area, ``depth`` long (``core.calib.frustum``): a frustum for a central camera,
    a ray bundle from distinct origins for a non-central one; None when not posed."""
    from core.calib.errors import CalibrationError
    from core.calib.frustum import frustum

    out = []
    for v, model in enumerate(models):
        if not np.isfinite(rec.R[v]).all():
            out.append(None)
            continue
        try:
            o, e = frustum(model, depth)
        except CalibrationError:
            out.append(None)
            continue
        out.append((o @ rec.R[v].T + rec.t[v], e @ rec.R[v].T + rec.t[v]))
    return out
