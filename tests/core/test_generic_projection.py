"""GenericModel.project: the central inverse table and the analytic-Jacobian search.

Ground truth from simulated cameras (core.sim): a generic model is fitted to the true
rays on a pixel grid, so unproject(project(X)) must pass through X, and project must
give the pixels the old finite-difference search gives, wherever both converge."""
import numpy as np
import pytest

from core.models import GenericModel
from core.models.base import ModelError
from core.models._ct import CTPatches
from core.models._inverse import unstereographic
from core.models.generic import search_project
from core.sim import camera_geometry, make_camera

CENTRAL = ("pinhole", "fisheye", "hyperbolic", "parabolic")   # fisheye 200°, catadioptric 220°


def fit(camera, nu=40, nv=30, noise=0.0, seed=0, keep=None):
    """Generic model of ``camera`` from its rays on an nu x nv pixel grid (``keep``:
    a pixel mask, ``noise``: rad of direction noise)."""
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, nu), np.linspace(0, h - 1, nv))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = camera.unproject(px)
    ok = np.isfinite(d).all(axis=1) & (True if keep is None else keep(px))
    d = d[ok] + noise * np.random.default_rng(seed).normal(size=d[ok].shape)
    g = camera_geometry(camera)
    return GenericModel(px[ok], o[ok], d, camera.image_size, kind=g["kind"], center=g.get("center"),
                        axis_point=g.get("axis_point"), axis_dir=g.get("axis_dir"))


def in_area_points(model, n, seed):
    """(pixels (M, 2) of the calibrated area, scene points X (M, 3) on their rays)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform([0, 0], np.array(model.image_size) - 1.0, (n, 2))
    q = q[model.in_area(q)]
    o, d = model.unproject(q)
    return q, o + rng.choice([0.5, 3.0, 40.0, 1e4], (len(q), 1)) * d


def old_search(model, X):
    """The search GenericModel.project used before: finite differences from the three
    calibrated rays passing closest."""
    out = np.full((len(X), 2), np.nan)
    o, d = model._rays_at_nodes
    _, idx = model._dir_tree.query((X - model._ref_point) / np.linalg.norm(
        X - model._ref_point, axis=1, keepdims=True), k=12)
    err = np.linalg.norm((X[:, None] - o[idx]) / np.linalg.norm(X[:, None] - o[idx], axis=2,
                                                                  keepdims=True) - d[idx], axis=2)
    best = np.take_along_axis(idx, np.argsort(err, axis=1)[:, :3], axis=1)
    for j in range(3):
        todo = np.flatnonzero(np.isnan(out[:, 0]))
        out[todo] = search_project(model.unproject, X[todo], model._start_pixels[best[todo, j]],
                                   tol=model.project_tol)
    return out


@pytest.mark.parametrize("seed", [None, 1])
@pytest.mark.parametrize("kind", CENTRAL)
def test_central_projection_returns_the_pixel_whose_ray_passes_through_the_point(kind, seed):
    model = fit(make_camera(kind, seed=seed))
    q, X = in_area_points(model, 3000, seed=3 if seed is None else seed)
    px = model.project(X)
    assert np.isfinite(px).all()
    assert np.abs(px - q).max() < 1e-6
    o, d = model.unproject(px)
    w = X - o
    miss = np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)
    assert (miss / np.linalg.norm(w, axis=1)).max() < 1e-8           # angle, rad


def test_fisheye_beyond_180_degrees_and_behind_the_camera():
    cam = make_camera("fisheye")                                     # 200° field of view
    model = fit(cam)
    q, X = in_area_points(model, 4000, seed=5)
    theta = np.degrees(np.arccos(np.clip(X[:, 2] / np.linalg.norm(X, axis=1), -1, 1)))
    back = theta > 92                                                # behind the image plane
    assert back.sum() > 20
    assert np.abs(model.project(X[back]) - q[back]).max() < 1e-6
    # directions outside the 200° (up to straight behind), the centre itself, NaN input
    ang = np.radians(np.linspace(103, 180, 40))
    phi = np.linspace(0, 2 * np.pi, 40)
    outside = np.column_stack([np.sin(ang) * np.cos(phi), np.sin(ang) * np.sin(phi), np.cos(ang)])
    bad = np.vstack([outside * 7.0, [[0.0, 0.0, 0.0], [np.nan, 1.0, 1.0]]])
    assert np.isnan(model.project(bad)).all()
    # NaN and infinite rows among imaged points leave the others' pixels where they are
    odd = [[np.nan, 0, 1], [0, np.inf, 1], [1, 1, -np.inf]]
    mixed = np.insert(X[:50], [3, 20, 20], odd, axis=0)
    px = model.project(mixed)
    assert np.isnan(px[[3, 21, 22]]).all()
    assert np.abs(np.delete(px, [3, 21, 22], axis=0) - q[:50]).max() < 1e-6


@pytest.mark.parametrize("kind", ["fisheye", "hyperbolic"])
def test_central_projection_agrees_with_the_old_search(kind):
    """Random points seen and not seen (inside and far outside the field of view)."""
    model = fit(make_camera(kind, seed=2))
    rng = np.random.default_rng(7)
    _, X_in = in_area_points(model, 600, seed=8)
    X = np.vstack([X_in, rng.normal(size=(300, 3)) * 10])
    new, old = model.project(X), old_search(model, X)
    fn, fo = np.isfinite(new[:, 0]), np.isfinite(old[:, 0])
    assert (fn == fo).mean() > 0.995
    assert np.abs(new[fn & fo] - old[fn & fo]).max() < 1e-6


@pytest.mark.parametrize("kind", ["fisheye", "hyperbolic"])
def test_inverse_table_nodes_are_exact_and_its_start_nearly_so(kind):
    """The table's nodes are the exact pixels of their directions; its Catmull–Rom start
    is within ~1e-4 px of the projection (so that one Gauss–Newton step usually ends it),
    and the points whose start is far still project to the right pixel."""
    model = fit(make_camera(kind, seed=2))
    q, X = in_area_points(model, 3000, seed=4)
    inv = model._inverse
    gu = inv.pix.shape[1]
    k = np.flatnonzero(np.isfinite(inv.pix[:, :, 0]).ravel())
    node_dirs = unstereographic(inv.q0 + inv.h * np.column_stack([k % gu, k // gu]), inv.R)
    _, d = model.unproject(inv.pix.reshape(-1, 2)[k])
    angle = np.nan_to_num(np.linalg.norm(d - node_dirs, axis=1), nan=np.inf)  # NaN: off the area
    assert np.median(angle) < 1e-10 and (angle < 1e-8).mean() > 0.99
    start, _ = inv.start((X - model.center) / np.linalg.norm(X - model.center, axis=1)[:, None])
    err = np.linalg.norm(start - q, axis=1)
    assert np.isfinite(err).all()
    assert np.median(err) < 3e-4 and np.percentile(err, 90) < 3e-3
    assert np.abs(model.project(X) - q).max() < 1e-6


@pytest.mark.parametrize("kind", CENTRAL)
def test_table_values_for_remap_tables_stay_within_their_tolerance(kind):
    """project(table_tol=1e-3) takes the table's value where its cells were measured that
    close: every pixel within 1e-3 px of the exact one, the same points imaged (in and
    far outside the field of view) as the refined projection."""
    model = fit(make_camera(kind, seed=2))
    q, X = in_area_points(model, 6000, seed=9)
    fast = model.project(X, table_tol=1e-3)
    assert np.isfinite(fast).all() and np.abs(fast - q).max() < 1e-3
    away = np.random.default_rng(3).normal(size=(2000, 3)) * 10
    assert (np.isfinite(model.project(away, table_tol=1e-3)[:, 0])
            == np.isfinite(model.project(away)[:, 0])).mean() > 0.995


def test_nan_outside_the_calibrated_area():
    """A model calibrated on the left 60 % of a pinhole's image: points the camera
    images in the right part project to NaN, the others to their pixels (up to the
    model's interpolation error)."""
    cam = make_camera("pinhole", seed=4)
    model = fit(cam, keep=lambda p: p[:, 0] < 0.6 * cam.image_size[0])
    rng = np.random.default_rng(9)
    q = rng.uniform([0, 0], np.array(cam.image_size) - 1.0, (2000, 2))
    o, d = cam.unproject(q)
    X = o + rng.uniform(1, 50, (len(q), 1)) * d
    px = model.project(X)
    inside = model.in_area(q)
    assert np.isnan(px[~inside & (q[:, 0] > 0.6 * cam.image_size[0] + 1)]).all()
    assert np.abs(px[inside] - q[inside]).max() < 0.01
    assert inside.mean() > 0.5


def test_noisy_rays_project_consistently():
    """A model fitted to noisy directions (1e-3 rad): its projection inverts its own
    unprojection exactly, and stays within the noise of the true camera."""
    cam = make_camera("fisheye", seed=6)
    model = fit(cam, noise=1e-3, seed=6)
    q, X = in_area_points(model, 2000, seed=10)
    assert np.abs(model.project(X) - q).max() < 1e-6
    truth = cam.project(X)
    assert np.nanmedian(np.linalg.norm(truth - q, axis=1)) < 1.0


@pytest.mark.parametrize("kind", ["spherical-axial", "hyperbolic-offaxis", "rig"])
def test_analytic_jacobian_search_agrees_with_finite_differences(kind):
    """Same pixels as the finite-difference search (or another image of the point)."""
    model = fit(make_camera(kind, seed=3))
    q, X = in_area_points(model, 800, seed=11)
    X = np.vstack([X, np.random.default_rng(12).normal(size=(100, 3)) * 10])
    new, old = model.project(X), old_search(model, X)
    fn, fo = np.isfinite(new[:, 0]), np.isfinite(old[:, 0])
    assert (fn == fo).mean() > 0.99
    both = fn & fo
    same = np.abs(new - old).max(axis=1) < 1e-6
    assert same[both].mean() > 0.97
    # a rig images some points twice: a different pixel must be an image of the point too
    other = both & ~same
    for px in (new[other], old[other]):
        o, d = model.unproject(px)
        w = X[other] - o
        assert (np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)
                < 1e-6 * np.linalg.norm(w, axis=1)).all()
    # points on calibrated rays are found (a rig's seams make the old search miss some too)
    assert fn[: len(q)].mean() > min(0.99, fo[: len(q)].mean() - 0.01)


@pytest.mark.parametrize("kind, share", [("spherical-axial", 0.05), ("hyperbolic-offaxis", 0.5)])
def test_points_no_ray_passes_near_are_rejected_at_once(kind, share):
    """Early rejection: many random points the model does not image get no start (no
    search; the bound is local: the denser the rays, the more), and no point on a
    calibrated ray is rejected."""
    model = fit(make_camera(kind), 80, 60)
    _, X_in = in_area_points(model, 500, seed=14)
    assert np.isfinite(model._nearest_pixels(X_in)).all()
    X = np.random.default_rng(15).normal(size=(2000, 3)) * 10
    unseen = np.isnan(model.project(X)[:, 0])
    rejected = np.isnan(model._nearest_pixels(X)[:, 0, 0])
    assert unseen.sum() > 200
    assert rejected[unseen].mean() > share and not (rejected & ~unseen).any()


@pytest.mark.parametrize("kind", ["fisheye", "hyperbolic-offaxis"])
def test_clough_tocher_patches_equal_scipy_with_exact_gradients(kind):
    model = fit(make_camera(kind))
    ct = CTPatches(model._tri, model._values, model._interp.grad)
    rng = np.random.default_rng(13)
    q = rng.uniform([0, 0], np.array(model.image_size) - 1.0, (3000, 2))
    s = model._tri.find_simplex(q)
    q, s = q[s >= 0], s[s >= 0]
    assert (ct.locate(q, np.zeros(len(q), int)) == s).all()
    f, df = ct.evaluate(q, s)
    ref = model._interp(q)
    assert np.abs(f - ref).max() < 1e-12 * max(1.0, np.abs(ref).max())
    e = 1e-5
    for k in range(2):
        step = np.eye(2)[k] * e
        fd = (ct.evaluate(q + step, s)[0] - ct.evaluate(q - step, s)[0]) / (2 * e)
        assert np.abs(fd - df[:, :, k]).max() < 1e-7 * np.abs(df).max() + 1e-9


def test_directions_that_cannot_be_charted_are_a_model_error():
    # rays all in one plane (a folded, degenerate fit): the chart of the inverse table is a
    # line, which Qhull cannot triangulate; projecting must say so, not raise QhullError
    uu, vv = np.meshgrid(np.linspace(0, 639, 12), np.linspace(0, 479, 9))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    a = 0.002 * (px[:, 0] - 320) + 0.0001 * (px[:, 1] - 240)
    d = np.column_stack([np.sin(a), np.zeros_like(a), np.cos(a)])
    model = GenericModel(px, np.zeros_like(d), d, (640, 480), kind="central", center=np.zeros(3))
    with pytest.raises(ModelError, match="cannot be charted"):
        model.project(np.array([[0.0, 0.0, 1.0]]))
