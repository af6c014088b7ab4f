"""What the Self-calibration step draws of a result, computed without widgets.

    m = ray_angle_map(selfcal_model, grid_model, step=16)   # RayAngleMap (degrees)
    cones = motion_cones(model, flow)                      # the rotation's cones, unit rays

Both work on any central :class:`core.models.CameraModel` (rays from ``unproject``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from core.selfcal.flow_curves import MotionFlow


@dataclass(frozen=True)
class RayAngleMap:
    """Angle (deg) between the rays of two models at the centres of ``step`` px cells,
    after the rotation that best aligns the second model's rays on the first's.

    values: (ny, nx), NaN where either model has no ray; u_edges (nx+1,), v_edges (ny+1,) px;
    rotation: (3, 3) that maps model b's frame to model a's; n: the cells with a value.
    """

    values: np.ndarray
    u_edges: np.ndarray
    v_edges: np.ndarray
    rotation: np.ndarray
    n: int

    def summary(self) -> str:
        v = self.values[np.isfinite(self.values)]
        return (f"ray-angle difference over {self.n} cells after the best global rotation: "
                f"median {np.median(v):.3f}°, 95 % {np.percentile(v, 95):.3f}°, max {v.max():.3f}°")


def ray_angle_map(model_a, model_b, step: float = 16.0) -> RayAngleMap | None:
    """The ray-angle difference of two models of one camera (same ``image_size``), or None
    when they share fewer than 3 rays."""
    w, h = model_a.image_size
    u_edges = np.arange(-0.5, w - 0.5 + 1e-9, step)
    v_edges = np.arange(-0.5, h - 0.5 + 1e-9, step)
    uc, vc = (u_edges[:-1] + u_edges[1:]) / 2, (v_edges[:-1] + v_edges[1:]) / 2
    uu, vv = np.meshgrid(uc, vc)
    px = np.column_stack([uu.ravel(), vv.ravel()])
    da = model_a.unproject(px)[1]
    db = model_b.unproject(px)[1]
    ok = np.isfinite(da).all(1) & np.isfinite(db).all(1)
    if ok.sum() < 3:
        return None
    rot, _ = Rotation.align_vectors(da[ok], db[ok])
    db_r = rot.apply(db[ok])
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(da[ok], db_r), axis=1),
                                np.sum(da[ok] * db_r, axis=1)))
    values = np.full(len(px), np.nan)
    values[ok] = ang
    return RayAngleMap(values.reshape(uu.shape), u_edges, v_edges, rot.as_matrix(), int(ok.sum()))


@dataclass(frozen=True)
class Cone:
    """One flow curve's rays: rim (n, 3) unit directions, half-angle (deg) about the axis."""

    rim: np.ndarray
    half_angle_deg: float


def cone_axis(rays: list[np.ndarray]) -> np.ndarray | None:
    """(3,) unit axis a with a·d constant along each ray set (one set per cone): the
    eigenvector of least within-set scatter; None with fewer than 3 rays."""
    sets = [r for r in rays if len(r) >= 2]
    if sum(len(r) for r in sets) < 3:
        return None
    scatter = sum(np.cov(r.T, bias=True) * len(r) for r in sets)
    _w, v = np.linalg.eigh(scatter)
    a = v[:, 0]
    mean = np.mean(np.vstack(sets), axis=0)
    return a if a @ mean >= 0 else -a


def motion_cones(model, flow: MotionFlow) -> tuple[np.ndarray | None, list[Cone | None]]:
    """(axis (3,) or None, one Cone per curve, None where it has < 2 rays) of a motion's
    flow curves seen through ``model`` (the axis means something for a rotation only)."""
    rays = []
    for c in flow.curves:
        d = model.unproject(np.asarray(c.pixels, float))[1]
        rays.append(d[np.isfinite(d).all(1)])
    axis = cone_axis(rays)
    if axis is None:
        return None, [None] * len(rays)
    return axis, [Cone(r, float(np.degrees(np.arccos(np.clip(np.mean(r @ axis), -1, 1)))))
                  if len(r) >= 2 else None for r in rays]
