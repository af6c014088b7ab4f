"""Mixed-camera epipolar geometry on lifted coordinates (docs/epipolar.md).

Perspective, affine, para-catadioptric, hyperbolic and division-model cameras in any
mixture the papers treat: Sturm's 4-vector and Barreto's 6-vector liftings, lifted
fundamental matrices (from known cameras and estimated linearly, with RANSAC), epipolar
curves and epipoles, tri/quadrifocal tensors, plane homographies, para self-calibration,
calibration transfer and radial distortion from a para · division pair.

Synopsis::

    from core import epipolar as ep
    est = ep.estimate_pair(px1, px2, ("para", "persp"), ransac=True, threshold=1.5)
    curve = ep.epipolar_curve(est.fundamental, (u, v), source=2, image_size=(1024, 768))
    intr = ep.calibrate_para(homography=ep.estimate_homography(px_para, px_persp, "sturm4"))
    f = ep.focal_from_para(F_persp_para, intr)

Convention: ``lift1(q1)^T F lift2(q2) = 0``; cameras ``x = R (X − center)``.
"""
from .adapters import camera_from_model
from .cameras import (KIND_LIFTING, Affine, Division, Para, Perspective, Unified, camera_kind,
                      delta_c, delta_r, division_B, phi_T, sturm_B_c, THETA_T)
from .curves import (EpipolarCurve, distance_to_curves, epipolar_curve, epipolar_residuals,
                     epipoles, intersect_conics, split_line_pair)
from .errors import (Degenerate, EpipolarError, NoBilinearForm, NoValidCamera,
                     TooFewCorrespondences, Underdetermined)
from .estimate import (HyperbolicFit, estimate_fundamental, fit_hyperbolic, hyper_fundamental,
                       normalising_transform)
from .fundamental import (Fundamental, PairSpec, essential, fundamental_from_cameras, pair_spec,
                          same_up_to_scale)
from .homography import estimate_homography, plane_homography, transfer_points
from .lifting import (D_TILDE, L_6TO4, gamma, lift, lift_collineation, lift_conic,
                      lift_envelope, lift_line, lift_transform, sturm_lift, veronese_lift)
from .multifocal import (contract, joint_matrix, multifocal_tensor, relative_residual,
                         tensor_residuals)
from .pairs import PairEstimate, estimate_pair
from .radial import ParaDivisionResult, para_division_two_step
from .ransac import RansacResult, ransac_fundamental
from .selfcal import (ParaIntrinsics, calibrate_para, intrinsics_from_null_vector,
                      para_from_fundamental_and_centre, para_from_fundamentals,
                      para_from_homography, para_from_same_camera)
from .transfer import essential_from_fundamental, focal_from_para, focal_sensitivity

import types as _types

__all__ = sorted(n for n, v in dict(globals()).items()
                 if not n.startswith("_") and not isinstance(v, _types.ModuleType))
