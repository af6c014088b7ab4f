"""The linear start's "the data fit the central model poorly" warning, judged by the final fit.

A generic calibration of a real fisheye (8x6 chessboard) fitted at 0.215 px RMS but kept
the linear start's warning "the data fit the central model poorly (2.7 % …)": the start
solves from a few grids without bundle adjustment. Rule: the warning stays only when the
final reprojection RMS of the inliers is above POOR_FIT_PX (1 px), and then says it.
"""
from __future__ import annotations

import numpy as np

from core.calib.finish import POOR_FIT_PX, _inlier_rms, fit_warnings

LIN = ("central_planar: the data fit the central model poorly (ray–point RMS 2.7% of the grid "
       "size): wrong model kind or outliers")
OTHER = "planar grids only: mirror ambiguity resolved by the convention 'camera on the +z side of grid 0'"


def test_a_good_final_fit_drops_the_linear_start_warning():
    assert fit_warnings([OTHER, LIN], 0.215, "central") == [OTHER]


def test_a_poor_final_fit_keeps_it_with_the_final_rms():
    out = fit_warnings([LIN, OTHER], 3.2, "central")
    assert out[1] == OTHER and out[0].startswith(LIN)
    assert "3.2 px" in out[0] and f"{POOR_FIT_PX:g} px" in out[0]
    assert fit_warnings([LIN], float("nan"), "central")[0].startswith(LIN)  # nothing fitted


def test_the_inlier_rms_leaves_out_outliers_and_unprojected_points():
    r = {"a": np.array([[0.3, 0.4], [30.0, 0.0], [np.nan, np.nan]])}
    used = {"a": np.array([True, True, True])}
    out = {"a": np.array([False, True, False])}
    assert abs(_inlier_rms(r, used, out) - 0.5) < 1e-12
