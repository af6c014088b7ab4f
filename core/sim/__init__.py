"""The simulator: ground truth for every test and benchmark.

    from core.sim import make_camera, planar_grid, random_poses, observe_sparse
    cam = make_camera("fisheye", seed=0)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 8, seed=0)                 # mode="translation", ...
    scene = observe_sparse(cam, ids, pts, R, t, noise_px=0.5, outlier_fraction=0.02, seed=0)

Modules: :mod:`.cameras` (every camera type, exact rays), :mod:`.targets`,
:mod:`.poses` (well-conditioned and degenerate pose sets), :mod:`.observe`
(sparse and dense observations, :class:`SimScene`); ``core.sim.render`` renders
board images through any camera.
"""
from .cameras import (CAMERA_TYPES, MirrorCamera, MultiPinholeCamera, PushbroomCamera,
                      camera_geometry, look_at, make_camera, rotation_about)
from .observe import SimScene, observe_dense, observe_sparse
from .poses import MODES, PoseError, default_pivot, random_poses, visible_mask
from .targets import box_target, planar_grid, random_3d_points

__all__ = [
    "CAMERA_TYPES", "MirrorCamera", "MultiPinholeCamera", "PushbroomCamera", "camera_geometry",
    "look_at", "make_camera", "rotation_about", "SimScene", "observe_dense", "observe_sparse",
    "MODES", "PoseError", "default_pivot", "random_poses", "visible_mask", "box_target",
    "planar_grid", "random_3d_points",
]
