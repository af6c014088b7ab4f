"""View synthesis from calibrated cameras: pinhole views, panoramas, fixed-depth views.

    from core.synth import PinholeView, perspective_map
    table = perspective_map(model, PinholeView.make((1280, 720), fov=90))
    view = table.apply(image)

Central models: :mod:`core.synth.perspective` (pinhole views, undistortion) and
:mod:`core.synth.panorama` (equirectangular, cylindrical, cube maps). Axial and
non-central models: :mod:`core.synth.noncentral`, exact only at a chosen depth.
"""
from .maps import (UNIMAGED_RGB, MapCache, RemapTable, SynthError, camera_frame, map_from_points,
                   mark_unimaged)
from .noncentral import EXACTNESS_NOTE, approximate_center, depth_view_map
from .panorama import PanoramaView, cube_cross, cube_map, panorama_map
from .perspective import PinholeView, perspective_map, rotation_ypr, undistort_image

__all__ = ["MapCache", "RemapTable", "SynthError", "UNIMAGED_RGB", "camera_frame",
           "map_from_points", "mark_unimaged",
           "EXACTNESS_NOTE", "approximate_center", "depth_view_map",
           "PanoramaView", "cube_cross", "cube_map", "panorama_map",
           "PinholeView", "perspective_map", "rotation_ypr", "undistort_image"]
