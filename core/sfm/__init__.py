"""Generic structure from motion for calibrated cameras of any kind (spec §7).

Rays are (origins (N, 3), unit directions (N, 3)) in each camera's model frame
(``model.unproject(pixels)``); the pose of camera 2 in camera 1's frame is X1 = R X2 + t.

    m = relative_motion(o1, d1, o2, d2)          # RelativeMotion: R, t, scale_known, nullity, ...
    tri = triangulate(O, D)                      # O, D (N, K, 3) in one frame → points (N, 3)
    R, t = pose_from_rays(o, d, Q, kind="noncentral")    # known object on rays: X = R Q + t
    R, t, inl = pose_p3r_ransac(o, d, Q, threshold=0.1)  # minimal 3-ray solver in RANSAC
    relative_distance_error(P, P_true)           # evaluation, spec §7.5

Modules: :mod:`.motion` (generalised essential matrix, fallbacks, RANSAC),
:mod:`.triangulate`, :mod:`.pose`, :mod:`.evaluate`, :mod:`.errors`.
"""
from .errors import SfmError
from .motion import RelativeMotion, relative_motion

__all__ = ["SfmError", "RelativeMotion", "relative_motion"]
