"""The SfM pipeline end to end on simulated mixtures (core/sfm/reconstruct.py)."""
import json
import threading

import numpy as np
import pytest

from core.jobs import Cancelled
from core.sfm.errors import SfmError
from core.sfm.reconstruct import Tracks, reconstruct
from core.sim.sfm_scenes import sfm_scene


def _tracks(sc):
    v, p = np.nonzero(sc.seen)
    return Tracks(v, p, sc.pixels[v, p])


def _shape_error(P, T):
    """Mean relative distance error (%) after scaling both to unit RMS about the centroid."""
    ok = np.isfinite(P).all(1)
    P, T = P[ok], T[ok]
    i, j = np.triu_indices(len(P), 1)
    nP = np.sqrt(np.sum((P - P.mean(0)) ** 2))
    nT = np.sqrt(np.sum((T - T.mean(0)) ** 2))
    dP = np.linalg.norm(P[i] - P[j], axis=1) / nP
    dT = np.linalg.norm(T[i] - T[j], axis=1) / nT
    return 100 * float(np.mean(np.abs(dP - dT) / dT))


@pytest.mark.parametrize("cams", [("stereo", "fisheye"), ("pinhole", "fisheye"),
                                  ("catadioptric", "pinhole"), ("rig", "noncentral"),
                                  ("pinhole", "fisheye", "stereo")])
def test_exact_without_noise(cams):
    sc = sfm_scene(cams, scene="house", n_points=50, seed=1)
    rec = reconstruct(sc.models, _tracks(sc), ba="both")
    T = sc.points[rec.point_ids]
    assert rec.registered.all() and np.isfinite(rec.points).all()
    assert set(rec.bundles) == {"ray-point", "reprojection"}
    for name in ("linear", "ray-point", "reprojection"):
        assert _shape_error(rec.points_of(name), T) < 1e-5
    if rec.scale_known:                          # metric: the points themselves
        assert np.abs(rec.points - T).max() < 1e-5 * np.abs(T).max()
        assert np.abs(rec.t - sc.t).max() < 1e-5 * np.abs(sc.t).max()
    assert np.abs(rec.R - sc.R).max() < 1e-6
    assert rec.bundles["ray-point"].rms < 1e-8


def test_noise_ba_lowers_the_cost_and_the_error_is_graceful():
    errs = []
    for seed in range(3):
        sc = sfm_scene(("pinhole", "pinhole"), scene="house", n_points=60, noise_px=0.5,
                       seed=seed)
        rec = reconstruct(sc.models, _tracks(sc), ba="both", seed=seed)
        T = sc.points[rec.point_ids]
        for b in rec.bundles.values():
            assert b.rms < b.rms_start and b.iterations >= 1
            assert np.all(np.diff(b.history) <= 1e-9 * b.history[0])
        errs.append([_shape_error(rec.points_of(k), T) for k in ("linear", "reprojection")])
    errs = np.array(errs)
    assert (errs < 5.0).all()
    assert errs[:, 1].mean() <= errs[:, 0].mean()


def test_report_is_json_and_holds_the_degeneracy_report():
    sc = sfm_scene(("stereo", "fisheye"), scene="house", n_points=40, seed=2)
    rec = reconstruct(sc.models, _tracks(sc), ba="ray-point")
    rep = json.loads(json.dumps(rec.report()))
    assert rep["motion"]["method"] == "central-approx" and rep["motion"]["nullity"] >= 4
    assert rep["scale_known"] and rep["n_views"] == 2 and rep["n_points"] == len(sc.points)
    assert rep["bundles"]["ray-point"]["iterations"] == len(rep["bundles"]["ray-point"]
                                                            ["history"]) - 1
    none = reconstruct(sc.models, _tracks(sc), ba="none")
    assert none.bundles == {} and np.array_equal(none.points, none.linear_points)


def test_progress_and_cancel():
    sc = sfm_scene(("pinhole", "fisheye", "pinhole"), scene="cloud", n_points=40, seed=3)
    seen = []
    reconstruct(sc.models, _tracks(sc), ba="both", progress=lambda d, n, m: seen.append((d, n)))
    assert seen[-1][0] == seen[-1][1] == len(seen)
    stop = threading.Event()
    stop.set()
    with pytest.raises(Cancelled):
        reconstruct(sc.models, _tracks(sc), cancel=stop)


def test_bad_input():
    sc = sfm_scene(("pinhole", "fisheye"), scene="house", n_points=40, seed=0)
    tr = _tracks(sc)
    with pytest.raises(SfmError, match="at least 2 views"):
        reconstruct(sc.models[:1], tr)
    with pytest.raises(SfmError, match="unknown camera model"):
        reconstruct([sc.models[0], "fisheye"], tr)
    with pytest.raises(SfmError, match="view index"):
        reconstruct(sc.models, Tracks(tr.view + 1, tr.point, tr.pixel))
    few = np.isin(tr.point, np.arange(5))
    with pytest.raises(SfmError, match="at least 8 needed"):
        reconstruct(sc.models, Tracks(tr.view[few], tr.point[few], tr.pixel[few]))
    with pytest.raises(SfmError, match="bundle adjustment"):
        reconstruct(sc.models, tr, ba="classic")
    with pytest.raises(SfmError, match="match in length"):
        Tracks(tr.view, tr.point[:-1], tr.pixel)
    with pytest.raises(SfmError, match="integers"):
        Tracks(tr.view.astype(float), tr.point, tr.pixel)


def _wall(sc, label=0):
    v, p = np.nonzero(sc.seen & (sc.planes == label)[None])
    return Tracks(v, p, sc.pixels[v, p])


def test_planar_scene_central_views_five_point_and_ambiguity_warning():
    sc = sfm_scene(("pinhole", "fisheye", "pinhole"), scene="house", n_points=100, seed=4)
    tr = _wall(sc)
    two = np.isin(tr.view, [0, 1])
    rec2 = reconstruct(sc.models[:2], Tracks(tr.view[two], tr.point[two], tr.pixel[two]))
    assert rec2.bundles["ray-point"].rms < 1e-8           # an exact motion, either branch
    assert any("coplanar" in w for w in rec2.warnings)
    rec3 = reconstruct(sc.models, tr, ba="ray-point")        # a third view: one solution
    assert not any("coplanar" in w for w in rec3.warnings)
    assert _shape_error(rec3.points, sc.points[rec3.point_ids]) < 1e-4
    assert np.abs(rec3.R - sc.R).max() < 1e-5


def test_plane_motions_hold_the_true_motion_and_reject_a_non_planar_scene():
    from core.sfm.five_point import plane_motions
    sc = sfm_scene(("pinhole", "fisheye"), scene="house", n_points=100, seed=5)
    both = sc.seen[0] & sc.seen[1]
    wall = both & (sc.planes == 0)
    rays = [a for v in (0, 1) for a in sc.models[v].unproject(sc.pixels[v][wall])]
    cands = plane_motions(*rays)
    assert 1 <= len(cands) <= 4 and all(c.method == "plane" for c in cands)
    u = sc.t[1] / np.linalg.norm(sc.t[1])
    assert min(np.abs(c.R - sc.R[1]).max() + np.linalg.norm(c.t - u) for c in cands) < 1e-5
    rays = [a for v in (0, 1) for a in sc.models[v].unproject(sc.pixels[v][both])]
    assert plane_motions(*rays) == []


def test_refine_rays_in_the_pipeline():
    """Plumbing: one ray per pixel of one model object; without pixels shared by two views
    nothing is refined and the result is the calibration-fixed one."""
    sc = sfm_scene(("stereo", "fisheye", "fisheye"), scene="house", n_points=50, seed=6)
    tr = _tracks(sc)
    assert sc.models[1] == sc.models[2]
    rec = reconstruct(sc.models, tr, ba="ray-point", refine_rays=True)
    plain = reconstruct(sc.models, tr, ba="ray-point")
    b = rec.bundles["ray-point"]
    cams = np.minimum(tr.view, 1)[rec.used]
    assert len(b.ray_origins) == len(np.unique(np.column_stack([cams, tr.pixel[rec.used]]),
                                               axis=0))
    assert b.rms < 1e-8 and np.abs(rec.points - plain.points).max() < 1e-9


def test_pixel_scale_is_the_focal_length_of_a_pinhole_and_survives_missing_rays():
    from core.sfm.start import pixel_scale
    sc = sfm_scene(("pinhole", "fisheye"), noise_px=0.0, seed=0)
    m = sc.models[0]
    px = np.array([[m.cx, m.cy], [m.cx + 1e6, m.cy]])       # the second has no ray
    _, B = m.unproject(px)
    k = pixel_scale(m, px, B)
    assert k[0] == pytest.approx((m.fx + m.fy) / 2, rel=1e-3) and k[1] == k[0]
