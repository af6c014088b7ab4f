"""Re-projection bundle adjustment for clustered cameras (spec §7.4).

The rays of each camera are clustered into central clusters (:mod:`.clusters`); every
cluster gets a synthetic perspective image on a plane at the same distance ``f`` from
its centre for all clusters, with the corrected normal (the mean viewing direction).
An observation of point C by view v through a ray of cluster c is its synthetic pixel
``p = f (e1·l, e2·l)/(m·l)`` (l the ray's direction); the residual is the projection of
the point, ``f (e1·Y, e2·Y)/(m·Y) − p`` with ``Y = R_vᵀ(C − t_v) − O_c``, in synthetic
image units, mapped to px of the original image to first order (by the ray's pixel
scale ``k``, px/rad, and the synthetic image's local derivative: the thesis's suggested
improvement, keep the image noise model). Observations of single-ray clusters, and of rays more than
``MAX_ANGLE_DEG`` from their cluster's normal (a fisheye's rays beyond the plane), keep
the ray–point residual (its "angle" cost, in the same px): a plane perpendicular to the
ray. Poses, points, gauge, scale, Jacobian and history are those of :mod:`.bundle`.

``f`` defaults to the median depth of the start points along their clusters' normals
(it only conditions the synthetic images: the residuals are in px).

Synopsis::

    cams = cluster_views(view, origins, directions, groups=(0, 0, 1))
    res = reprojection_ba(view, point, origins, directions, R, t, C, clusters=cams)
    res.history, res.iterations, res.rms        # as ray_point_ba
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import frame_of

from .bundle import (BundleResult, PoseLayout, ResidualFn, check_observations, pixel_scales,
                     ray_point_residual, solve)
from .clusters import cluster_rays, image_frame, plane_normal
from .errors import SfmError

MAX_ANGLE_DEG = 80.0        # rays further from their cluster's normal are ray–point


@dataclass(frozen=True)
class ObservationClusters:
    """Per observation: cluster (M,) int, −1 for ray–point; per cluster: centres (K, 3) in
    its view's model frame and frames (K, 3, 3) (rows e1, e2, m)."""

    cluster: np.ndarray
    centres: np.ndarray
    frames: np.ndarray

    @property
    def n_clusters(self) -> int:
        return len(self.centres)

    def counts(self) -> list[int]:
        """Observations per cluster (K,)."""
        return np.bincount(self.cluster[self.cluster >= 0], minlength=self.n_clusters).tolist()


def cluster_views(view, origins, directions, groups=None, **cluster_opts) -> ObservationClusters:
    """Cluster the observed rays of each camera (views with one ``groups`` value share a
    camera; default: a camera per view) and give every cluster its image plane.

    view: (M,) int; origins, directions: (M, 3) view frames; groups: (V,) ints;
    cluster_opts: passed to :func:`core.sfm.clusters.cluster_rays`.
    """
    view = np.asarray(view, np.int64)
    o, d = np.asarray(origins, float), np.asarray(directions, float)
    groups = np.arange(view.max() + 1) if groups is None else np.asarray(groups)
    if len(groups) <= view.max():
        raise SfmError("groups must give a camera for every view")
    label = np.full(len(view), -1, np.int64)
    centres, frames = [], []
    for g in np.unique(groups):
        sel = np.flatnonzero(np.isin(view, np.flatnonzero(groups == g)))
        if len(sel) < 2:
            continue
        cl = cluster_rays(o[sel], d[sel], **cluster_opts)
        for k in range(cl.n_clusters):
            members = sel[cl.labels == k]
            F = image_frame(plane_normal(d[members]))
            near = d[members] @ F[2] > np.cos(np.radians(MAX_ANGLE_DEG))
            label[members[near]] = len(centres)
            centres.append(cl.centres[k])
            frames.append(F)
    return ObservationClusters(label, np.array(centres).reshape(-1, 3),
                               np.array(frames).reshape(-1, 3, 3))


def _plane_distance(y: np.ndarray, oc: ObservationClusters) -> float:
    """Median depth of the start points y (M, 3) along their clusters' normals (1 if none)."""
    c = oc.cluster
    if not (c >= 0).any():
        return 1.0
    depth = np.einsum("mi,mi->m", y[c >= 0] - oc.centres[c[c >= 0]], oc.frames[c[c >= 0], 2])
    f = float(np.median(depth))
    return f if f > 0 else 1.0


def reprojection_residual(origins, directions, oc: ObservationClusters, f: float,
                          pixel_scale=None) -> ResidualFn:
    """Residual (M, 2) on the synthetic images mapped to px (ray–point for cluster −1)
    and its derivative (M, 2, 3) with respect to the point in the view frame.

    pixel_scale (M,): the rays' px/rad (default 1: radians). A synthetic offset is mapped
    by ``k J⁻¹``, J (2, 2) the synthetic image's derivative with respect to the ray's
    direction at the observed ray (on its tangent plane): the offset as an angle at the
    ray, times k, as the original image would see it to first order.
    """
    c = oc.cluster
    on = c >= 0
    O, F = oc.centres[c[on]], oc.frames[c[on]]
    D = np.asarray(directions, float)
    L = np.einsum("mij,mj->mi", F, D[on])
    p = f * L[:, :2] / L[:, 2:]
    k = pixel_scales(pixel_scale, len(c))
    dp = (f / L[:, 2])[:, None, None] * (np.eye(3)[None, :2] - (p / f)[:, :, None]
                                          * np.array([0.0, 0.0, 1.0]))
    J = dp @ np.einsum("mij,mjk->mik", F, frame_of(D[on])[:, :, :2])      # (M, 2, 2)
    W = k[on, None, None] * np.linalg.inv(J)
    ray_point = ray_point_residual(origins, directions, "angle", k)

    def residual(y, _extra=None):
        r, G, _ = ray_point(y)
        r, G = r.copy(), G.copy()
        Y = np.einsum("mij,mj->mi", F, y[on] - O)
        z = Y[:, 2:]
        r[on] = np.einsum("mij,mj->mi", W, f * Y[:, :2] / z - p)
        dq = np.zeros((len(Y), 2, 3))
        dq[:, 0, 0] = dq[:, 1, 1] = 1.0
        dq[:, :, 2] = -Y[:, :2] / z
        G[on] = W @ ((f / z)[:, :, None] * dq @ F)
        return r, G, None

    return residual


def reprojection_ba(view, point, origins, directions, R, t, points, *,
                    clusters: ObservationClusters | None = None, distance: float | None = None,
                    pixel_scale=None, fix_scale: bool = False, loss: str = "linear",
                    f_scale: float = 1.0, max_iter: int = 200, cancel=None) -> BundleResult:
    """Re-projection bundle adjustment (module docstring); arguments as
    :func:`core.sfm.bundle.ray_point_ba`, plus clusters (default: :func:`cluster_views`,
    a camera per view), distance: the synthetic planes' distance f (target units), and
    pixel_scale (M,): the rays' px/rad (default 1: residuals in radians).
    """
    view, point = check_observations(view, point, R, t, points)
    A, B = np.asarray(origins, float), np.asarray(directions, float)
    if A.shape != (len(view), 3) or B.shape != A.shape or not (np.isfinite(A).all()
                                                                and np.isfinite(B).all()):
        raise SfmError("origins and directions must be finite (M, 3) arrays")
    oc = cluster_views(view, A, B) if clusters is None else clusters
    if oc.cluster.shape != view.shape:
        raise SfmError("clusters must label every observation")
    layout = PoseLayout(R, t, len(points), fix_scale)
    if distance is None:
        distance = _plane_distance(layout.view_points(layout.x0(points), view, point)[0], oc)
    if not (np.isfinite(distance) and distance > 0):
        raise SfmError(f"the synthetic image distance must be positive, got {distance!r}")
    residual = reprojection_residual(A, B, oc, float(distance), pixel_scale)
    return solve(layout, view, point, points, residual, "reprojection", loss=loss,
                 f_scale=f_scale, max_iter=max_iter, cancel=cancel)
