"""``raycal selfcal IMAGES... --motion planar-radial``: rendered views of a textured plane
seen by a simulated fisheye (dense DIS matches, not the simulator's matches) are
self-calibrated to the true distortion centre and profile; bad input is one line."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from app.cli import main
from core.models import model_from_dict
from core.sim.plane_views import plane_views, radial_camera, render_plane, true_cones

SIZE = (640, 480)
OFFSET = (3.0, -2.0)


@pytest.fixture(scope="module")
def views_on_disk(tmp_path_factory):
    cam, fr = radial_camera("fisheye", SIZE, OFFSET)
    views = plane_views(cam, fr, 2, seed=2, tilt_deg=20.0)
    d = tmp_path_factory.mktemp("plane")
    paths = []
    for j in range(2):
        paths.append(str(d / f"view{j}.png"))
        cv2.imwrite(paths[-1], render_plane(views, j))
    return paths, cam, fr


def angle_errors_deg(r_est, r_true):
    s = (r_est @ r_true) / (r_est @ r_est)
    return np.degrees(np.arctan(s * r_est) - np.arctan(r_true))


def test_rendered_plane_views_are_self_calibrated(views_on_disk, tmp_path, capsys):
    paths, cam, fr = views_on_disk
    rep, out = tmp_path / "r.json", tmp_path / "model.json"
    c = fr.centre
    rc = main(["selfcal", *paths, "--motion", "planar-radial", "--centre", f"{c[0]},{c[1]}",
               "--report", str(rep), "-o", str(out)])
    assert rc == 0
    assert "distortion centre" in capsys.readouterr().out
    r = json.loads(rep.read_text())
    assert r["centre_given"] and np.allclose(r["centre"], c)
    assert r["refined"]                         # the default output is the joint refinement
    radii, est = np.array(r["radii_px"]), np.array(r["r"])
    assert len(radii) > 20 and radii.max() > 150
    inner = radii < 0.8 * radii.max()           # the outer rim: few matches near the plane's edge
    r_true, _ = true_cones(cam, fr, radii[inner])
    err = angle_errors_deg(est[inner], r_true)
    assert np.sqrt(np.mean(err ** 2)) < 1.0, err
    assert r["singular_values"][1] / r["singular_values"][0] < 0.15   # 0.08 here; 0.2 at a centre 10 px off
    # the written model's rays: the same cone angles as the true camera (up to the scale)
    model = model_from_dict(json.loads(out.read_text()))
    rad = np.linspace(20.0, 0.8 * radii.max(), 6)
    th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    px = c + np.stack([np.outer(rad, np.cos(th)), np.outer(rad, np.sin(th))], -1).reshape(-1, 2)
    _, d = model.unproject(px)
    tan_model = np.tan(np.arccos(np.clip(d[:, 2], -1, 1)))
    r_true, _ = true_cones(cam, fr, np.repeat(rad, len(th)))
    assert np.abs(angle_errors_deg(tan_model, r_true)).max() < 1.0


@pytest.mark.parametrize("argv, reason", [
    (["one.png"], "at least two images"),
    (["missing0.png", "missing1.png"], "cannot read image"),
    (["{0}", "{1}", "--centre", "12;3"], "--centre must be U,V"),
    (["{0}", "{small}"], "differ in size"),
])
def test_bad_input_is_one_line(views_on_disk, tmp_path, capsys, argv, reason):
    paths, _, _ = views_on_disk
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((60, 80), np.uint8))
    if argv == ["one.png"]:
        argv = [paths[0]]
    argv = [a.format(*paths, small=small) for a in argv]
    rc = main(["selfcal", *argv, "-o", str(tmp_path / "m.json")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and reason in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "m.json").exists()


def test_centre_score_reaches_the_search(views_on_disk, tmp_path, capsys, monkeypatch):
    """``--centre-score transfer`` is the option the search runs with; a bad one is refused."""
    import core.selfcal
    from core.errors import RaycalError

    seen = {}

    def fake(pairs, size, opts, **kw):
        seen["score"] = opts.centre_score
        raise RaycalError("stopped here")

    monkeypatch.setattr(core.selfcal, "self_calibrate_radial", fake)
    paths, _, _ = views_on_disk
    out = tmp_path / "m.json"
    assert main(["selfcal", *paths, "--centre-score", "transfer", "-o", str(out)]) == 2
    assert seen["score"] == "transfer" and "stopped here" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["selfcal", *paths, "--centre-score", "median", "-o", str(out)])
    assert e.value.code == 2 and not out.exists()
