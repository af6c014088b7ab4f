"""Calibration (docs/algorithms.md): linear tensor solutions, rays, poses, the
complete generic calibration and its result.

Linear building blocks: per-pixel target points (``pixels``), the minimal-view linear
solvers of central / axial / non-central cameras (``linear_central``, ``linear_axial``,
``linear_noncentral``, all returning a :class:`LinearResult`), ray fitting (``rays``),
pose against rays (``pose``), RANSAC (``ransac``), normalisation and degeneracy checks;
the plane-based linear pushbroom (``pushbroom``), the start of a camera no linear
solution of the thesis covers. Complete calibration: the pipeline (``chain``) with its
stages (``starts``, ``grow``, ``sides``, ``finish``), bundle adjustment (``bundle``),
outliers (``outliers``), the result (``result``, ``record``).

Synopsis::

    from core.calib import build_pixel_table, noncentral_planar, fit_rays
    table = build_pixel_table([(im.image_id, *im.active()) for im in matches.accepted()])
    ps = table.common([0, 1, 2])
    res = noncentral_planar(*table.Q[[0, 1, 2]][:, ps])
    o, d, n = fit_rays(table, R_all, t_all, "noncentral")
    cal = calibrate_generic(matches, "axial", image_size=(w, h))
"""
from core.calib.bundle import (BundleError, BundleResult, RayCovariance, RayProblem, RayState,
                               bundle_adjust, covariance, jacobian)
from core.calib.chain import bundle_problem, calibrate_generic
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.errors import CalibrationError
from core.calib.linear_axial import axial_3d, axial_planar, axial_planar_two_views
from core.calib.linear_base import LinearResult
from core.calib.linear_central import central_3d, central_planar
from core.calib.linear_noncentral import noncentral_3d, noncentral_planar
from core.calib.nullity import NullityReport, nullity_report
from core.calib.options import ChainOptions
from core.calib.outliers import detect_outliers, flag_outliers, robust_sigma
from core.calib.pixels import PixelTable, build_pixel_table
from core.calib.pose import pose_from_rays, pose_from_rays_ransac
from core.calib.pushbroom import PushbroomFit, calibrate_pushbroom
from core.calib.ransac import ransac
from core.calib.rays import fit_ray_axial, fit_ray_noncentral, fit_rays, fit_rays_central
from core.calib.record import ChainRecord, ParametricRecord
from core.calib.reprojection import reprojection_weights
from core.calib.result import Calibration, ChainStep

__all__ = [
    "BundleError", "BundleResult", "Calibration", "CalibrationError", "ChainOptions",
    "ChainRecord", "ChainStep", "DegenerateConfiguration", "LinearResult", "NullityReport",
    "ParametricRecord", "PixelTable", "PushbroomFit", "RayCovariance", "RayProblem",
    "RayState", "axial_3d", "axial_planar", "axial_planar_two_views", "build_pixel_table",
    "bundle_adjust", "bundle_problem", "calibrate_generic", "calibrate_pushbroom",
    "central_3d", "central_planar", "covariance", "detect_outliers", "fit_ray_axial",
    "fit_ray_noncentral", "fit_rays", "fit_rays_central", "flag_outliers", "jacobian",
    "noncentral_3d", "noncentral_planar", "nullity_report", "pose_from_rays",
    "pose_from_rays_ransac", "ransac", "reprojection_weights", "robust_sigma",
]
