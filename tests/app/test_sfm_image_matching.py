"""core.sfm.matching.match_images (SIFT + core.sfm.matching.filter_matches) on rendered images: the step's simulated room corner seen
by a pinhole and a fisheye (different resolutions): the kept SIFT matches are true, the
rejected ones are not, and the motion is the true one."""
from __future__ import annotations

import numpy as np

from app.steps.sfm.demo import demo_views
from core.sfm.match_edits import AUTO
from core.sfm.matching import match_images
from core.sfm.matching import ray_residuals


def test_sift_matches_are_filtered_by_the_true_epipolar_geometry():
    (img0, cam0, _, _), (img1, cam1, R, t) = demo_views()
    m, motion = match_images(img0, img1, cam0, cam1, threshold_px=2.0)
    true = ray_residuals(cam0, cam1, m.pixels_a, m.pixels_b, R, t)   # under the true motion
    kept = m.status == AUTO
    assert kept.sum() >= 200
    assert np.mean(true[kept] < 2.5) > 0.99                 # what is kept is right
    assert np.mean(kept[true < 1.0]) > 0.97                 # what is right is kept
    assert np.all(np.isfinite(m.residual[kept])) and m.residual[kept].max() <= 2.0
    ang = np.degrees(np.arccos(np.clip((np.trace(motion.R @ R.T) - 1) / 2, -1, 1)))
    assert ang < 0.5
    assert motion.t @ t / np.linalg.norm(motion.t) / np.linalg.norm(t) > 0.995
