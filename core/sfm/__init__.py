"""Generic structure from motion for calibrated cameras of any kind (spec §7).

Rays are (origins (N, 3), unit directions (N, 3)) in each camera's model frame
(``model.unproject(pixels)``); the pose of camera 2 in camera 1's frame is X1 = R X2 + t.

    m = relative_motion(o1, d1, o2, d2)          # RelativeMotion: R, t, scale_known, nullity,
                                                 #   method, inliers, warnings
    tri = triangulate(O, D)                      # O, D (N, K, 3) in one frame → points (N, 3)
    R, t = pose_from_rays(o, d, Q, kind="noncentral")    # known object on rays: X = R Q + t
    R, t, inl = pose_p3r_ransac(o, d, Q, threshold=0.1)  # minimal 3-ray solver in RANSAC
    relative_distance_error(P, P_true)           # evaluation (spec §7.5), percent
    planarity(P_wall), orthogonality(P, planes, pairs)

Modules: :mod:`.motion` (generalised essential matrix, nullity check and fallbacks,
RANSAC), :mod:`.triangulate` (mid-point, optimal), :mod:`.pose` (3-ray and linear pose),
:mod:`.evaluate`, :mod:`.ransac`, :mod:`.errors`. The simulator is
:mod:`core.sim.sfm_scenes`.
"""
from .errors import SfmError
from .evaluate import (normalize, orthogonality, planarity, relative_distance_error,
                       relative_distance_errors, scene_size)
from .motion import RelativeMotion, angular_residuals, generalized_system, relative_motion
from .pose import (pose_from_rays, pose_from_rays_ransac, pose_p3r, pose_p3r_ransac,
                   ray_point_residuals, refine_pose_rays)
from .triangulate import Triangulation, midpoint, triangulate

__all__ = [
    "SfmError", "normalize", "orthogonality", "planarity", "relative_distance_error",
    "relative_distance_errors", "scene_size", "RelativeMotion", "angular_residuals",
    "generalized_system", "relative_motion", "pose_from_rays", "pose_from_rays_ransac",
    "pose_p3r", "pose_p3r_ransac", "ray_point_residuals", "refine_pose_rays",
    "Triangulation", "midpoint", "triangulate",
]
