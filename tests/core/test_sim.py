"""The simulator is the ground truth of every other test: check it against geometry."""
import json

import numpy as np
import pytest

from core.models import model_from_dict
from core.sim import (CAMERA_TYPES, MODES, PoseError, box_target, camera_geometry, default_pivot,
                      make_camera, observe_dense, observe_sparse, planar_grid, random_3d_points,
                      random_poses, visible_mask)

EXPECTED_KIND = {
    "pinhole": "central", "fisheye": "central", "parabolic": "central", "hyperbolic": "central",
    "spherical": "axial", "spherical-axial": "axial", "hyperbolic-offaxis": "noncentral",
    "stereo": "axial", "rig": "noncentral", "pushbroom": "axial",
}
IDS, GRID = planar_grid(9, 6, 1.0)


def camera_rays(cam, n=25):
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n * h // w))
    px = np.column_stack([uu.ravel(), vv.ravel()]) + 0.37
    o, d = cam.unproject(px)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    return px[ok], o[ok], d[ok]


def line_point_distance(o, d, X):
    w = X - o
    return np.linalg.norm(w - (w @ d if w.ndim == 1 else np.einsum("ij,ij->i", w, d))[..., None] * d,
                          axis=-1)


def line_line_distance(o1, d1, o2, d2):
    n = np.cross(d1, d2)
    nn = np.linalg.norm(n, axis=-1)
    par = nn < 1e-12
    dist = np.abs(np.einsum("ij,ij->i", o2 - o1, n)) / np.where(par, 1, nn)
    return np.where(par, line_point_distance(o1, d1, o2), dist)


def pluecker_singular_values(o, d):
    """Singular values of the rays' Plücker rows (m, d): the lines meeting every ray form
    its null space — dimension 3 for central rays, >= 1 for axial, 0 for non-central."""
    c = o.mean(axis=0)
    s = np.abs(o - c).max() + 1.0
    W = np.column_stack([np.cross((o - c) / s, d), d])
    sv = np.linalg.svd(W, compute_uv=False)
    return sv / sv[0]


@pytest.mark.parametrize("typ", CAMERA_TYPES)
def test_project_inverts_unproject(typ):
    cam = make_camera(typ, seed=5)
    px, o, d = camera_rays(cam)
    assert len(px) > 100
    assert np.allclose(np.linalg.norm(d, axis=1), 1, atol=1e-12)
    for lam in (2.0, 20.0):
        X = o + lam * d
        if hasattr(cam, "project_all"):
            allp = cam.project_all(X)                                  # (N, J, 2)
            err = np.nanmin(np.abs(allp - px[:, None, :]).max(axis=2), axis=1)
        else:
            err = np.abs(cam.project(X) - px).max(axis=1)
        assert np.nanmax(err) < 1e-6 and not np.isnan(err).any()


@pytest.mark.parametrize("typ", CAMERA_TYPES)
def test_kind_is_the_true_ray_geometry(typ):
    cam = make_camera(typ, seed=7)
    assert cam.kind == EXPECTED_KIND[typ]
    _, o, d = camera_rays(cam)
    sv = pluecker_singular_values(o, d)
    g = camera_geometry(cam)
    if cam.kind == "central":
        assert line_point_distance(o, d, g["center"]).max() < 1e-9      # one common point
        assert sv[-3] < 1e-12
    elif cam.kind == "axial":
        a, e = g["axis_point"], g["axis_dir"]
        assert line_line_distance(o, d, np.broadcast_to(a, o.shape),
                                  np.broadcast_to(e, d.shape)).max() < 1e-9   # meet the axis
        assert sv[-1] < 1e-12 and sv[-3] > 1e-3                          # a line, not a point
    else:
        assert sv[-1] > 1e-4                                             # no common line


@pytest.mark.parametrize("typ", ["spherical", "hyperbolic-offaxis", "stereo", "rig", "pushbroom"])
def test_sim_cameras_serialise_exactly(typ):
    cam = make_camera(typ, seed=2)
    cam2 = model_from_dict(json.loads(json.dumps(cam.to_dict())))
    assert type(cam2) is type(cam) and cam2.kind == cam.kind
    px, _, _ = camera_rays(cam, 12)
    for a, b in zip(cam.unproject(px), cam2.unproject(px)):
        assert np.array_equal(a, b)


def test_wide_cameras_see_beyond_180_degrees():
    for typ in ("fisheye", "parabolic", "hyperbolic", "spherical"):
        _, o, d = camera_rays(make_camera(typ), 60)
        axis = d.mean(axis=0) / np.linalg.norm(d.mean(axis=0))
        fov = 2 * np.degrees(np.arccos(np.clip(d @ axis, -1, 1))).max()
        assert fov >= 190, typ


def test_make_camera_rejects_bad_requests():
    with pytest.raises(ValueError, match="unknown camera type"):
        make_camera("cardboard")
    with pytest.raises(ValueError, match="no option"):
        make_camera("pinhole", baseline=3)
    assert make_camera("stereo", baseline=2.5).axis_dir is not None
    # a seed perturbs, the same seed reproduces
    a, b, c = (make_camera("rig", seed=s).to_dict() for s in (1, 1, 2))
    assert a == b and a != c


def test_targets():
    ids, pts = planar_grid(4, 3, 2.5)
    assert ids.tolist() == list(range(12)) and pts.shape == (12, 3)
    assert np.array_equal(pts[5], [2.5, 2.5, 0.0]) and (pts[:, 2] == 0).all()
    ids, pts = box_target(5, 4, 1.0, planes=3)
    assert len(pts) == 60 and len(np.unique(pts, axis=0)) == 60
    on_planes = np.isclose(pts, 0).sum(axis=1)
    assert (on_planes == 1).all()                          # each point on exactly one face
    _, pts2 = box_target(5, 4, 1.0, planes=2)
    assert len(pts2) == 40
    ids, pts = random_3d_points(50, center=(1, 2, 3), extent=4.0, seed=0)
    assert pts.shape == (50, 3) and (np.abs(pts - [1, 2, 3]) <= 2).all()
    with pytest.raises(ValueError):
        planar_grid(1, 5, 1.0)


@pytest.mark.parametrize("typ", CAMERA_TYPES)
def test_sparse_observations_lie_on_the_true_rays(typ):
    cam = make_camera(typ, seed=3)
    R, t = random_poses(cam, GRID, 4, seed=4)
    sc = observe_sparse(cam, IDS, GRID, R, t, seed=5)
    assert sc.image_ids() == ["grid00", "grid01", "grid02", "grid03"]
    for k, iid in enumerate(sc.image_ids()):
        im = sc.matches[iid]
        assert len(im) >= 0.6 * len(GRID)                       # random_poses' promise
        X = im.points @ R[k].T + t[k]
        o, d = sc.true_rays(iid)
        assert line_point_distance(o, d, X).max() < 1e-8
        assert (np.einsum("ij,ij->i", X - o, d) > 0).all()      # in front
        assert np.array_equal(im.pixels, sc.true_pixels[iid])  # no noise
        assert np.array_equal(im.points, GRID[im.point_ids])
        o2, d2 = cam.unproject(im.pixels)
        assert np.abs(d2 - d).max() < 1e-12
        # seen from the printed side of the grid
        assert ((o - X) @ R[k][:, 2] > 0).all()


def test_rig_observes_a_point_once_per_camera():
    cam = make_camera("stereo")
    R, t = random_poses(cam, GRID, 3, seed=1)
    sc = observe_sparse(cam, IDS, GRID, R, t)
    n_dup = sum(len(sc.matches[i].point_ids) - len(np.unique(sc.matches[i].point_ids))
                for i in sc.image_ids())
    assert n_dup > 0
    tiles = [cam.tile_of(sc.matches[i].pixels) for i in sc.image_ids()]
    assert all(set(np.unique(tl)) <= {0, 1} for tl in tiles)


def test_pixel_noise_and_outliers_have_the_requested_statistics():
    cam = make_camera("pinhole", seed=1)
    R, t = random_poses(cam, GRID, 30, seed=2)
    sigma, frac = 0.7, 0.1
    sc = observe_sparse(cam, IDS, GRID, R, t, noise_px=sigma, outlier_fraction=frac,
                        outlier_px=(5, 50), seed=3)
    err, out_err = [], []
    for iid in sc.image_ids():
        e = sc.matches[iid].pixels - sc.true_pixels[iid]
        m = sc.outlier[iid]
        assert m.sum() == round(frac * len(m))
        err.append(e[~m])
        out_err.append(np.linalg.norm(e[m], axis=1))
    err, out_err = np.vstack(err), np.concatenate(out_err)
    n = err.size
    assert abs(err.std() - sigma) < 4 * sigma / np.sqrt(2 * n)
    assert np.abs(err.mean(axis=0)).max() < 4 * sigma / np.sqrt(len(err))
    # outlier displacement: uniform 5..50 px plus the Gaussian noise
    assert out_err.min() > 5 - 4 * sigma and out_err.max() < 50 + 4 * sigma
    assert abs(np.median(out_err) - 27.5) < 6


@pytest.mark.parametrize("typ", ["pinhole", "fisheye", "spherical", "hyperbolic-offaxis", "rig",
                                 "pushbroom"])
def test_dense_observations(typ):
    cam = make_camera(typ, seed=1)
    R, t = random_poses(cam, GRID, 3, seed=2)
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.arange(0.0, w, 6), np.arange(0.0, h, 6))
    pixels = np.column_stack([uu.ravel(), vv.ravel()])
    extent = (0.0, 0.0, 8.0, 5.0)
    sc = observe_dense(cam, pixels, R, t, extent=extent, seed=0)
    o_all, d_all = cam.unproject(pixels)
    assert sc.dense
    for k, iid in enumerate(sc.image_ids()):
        im = sc.matches[iid]
        assert len(im) > 10
        assert np.array_equal(im.pixels, pixels[im.point_ids])
        q = im.points
        assert (q[:, 2] == 0).all()
        assert (q[:, 0] >= 0).all() and (q[:, 0] <= 8).all() and (q[:, 1] <= 5).all()
        X = q @ R[k].T + t[k]
        assert line_point_distance(o_all[im.point_ids], d_all[im.point_ids], X).max() < 1e-8
        # absent pixels: no ray, or the ray misses the grid's extent or reaches its back
        absent = np.setdiff1d(np.arange(len(pixels)), im.point_ids)
        oa, da = o_all[absent], d_all[absent]
        ok = np.isfinite(da).all(axis=1)
        n = R[k][:, 2]
        den = da[ok] @ n
        lam = ((t[k] - oa[ok]) @ n) / den
        qa = (oa[ok] + lam[:, None] * da[ok] - t[k]) @ R[k]
        inside = (qa[:, 0] >= 0) & (qa[:, 0] <= 8) & (qa[:, 1] >= 0) & (qa[:, 1] <= 5)
        assert not (inside & (lam > 0) & (den < 0)).any()


def test_dense_noise_is_on_target_coordinates():
    cam = make_camera("pinhole")
    R, t = random_poses(cam, GRID, 4, seed=0)
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.arange(0.0, w, 4), np.arange(0.0, h, 4))
    pixels = np.column_stack([uu.ravel(), vv.ravel()])
    sigma = 0.01
    sc = observe_dense(cam, pixels, R, t, noise=sigma, seed=1, extent=(0, 0, 8, 5))
    e = np.vstack([sc.matches[i].points - sc.true_points[i] for i in sc.image_ids()])
    assert (e[:, 2] == 0).all()
    assert abs(e[:, :2].std() - sigma) < 0.05 * sigma
    assert all(np.array_equal(sc.matches[i].pixels, sc.true_pixels[i]) for i in sc.image_ids())


@pytest.mark.parametrize("typ", ["pinhole", "fisheye", "spherical", "stereo", "rig", "pushbroom",
                                 "hyperbolic"])
@pytest.mark.parametrize("mode", MODES)
def test_pose_modes_have_their_property(typ, mode):
    cam = make_camera(typ, seed=11)
    R, t = random_poses(cam, GRID, 5, seed=12, mode=mode)
    assert R.shape == (5, 3, 3) and t.shape == (5, 3)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1)
    n = R[:, :, 2]
    centre = GRID.mean(axis=0)
    offsets = np.einsum("ki,ki->k", n, R @ centre + t)          # plane: n · X = offset
    for k in range(5):
        vis = visible_mask(cam, GRID @ R[k].T + t[k], n[k]).mean()
        assert vis >= 0.6
    if mode == "translation":
        assert np.array_equal(R, np.broadcast_to(R[0], R.shape))
        assert np.linalg.norm(t - t[0], axis=1)[1:].min() > 1e-3
    elif mode == "rotation":
        piv = default_pivot(cam)
        for k in range(5):
            assert np.abs((t[k] - piv) - R[k] @ R[0].T @ (t[0] - piv)).max() < 1e-9
        angles = [np.degrees(np.arccos((np.trace(R[k] @ R[0].T) - 1) / 2)) for k in range(1, 5)]
        assert min(angles) > 1
    elif mode in ("coplanar", "inplane"):
        assert np.abs(n - n[0]).max() < 1e-12
        assert np.abs(offsets - offsets[0]).max() < 1e-9
        if mode == "inplane":
            assert np.array_equal(R, np.broadcast_to(R[0], R.shape))
            assert np.abs((t - t[0]) @ n[0]).max() < 1e-9
    elif mode == "parallel":
        assert np.abs(n - n[0]).max() < 1e-12
        gaps = np.diff(np.sort(offsets))
        assert gaps.min() > 0.04 * np.ptp(GRID[:, :2], axis=0).max()
    else:  # general: well-conditioned — tilted 20–60° from the viewing ray, varied distances
        o, d = cam.unproject(cam.project(R @ centre + t) if not hasattr(cam, "project_all")
                             else np.array([cam.project((R[k] @ centre + t[k])[None])[0]
                                            for k in range(5)]))
        ok = np.isfinite(d).all(axis=1)
        tilt = np.degrees(np.arccos(np.clip(-np.einsum("ki,ki->k", d[ok], n[ok]), -1, 1)))
        assert ok.sum() >= 3 and (tilt > 19).all() and (tilt < 61).all()
        dist = np.linalg.norm(R @ centre + t - o, axis=1)[ok]
        assert dist.max() / dist.min() > 1.1


def test_omnidirectional_poses_surround_the_camera():
    cam = make_camera("fisheye")                       # 200° field of view
    R, t = random_poses(cam, GRID, 16, seed=3)
    c = R @ GRID.mean(axis=0) + t
    ang = np.degrees(np.arctan2(np.linalg.norm(c[:, :2], axis=1), c[:, 2]))
    assert ang.max() > 80                              # beside (or behind) the camera
    az = np.degrees(np.arctan2(c[:, 1], c[:, 0]))
    assert np.ptp(az) > 180                            # on several sides


def test_pose_errors_are_one_line_value_errors():
    cam = make_camera("pinhole")
    with pytest.raises(PoseError, match="unknown pose mode"):
        random_poses(cam, GRID, 3, mode="sideways")
    with pytest.raises(PoseError, match="no pose found"):
        random_poses(cam, GRID, 2, seed=0, distance=(0.01, 0.02), max_tries=20)
    assert issubclass(PoseError, ValueError)


def test_3d_targets_observed():
    ids, pts = box_target(5, 4, 1.0)
    cam = make_camera("pinhole")
    R, t = random_poses(cam, pts, 3, seed=0, min_visible=0.5)
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=0.1, seed=1)
    assert all(len(sc.matches[i]) >= 0.5 * len(pts) for i in sc.image_ids())
    faces = set()
    for i in sc.image_ids():
        faces |= set(np.argmax(np.isclose(sc.matches[i].points, 0), axis=1).tolist())
    assert len(faces) >= 2                              # more than one plane: a 3D target


def test_hyperbolic_mirror_is_central_at_the_focus_and_axial_on_the_axis():
    """Validates the ray tracing: a pinhole at the outer focus sees through the inner one."""
    cam = make_camera("hyperbolic-offaxis", offset=(0.0, 0.0, 0.0))
    assert cam.kind == "central"
    _, o, d = camera_rays(cam)
    assert line_point_distance(o, d, np.zeros(3)).max() < 1e-9
    # the world ray continues away from the inner focus (the mirror is between)
    assert (np.einsum("ij,ij->i", o, d) > 0).all()
    cam = make_camera("hyperbolic-offaxis", offset=(0.0, 0.0, 0.3))
    assert cam.kind == "axial"
    _, o, d = camera_rays(cam)
    assert line_point_distance(o, d, np.zeros(3)).max() > 1e-3       # no longer central
    ez = np.tile([0.0, 0.0, 1.0], (len(o), 1))
    assert line_line_distance(o, d, np.zeros_like(o), ez).max() < 1e-9


def test_spherical_mirror_reflection_law():
    cam = make_camera("spherical", seed=4)
    px, o, d = camera_rays(cam)
    assert np.allclose(np.linalg.norm(o, axis=1), cam.a, atol=1e-12)   # on the sphere
    v = o - np.array(cam.cam_center)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    n = o / cam.a
    # equal angles with the normal, coplanar with it
    assert np.abs(np.einsum("ij,ij->i", d, n) + np.einsum("ij,ij->i", v, n)).max() < 1e-12
    assert np.abs(np.einsum("ij,ij->i", np.cross(v, n), d)).max() < 1e-12
    # pixels off the mirror have no ray
    o_out, _ = cam.unproject(np.array([[0.0, 0.0], [639.0, 479.0]]))
    assert np.isnan(o_out).all()
