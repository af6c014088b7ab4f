"""Adapters from core.models camera models to core.epipolar descriptions agree with the
models' own project / unproject, and lifted F's built through them hold."""
import numpy as np
import pytest

from core import epipolar as ep
from core.models import DivisionModel, ParaCatadioptricModel, PinholeModel, UnifiedModel

rng = np.random.default_rng(2)

MODELS = [
    ParaCatadioptricModel(r=230.0, x0=512.0, y0=384.0, image_size=(1024, 768)),
    DivisionModel(cx=640.0, cy=426.0, f=500.0, xi_d=-4e-7, image_size=(1280, 853)),
    UnifiedModel(xi=0.6, fx=350.0, fy=360.0, cx=510.0, cy=380.0, image_size=(1024, 768)),
    UnifiedModel(xi=1.0, fx=230.0, fy=240.0, cx=512.0, cy=384.0, image_size=(1024, 768)),
    PinholeModel(fx=800.0, fy=790.0, cx=320.0, cy=240.0, image_size=(640, 480)),
]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.name}")
def test_adapter_agrees_with_model_project_and_unproject(model):
    cam = ep.camera_from_model(model)
    X = 0.6 * rng.normal(size=(200, 3)) + [0, 0, 2.0]
    a, b = model.project(X), cam.project(X)
    ok = model.in_image(a) & np.isfinite(b).all(1)
    assert ok.sum() > 50
    assert np.allclose(a[ok], b[ok], atol=1e-8)
    _, d_model = model.unproject(a[ok])
    _, d_cam = cam.rays(a[ok])
    assert np.allclose(d_model, d_cam, atol=1e-9)


def test_adapter_pose_and_fundamental_matrix():
    para = ep.camera_from_model(MODELS[0], np.eye(3), np.zeros(3))
    R = ep.synthetic.look_at(np.array([1.6, -0.4, 0.9]), np.array([0.0, 0.0, 3.0]))
    persp = ep.camera_from_model(MODELS[4], R, [1.6, -0.4, 0.9])
    assert ep.camera_kind(para) == "para" and ep.camera_kind(persp) == "persp"
    X = rng.uniform([-1, -1, 2.5], [1, 1, 4], (50, 3))
    # model frames: X_cam = R (X - c)
    p1 = MODELS[4].project((X - persp.center) @ persp.R.T)
    p2 = MODELS[0].project(X)
    F = ep.fundamental_from_cameras(persp, para)
    assert np.max(ep.epipolar_residuals(F, p1, p2)[2]) < 1e-8
    # the para model's lift_matrix is the back-projection used here
    assert np.allclose(MODELS[0].lift_matrix(), para.back_matrix("sturm4"))


def test_brown_distortion_refused():
    with pytest.raises(ep.EpipolarError, match="Brown"):
        ep.camera_from_model(PinholeModel(fx=800.0, fy=800.0, cx=320.0, cy=240.0, k1=0.1,
                                          image_size=(640, 480)))
