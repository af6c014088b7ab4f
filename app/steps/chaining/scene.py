"""What the 3D view draws of a generic calibration — posed grids and observed rays, as
plain arrays (the fields of ``widgets.view3d.Scene``) — and the short labels of its
grids."""
from __future__ import annotations

import numpy as np


def short(image_id: str) -> str:
    """An image id without its file extension, for axis labels."""
    stem, dot, ext = str(image_id).rpartition(".")
    return stem if dot and 1 <= len(ext) <= 4 else str(image_id)


def _rays(cal, matches, ids):
    """Posed grids (list of (N, 3)) and ray segments (starts (M, 3), ends (M, 3), residual
    lengths px (M,)) of the images ``ids``."""
    grids, starts, ends, vals = [], [], [], []
    for iid in ids:
        R, t = cal.pose(iid)
        im = matches.images.get(iid)
        if im is None:
            continue
        X = im.points @ np.asarray(R).T + np.asarray(t)
        grids.append(X)
        used = np.asarray(cal.used.get(iid, im.active_mask), bool)
        if not used.any():
            continue
        o, _d = cal.model.unproject(im.pixels[used])
        res = cal.residuals_px.get(iid)
        r = (np.linalg.norm(np.asarray(res, float)[used], axis=1) if res is not None
             else np.full(used.sum(), np.nan))
        starts.append(o)
        ends.append(X[used])
        vals.append(r)
    if not starts:
        return grids, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    return grids, np.vstack(starts), np.vstack(ends), np.concatenate(vals)


def scene_fields(cal, matches, grids_in=None, highlight=(), max_rays: int = 4000,
                 labels: dict | None = None) -> dict:
    """The 3D scene of a calibration: posed grids and observed rays, coloured by residual,
    as the keyword arguments of ``widgets.view3d.Scene``.

    grids_in: image ids to draw (default every posed grid); others are left out;
    highlight: image ids of the grids to draw in the accent colour; labels: image id ->
    its label (default the short name).
    Ray segments go from the ray origin to the posed target point it observes (model
    frame, target units); at most ``max_rays`` of them, evenly spread. center (3,) of a
    central model, axis (point (3,), unit direction (3,)) of an axial one, else None.
    """
    ids = [i for i in cal.image_ids if grids_in is None or i in grids_in]
    grids, a, b, v = _rays(cal, matches, ids)
    if len(a) > max_rays:
        keep = np.linspace(0, len(a) - 1, max_rays).astype(int)
        a, b, v = a[keep], b[keep], v[keep]
    center = axis = None
    kind = getattr(cal.model, "kind", "")
    if kind == "central":
        c = getattr(cal.model, "center", None)
        center = np.zeros(3) if c is None else np.asarray(c, float)
    elif kind == "axial" and getattr(cal.model, "axis_point", None) is not None:
        d = np.asarray(cal.model.axis_dir, float)
        axis = (np.asarray(cal.model.axis_point, float), d / np.linalg.norm(d))
    names = labels if labels is not None else {}
    return {"grids": grids, "labels": [names.get(i, short(i)) for i in ids],
            "highlight": {k for k, i in enumerate(ids) if i in set(highlight)},
            "ray_starts": a, "ray_ends": b, "ray_values": v, "center": center, "axis": axis}
