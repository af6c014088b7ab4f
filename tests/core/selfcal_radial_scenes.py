"""Shared simulated scenes for the radially symmetric self-calibration tests."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from core.selfcal import ViewPair
from core.sim.plane_views import circle_matches, plane_views, radial_camera

SIZE = (1024, 768)


@lru_cache(maxsize=None)
def scene(kind: str, offset=(3.0, -2.0), n_views: int = 2, motion: str = "general",
          step: float = 12.0, per_circle: int = 16, seed: int = 1):
    """(camera, frame, views, pairs): exact-circle matches in both directions of the pairs
    (0, j), j ≥ 1, on circles of radii 21, 21 + step, … < 290 px."""
    cam, fr = radial_camera(kind, SIZE, offset)
    views = plane_views(cam, fr, n_views, seed=seed, motion=motion)
    radii = np.arange(20.0, 290.0, step) + 1.0
    pairs = []
    for j in range(1, n_views):
        p, q = circle_matches(views, j, radii, per_circle, seed=seed, ref=0)
        p2, q2 = circle_matches(views, 0, radii, per_circle, seed=seed + 1, ref=j)
        pairs.append(ViewPair(p, q, q2, p2))
    return cam, fr, views, tuple(pairs)
