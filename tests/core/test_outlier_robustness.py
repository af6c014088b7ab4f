"""10% wrong matches (moved 5–50 px) in per-pixel data with σ = 0.5 px noise: after the
robust calibration flags them, the noise-only figures are met and the flagged points are
the planted ones; the flags are written back to a copy of the match set."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from core.calib.chain import calibrate_generic
from core.calib.outliers import (detect_outliers, flag_outliers,
                                 local_inconsistency, robust_sigma)
from core.matches import FLAG_RESIDUAL_OUTLIER, REJECTED
from core.sim.scenes import dense_scene, errors

SIGMA = 0.5


@pytest.mark.slow
@pytest.mark.parametrize("ctype,seed,step", [("pinhole", 0, 24), ("pinhole", 1, 24), ("stereo", 0, 16),
                                                ("pushbroom", 0, 16)])
def test_planted_outliers_are_flagged_and_figures_met(ctype, seed, step):
    kw = dict(K=12, seed=seed, noise_px=SIGMA, min_views=5, step=step)
    ms, truth = dense_scene(ctype, outliers=0.10, **kw)
    kind = truth["camera"].kind
    cal = calibrate_generic(ms, kind, robust=True)
    tp = fp = fn = 0
    for iid in ms.ids():
        planted, flagged = truth["planted"][iid], cal.outliers[iid]
        tp += int((planted & flagged).sum())
        fp += int((~planted & flagged).sum())
        fn += int((planted & ~flagged).sum())
    precision, recall = tp / (tp + fp), tp / (tp + fn)
    p, n = cal.info["n_params"], cal.info["n_residuals"]
    per_coord, expected = cal.rms_px() / np.sqrt(2), SIGMA * np.sqrt(1 - p / n)
    clean_ms, _ = dense_scene(ctype, **kw)                # the same scene without outliers
    clean = calibrate_generic(clean_ms, kind, robust=False)
    med = np.median(errors(cal, ms, truth, align=True)["angle"])
    med0 = np.median(errors(clean, clean_ms, truth, align=True)["angle"])
    print(f"\n{ctype} seed {seed}: {tp + fn} planted, precision {precision:.3f}, recall "
          f"{recall:.3f}; per-coordinate RMS {per_coord:.4f} px vs expected {expected:.4f}; "
          f"median ray error {med:.4f}° (noise only: {med0:.4f}°)")
    assert tp + fn > 50
    assert precision >= 0.95 and recall >= 0.95
    assert abs(per_coord / expected - 1) < 0.10
    assert med < 1.25 * med0
    # the flags go back into a copy of the match set, with the reason bit
    before = ms.copy()
    ms2, changed = flag_outliers(cal, ms)
    assert ms.same_as(before)                              # input untouched
    for iid in ms.ids():
        im2 = ms2[iid]
        m = cal.outliers[iid]
        assert np.array_equal(changed[iid], m)
        assert np.all(im2.point_status[m] == REJECTED)
        assert np.all(im2.point_flags[m] & FLAG_RESIDUAL_OUTLIER)
        assert np.array_equal(im2.point_status[~m], ms[iid].point_status[~m])
    # re-detection from the residuals alone (flags cleared) finds (nearly) the same points
    blank = replace(cal, outliers={i: np.zeros_like(m) for i, m in cal.outliers.items()},
                    used={i: cal.used[i] | cal.outliers[i] for i in cal.used})
    _, again_flags = flag_outliers(blank, ms, redetect=True)
    differ = sum(int((again_flags[i] != cal.outliers[i]).sum()) for i in ms.ids())
    assert differ <= 0.05 * cal.n_outliers()
    # recalibrating the cleaned set without robust steps gives the same figures
    again = calibrate_generic(ms2, kind, robust=False)
    assert abs(again.rms_px() / cal.rms_px() - 1) < 0.05


def test_robust_scale_and_threshold():
    rng = np.random.default_rng(0)
    e = np.linalg.norm(rng.normal(0, 0.5, (20000, 2)), axis=1)
    assert abs(robust_sigma(e) - 0.5) < 0.01
    bad = np.concatenate([e, rng.uniform(5, 50, 2000)])
    assert abs(robust_sigma(bad) - 0.5) < 0.05             # 10 % outliers barely move it
    m = detect_outliers(bad)
    assert m[20000:].all() and m[:20000].mean() < 1e-3
    assert not detect_outliers(bad, min_error=100.0).any()


def test_local_inconsistency_finds_wrong_matches_before_calibration():
    ms, truth = dense_scene("pinhole", K=4, seed=2, noise_px=SIGMA, outliers=0.1, step=16)
    tp = fn = fp = 0
    for iid in ms.ids():
        f = local_inconsistency(ms[iid].pixels, ms[iid].points)
        pl = truth["planted"][iid]
        tp, fn, fp = tp + int((f & pl).sum()), fn + int((~f & pl).sum()), fp + int((f & ~pl).sum())
    assert tp / (tp + fn) > 0.9                            # recall: the start stays clean
    assert fp < 0.15 * sum(len(ms[i]) for i in ms.ids())   # suspects are judged again later
