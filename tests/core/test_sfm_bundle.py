"""Ray–point bundle adjustment for SfM (core/sfm/bundle.py, spec §7.4)."""
import numpy as np
import pytest
from sfm_rays import perturbed, ray_scene

from core.sfm.bundle import (PoseLayout, d_rodrigues, ray_point_ba, ray_point_residual,
                             refined_ray_residual)
from core.sfm.errors import SfmError
from core.geometry import rodrigues


def _fd_jacobian(layout, view, point, residual, x, h=1e-6):
    def f(z):
        y = layout.view_points(z, view, point)[0]
        return residual(y)[0].ravel()
    J = np.zeros((2 * len(view), layout.n))
    for k in range(layout.n):
        e = np.zeros(layout.n)
        e[k] = h
        J[:, k] = (f(x + e) - f(x - e)) / (2 * h)
    return J


@pytest.mark.parametrize("fix_scale,cost", [(False, "angle"), (True, "angle"),
                                            (False, "distance")])
def test_analytic_jacobian_matches_finite_differences(fix_scale, cost):
    sc = ray_scene(("stereo", "central", "oblique"), n_points=6, seed=3)
    R, t, C = perturbed(sc)
    layout = PoseLayout(R, t, len(C), fix_scale)
    rng = np.random.default_rng(0)
    x = layout.x0(C) + np.concatenate([rng.normal(0, 0.2, layout.n_pose),
                                       np.zeros(3 * len(C))])
    k = rng.uniform(100, 500, len(sc.view))
    res = ray_point_residual(sc.origins, sc.directions, cost, k)
    y, d_pose, d_point = layout.view_points(x, sc.view, sc.point)
    J = layout.jacobian(sc.view, sc.point, res(y)[1], d_pose, d_point).toarray()
    Jn = _fd_jacobian(layout, sc.view, sc.point, res, x)
    assert np.abs(J - Jn).max() < 1e-6 * max(1.0, np.abs(Jn).max())


def test_d_rodrigues_matches_finite_differences():
    for w in (np.array([0.3, -0.2, 0.5]), np.zeros(3), np.array([1e-9, 0, 0])):
        num = np.stack([(rodrigues(w + e) - rodrigues(w - e)) / 2e-6 for e in np.eye(3) * 1e-6])
        assert np.abs(d_rodrigues(w) - num).max() < 1e-6


@pytest.mark.parametrize("kinds", [("stereo", "central"), ("oblique", "oblique", "central"),
                                   ("stereo", "stereo")])
def test_exact_recovery_from_perturbed_start_noncentral(kinds):
    sc = ray_scene(kinds, n_points=25, seed=1)
    for seed in (1, 2):
        R, t, C = perturbed(sc, seed=seed)
        res = ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C)
        assert np.abs(res.points - sc.points).max() < 1e-6
        assert np.abs(res.R - sc.R).max() < 1e-8 and np.abs(res.t - sc.t).max() < 1e-6
        assert res.rms < 1e-8 < res.rms_start
        assert res.iterations == len(res.history) - 1 >= 1
        assert np.all(np.diff(res.history) <= 1e-12 * res.history[0])


def test_exact_recovery_central_pair_up_to_the_fixed_scale():
    sc = ray_scene(("central", "central", "central"), n_points=25, seed=2)
    R, t, C = perturbed(sc, seed=4)
    res = ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, fix_scale=True)
    s = np.linalg.norm(t[1]) / np.linalg.norm(sc.t[1])
    assert np.linalg.norm(res.t[1]) == pytest.approx(np.linalg.norm(t[1]), rel=1e-12)
    assert np.abs(res.points - s * sc.points).max() < 1e-6
    assert np.abs(res.t - s * sc.t).max() < 1e-6 and np.abs(res.R - sc.R).max() < 1e-8
    assert res.rms < 1e-8


def test_noise_improves_start_and_robust_loss_runs():
    errs = []
    for seed in range(3):
        sc = ray_scene(("stereo", "oblique"), n_points=40, noise=2e-3, seed=seed)
        R, t, C = perturbed(sc, seed=seed + 5)
        res = ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, loss="huber",
                           f_scale=0.05)
        best = ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, sc.R, sc.t, sc.points,
                            loss="huber", f_scale=0.05)
        e0 = np.sqrt(np.mean(np.sum((C - sc.points) ** 2, 1)))
        e1 = np.sqrt(np.mean(np.sum((res.points - sc.points) ** 2, 1)))
        errs.append((e0, e1))
        assert res.rms < res.rms_start and 1e-4 < res.rms < 0.1
        assert np.abs(res.points - best.points).max() < 1e-4      # the optimum near the truth
    assert all(e1 < 0.6 * e0 for e0, e1 in errs)


def test_bad_input_is_refused():
    sc = ray_scene(("central", "central"), n_points=5)
    R, t, C = perturbed(sc)
    with pytest.raises(SfmError, match="out of range"):
        ray_point_ba(sc.view + 1, sc.point, sc.origins, sc.directions, R, t, C)
    with pytest.raises(SfmError, match="finite"):
        ray_point_ba(sc.view, sc.point, sc.origins * np.nan, sc.directions, R, t, C)
    with pytest.raises(SfmError, match="loss"):
        ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, loss="l3")
    with pytest.raises(SfmError, match="2 views"):
        ray_point_ba(sc.view[:5], sc.point[:5], sc.origins[:5], sc.directions[:5], R[:1], t[:1], C)


def _calibration_rays(sc, n_rays=6, seed=7):
    """The scene's observations (fixed rays, ids 1000+) plus n_rays camera rays (ids 0..)
    each seen from the 3 views at a point of its own, which the other two views see through
    exact fixed rays. Returns observations, true lines (origins, directions), points."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.2, 0.2, (n_rays, 3))
    b = rng.normal(0, 0.15, (n_rays, 3)) + [0, 0, 1]
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    C = [sc.points]
    view, point, A, B, ray = [sc.view], [sc.point], [sc.origins], [sc.directions], \
        [1000 + np.arange(len(sc.view))]
    nid, fixed = len(sc.points), 1000 + len(sc.view)
    for k in range(n_rays):
        for v in range(3):
            X = sc.R[v] @ (a[k] + rng.uniform(9, 13) * b[k]) + sc.t[v]
            C.append(X[None])
            view.append([v]), point.append([nid]), A.append(a[k][None]), B.append(b[k][None])
            ray.append([k])
            for u in {0, 1, 2} - {v}:
                y = (X - sc.t[u]) @ sc.R[u]
                view.append([u]), point.append([nid]), A.append(np.zeros((1, 3)))
                B.append((y / np.linalg.norm(y))[None]), ray.append([fixed])
                fixed += 1
            nid += 1
    cat = np.concatenate
    return (cat(view), cat(point), cat(A), cat(B), cat(ray)), (a, b), np.vstack(C)


def test_refined_rays_jacobian_and_exact_recovery_of_perturbed_rays():
    sc = ray_scene(("stereo", "stereo", "stereo"), n_points=20, seed=8)
    (view, point, A, B, ray), (a, b), C = _calibration_rays(sc)
    cal = ray < 1000
    rng = np.random.default_rng(3)
    dA, dB = rng.normal(0, 0.02, (len(a), 3)), rng.normal(0, 0.01, (len(a), 3))
    A, B = A.copy(), B.copy()
    A[cal] += dA[ray[cal]]
    B[cal] = (B[cal] + dB[ray[cal]]) / np.linalg.norm(B[cal] + dB[ray[cal]], axis=1,
                                                      keepdims=True)
    R0, t0, _ = perturbed(sc, rot=0.01, trans=0.1, seed=4)
    C0 = C + rng.normal(0, 0.1, C.shape)
    layout = None
    for cost in ("angle", "distance"):
        res, n_extra = refined_ray_residual(A, B, ray, view, cost, np.full(len(A), 300.0))
        assert n_extra == 4 * len(a)
        layout = PoseLayout(R0, t0, len(C), False, n_extra)
        x = layout.x0(C0) + rng.normal(0, 0.01, layout.n)
        y, d_pose, d_point = layout.view_points(x, view, point)
        r, G, extra = res(y, layout.extra(x))
        J = layout.jacobian(view, point, G, d_pose, d_point, extra).toarray()
        f = lambda z: res(layout.view_points(z, view, point)[0], layout.extra(z))[0].ravel()  # noqa: E731
        Jn = np.column_stack([(f(x + e) - f(x - e)) / 2e-6 for e in np.eye(layout.n) * 1e-6])
        assert np.abs(J - Jn).max() < 1e-6 * np.abs(Jn).max()
    fixed = ray_point_ba(view, point, A, B, R0, t0, C0)
    assert fixed.rms > 1e-3 and fixed.ray_origins is None
    out = ray_point_ba(view, point, A, B, R0, t0, C0, ray=ray, refine_rays=True)
    assert out.rms < 1e-9
    assert np.abs(out.points - C).max() < 1e-6 and np.abs(out.t - sc.t).max() < 1e-6
    d = out.ray_directions[:len(a)]
    assert np.abs(np.abs(np.sum(d * b, axis=1)) - 1).max() < 1e-10
    w = out.ray_origins[:len(a)] - a
    assert np.linalg.norm(w - np.sum(w * b, axis=1, keepdims=True) * b, axis=1).max() < 1e-6
    with pytest.raises(SfmError, match="ray id"):
        ray_point_ba(view, point, A, B, R0, t0, C0, refine_rays=True)


@pytest.mark.parametrize("cams", [("central", "central"), ("stereo", "central")])
def test_sparse_steps_reach_the_dense_optimum(cams):
    sc = ray_scene(cams, n_points=150, noise=1e-3, seed=4)
    R, t, C = perturbed(sc, seed=9)
    fix = cams == ("central", "central")
    out = {s: ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, fix_scale=fix,
                           tr_solver=s) for s in ("lsmr", "exact")}
    lsmr, exact = out["lsmr"], out["exact"]
    assert lsmr.success and lsmr.history[-1] == pytest.approx(exact.history[-1], rel=1e-6)
    assert np.abs(lsmr.points - exact.points).max() < 1e-5
    assert lsmr.iterations <= exact.iterations + 3
    with pytest.raises(SfmError, match="trust-region solver"):
        ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, tr_solver="qr")


def test_angle_cost_observes_the_scale_the_distance_cost_shrinks():
    """A rig + a central camera, noisy rays, the scale free: the angle cost keeps the
    scene's scale (the rig observes it); the spec's metric distance falls with the
    square of the scale and shrinks the scene (why it needs the scale held)."""
    scales = []
    for seed in range(3):
        sc = ray_scene(("stereo", "central"), n_points=40, noise=2e-3, seed=seed)
        R, t, C = perturbed(sc, seed=seed + 5)
        scales.append([np.linalg.norm(ray_point_ba(sc.view, sc.point, sc.origins, sc.directions,
                                                   R, t, C, cost=c).t[1]) / np.linalg.norm(sc.t[1])
                       for c in ("angle", "distance")])
    angle, distance = np.array(scales).T
    assert np.abs(angle - 1).max() < 0.2
    assert distance.mean() < angle.mean() - 0.15
    with pytest.raises(SfmError, match="cost"):
        ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C, cost="l2")
    with pytest.raises(SfmError, match="pixel_scale"):
        ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C,
                     pixel_scale=np.zeros(len(sc.view)))
