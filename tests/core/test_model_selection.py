"""Model selection by cross-validation recommends the camera's true kind.

Dense per-pixel scenes (tests/core/chain_scenes.py) with σ = 0.3 px; the three generic
models are fitted and cross-validated (5 folds); the sweep over 40 seeds and every
camera type is benchmarks/model_selection.py.
"""
import pytest

from chain_scenes import dense_scene
from core.calib.compare import GENERIC_MODELS, compare_models


@pytest.mark.parametrize("ctype,grids,kind", [("pinhole", 8, "central"),
                                              ("stereo", 8, "axial"),
                                              ("rig", 16, "noncentral")])
def test_recommended_model_has_the_true_kind(ctype, grids, kind):
    ms, _ = dense_scene(ctype, K=grids, seed=0, noise_px=0.3)
    cmp = compare_models(ms, GENERIC_MODELS)
    assert not cmp.failed
    assert cmp.recommended == f"generic-{kind}", cmp.reason
    by = {r["model"]: r for r in cmp.rows}
    # the more general models fit at least as well as the recommended one but predict worse
    general = GENERIC_MODELS[GENERIC_MODELS.index(cmp.recommended) + 1:]
    for m in general:
        assert by[m]["rms_px"] <= by[cmp.recommended]["rms_px"] * 1.1
    for m in GENERIC_MODELS:
        if m != cmp.recommended:
            assert by[m]["cv_rms_px"] > by[cmp.recommended]["cv_rms_px"]
