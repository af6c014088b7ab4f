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
import sys
import types

#: public name → the submodule that defines it (imported on first use, PEP 562, so
#: that ``import core.calib.parametric`` does not load the generic pipeline)
_WHERE = {
    "BundleError": "bundle", "BundleResult": "bundle", "Calibration": "result",
    "CalibrationError": "errors", "ChainOptions": "options", "ChainRecord": "record",
    "ChainStep": "result", "DegenerateConfiguration": "degeneracy",
    "LinearResult": "linear_base", "NullityReport": "nullity", "ParametricRecord": "record",
    "PixelTable": "pixels", "PushbroomFit": "pushbroom", "RayCovariance": "bundle",
    "RayProblem": "bundle", "RayState": "bundle", "axial_3d": "linear_axial",
    "axial_planar": "linear_axial", "axial_planar_two_views": "linear_axial",
    "build_pixel_table": "pixels", "bundle_adjust": "bundle", "bundle_problem": "chain",
    "calibrate_generic": "chain", "calibrate_pushbroom": "pushbroom",
    "central_3d": "linear_central", "central_planar": "linear_central", "covariance": "bundle",
    "detect_outliers": "outliers", "fit_ray_axial": "rays", "fit_ray_noncentral": "rays",
    "fit_rays": "rays", "fit_rays_central": "rays", "flag_outliers": "outliers",
    "jacobian": "bundle", "noncentral_3d": "linear_noncentral",
    "noncentral_planar": "linear_noncentral", "nullity_report": "nullity",
    "pose_from_rays": "pose", "pose_from_rays_ransac": "pose", "ransac": "ransac",
    "reprojection_weights": "reprojection", "robust_sigma": "outliers",
}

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


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


class _Package(types.ModuleType):
    """``ransac`` names a submodule and the function it defines: importing the submodule
    would bind the module to the package attribute, hiding the function, so that binding
    is skipped (the submodule stays in ``sys.modules``)."""

    def __setattr__(self, name, value):
        if not (name == "ransac" and isinstance(value, types.ModuleType)):
            super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
