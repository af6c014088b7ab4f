"""Self-calibration: camera rays from image matches alone, no known target.

Radially symmetric cameras from views of an unknown plane (docs/algorithms.md §9)::

    from core.selfcal import ViewPair, RadialOptions, self_calibrate_radial, profile_model
    res = self_calibrate_radial([ViewPair(p0, p1)], (1024, 768), RadialOptions(kind="central"))
    model = profile_model(res.fit.profile, res.fit.centre, (1024, 768), focal_px=300.0)

Central cameras from the flow curves of pure rotations and translations (§8)::

    from core.selfcal import self_calibrate_flow
    res = self_calibrate_flow([rot1, rot2, trans], (640, 480))    # MotionFlow's
    res.model, res.ambiguity, res.report()

Modules: :mod:`.flow_selfcal` (entry point), :mod:`.flow_checks` (degenerate motions),
:mod:`.flow_metric` and :mod:`.flow_plane` (two rotations + a translation),
:mod:`.flow_affine` (translations only), :mod:`.flow_crossings` (curve splines);
:mod:`.radial_geometry` (eq. 10.2 / 10.4), :mod:`.radial_circles` (per-circle
systems, RANSAC, common scale), :mod:`.radial_factor` (K = L M, non-central refinement),
:mod:`.radial_pose` (plane homography of central profiles), :mod:`.radial_profile`,
:mod:`.radial` (one centre), :mod:`.radial_centre` (centre search),
:mod:`.radial_model` (CameraModel, distortion correction).
"""
from .errors import SelfCalibrationError
from .flow_selfcal import FlowSelfCalibration, self_calibrate_flow
from .radial import RadialFit, RadialOptions, ViewPair, calibrate_at
from .radial_centre import CentreSearch, RadialResult, boundary_centre, initial_centre, search_centre, \
    self_calibrate_radial
from .radial_circles import CircleOptions
from .radial_model import profile_model, rays_of_pixels, undistortion_maps
from .radial_profile import Profile

__all__ = ["SelfCalibrationError", "FlowSelfCalibration", "self_calibrate_flow", "RadialFit", "RadialOptions", "ViewPair", "calibrate_at",
           "CentreSearch", "RadialResult", "boundary_centre", "initial_centre", "search_centre",
           "self_calibrate_radial", "CircleOptions", "profile_model", "rays_of_pixels",
           "undistortion_maps", "Profile"]
