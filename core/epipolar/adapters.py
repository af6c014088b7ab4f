"""Adapters from :mod:`core.models` camera models to core.epipolar camera descriptions.

A :class:`core.models.CameraModel` lives in its own camera frame; the epipolar
description adds a pose ``x = R (X − center)``. Models with lens distortion beyond
the lifted families (Brown coefficients) are refused: their epipolar curves are not
lines, circles or conics.

Synopsis::

    cam = camera_from_model(ParaCatadioptricModel(230, 512, 384, (1024, 768)), R, center)
    kind = camera_kind(cam)                               # "para"
"""
from __future__ import annotations

import numpy as np

from .cameras import Division, Para, Perspective, Unified
from .errors import EpipolarError


def _no_brown(model, names) -> None:
    bad = [n for n in names if float(getattr(model, n, 0.0)) != 0.0]
    if bad:
        raise EpipolarError(f"{model.name} model with Brown distortion ({', '.join(bad)} ≠ 0) has "
                            "no lifted epipolar geometry; undistort first or use the division model")


def camera_from_model(model, R: np.ndarray | None = None, center: np.ndarray | None = None):
    """Epipolar camera description of a core.models model at pose (R, center).

    pinhole (no distortion) -> Perspective; para -> Para; division -> Division;
    unified: ξ = 0 -> Perspective, 0 < ξ < 1 -> Unified, ξ = 1 -> Para (aspect fy/fx).
    """
    R = np.eye(3) if R is None else np.asarray(R, float)
    center = np.zeros(3) if center is None else np.asarray(center, float)
    size = getattr(model, "image_size", None)
    size = tuple(size) if size is not None else None
    pose = dict(R=R, center=center, image_size=size)
    name = getattr(model, "name", "")
    if name == "para":
        return Para(r=model.r, x0=model.x0, y0=model.y0, **pose)
    if name == "division":
        return Division(K=np.diag([model.f, model.f, 1.0]), xi_d=model.xi_d, cx=model.cx,
                        cy=model.cy, **pose)
    if name == "pinhole":
        _no_brown(model, ("k1", "k2", "p1", "p2", "k3"))
        K = np.array([[model.fx, 0.0, model.cx], [0.0, model.fy, model.cy], [0.0, 0.0, 1.0]])
        return Perspective(K=K, **pose)
    if name == "unified":
        _no_brown(model, ("k1", "k2", "p1", "p2"))
        K = model.camera_matrix()
        if model.xi == 0:
            return Perspective(K=K, **pose)
        if model.xi == 1:
            return Para(r=model.fx, x0=model.cx, y0=model.cy, skew=model.skew,
                        aspect=model.fy / model.fx, **pose)
        if 0 < model.xi < 1:
            return Unified(xi=model.xi, Hc=K, **pose)
        raise EpipolarError(f"unified model with xi = {model.xi} > 1 (fisheye fit) has no "
                            "lifted epipolar geometry in the papers")
    raise EpipolarError(f"no epipolar description for a {name or type(model).__name__} model")
