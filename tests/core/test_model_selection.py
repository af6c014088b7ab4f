"""Model selection by cross-validation ranks the camera's true kind first.

Dense per-pixel scenes (core/sim/scenes.py) with σ = 0.3 px; the three generic
models are fitted and cross-validated (5 folds); the sweep over 40 seeds and every
camera type is benchmarks/model_selection.py.
"""
import pytest

from core.calib.compare import GENERIC_MODELS, compare_models
from core.sim.scenes import dense_scene


@pytest.mark.slow
@pytest.mark.parametrize("ctype,grids,kind", [("pinhole", 8, "central"),
                                              ("stereo", 8, "axial"),
                                              ("rig", 16, "noncentral")])
def test_cross_validation_ranks_the_true_kind_first(ctype, grids, kind):
    """The protocol's CV figure (every held-out observation, unpredicted ones at the
    penalty) is lowest for the true kind; the more general kinds fit at least as well
    in-sample but predict worse. A per-pixel model that leaves held-out pixels without a
    ray (coverage < 99 %) is never recommended, whatever its figure."""
    ms, _ = dense_scene(ctype, K=grids, seed=0, noise_px=0.3)
    cmp = compare_models(ms, GENERIC_MODELS)
    assert not cmp.failed
    by = {r["model"]: r for r in cmp.rows}
    true = f"generic-{kind}"
    for m in GENERIC_MODELS:
        if m != true:
            assert by[m]["cv_rms_px"] > by[true]["cv_rms_px"], (m, by[m]["cv_rms_px"])
    for m in GENERIC_MODELS[GENERIC_MODELS.index(true) + 1:]:
        assert by[m]["rms_px"] <= by[true]["rms_px"] * 1.1
    covered = [m for m in GENERIC_MODELS if by[m]["cv_coverage"] >= 0.99]
    assert cmp.recommended in covered or (cmp.recommended is None and not covered)
    if true in covered:
        assert cmp.recommended == true, cmp.reason


def test_held_out_image_pose_ignores_a_few_wrong_rays():
    """Cross-validation poses each test image against the frozen model; 10 % of its
    points on wrong rays (a rig's seam, two-point rays) must not tilt the pose."""
    import numpy as np

    from core.calib.chain import calibrate_generic
    from core.calib.compare import pose_with_frozen_model
    from core.calib.pose import pose_from_rays

    ms, _ = dense_scene("pinhole", K=6, seed=3)
    cal = calibrate_generic(ms, "central", robust=False)
    iid = cal.image_ids[2]
    px, X = ms[iid].active()
    k = list(cal.image_ids).index(iid)
    bad = np.random.default_rng(0).random(len(X)) < 0.1
    Xw = X.copy()
    Xw[bad, :2] += 2.0                                   # 20 % of the grid side off
    R, t = pose_with_frozen_model(cal.model, px, Xw)
    o, d = cal.model.unproject(px)
    R_ls, t_ls = pose_from_rays(o, d, Xw, kind="central")
    err = np.linalg.norm(t - cal.t[k])
    err_ls = np.linalg.norm(t_ls - cal.t[k])
    assert err < 0.05 * err_ls and err < 1e-3 * np.linalg.norm(cal.t[k])
    assert np.degrees(np.arccos(np.clip((np.trace(R.T @ cal.R[k]) - 1) / 2, -1, 1))) < 0.01
