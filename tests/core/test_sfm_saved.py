"""core.sfm.saved: a reconstruction through a session's JSON + array sidecar and back."""
import numpy as np
import pytest

from core.io.session import Session, load_session, save_session
from core.sfm.errors import SfmError
from core.sfm.reconstruct import Tracks, reconstruct
from core.sfm.saved import reconstruction_dict, reconstruction_from_dict
from core.sim.sfm_scenes import sfm_scene


@pytest.fixture(scope="module")
def rec_tracks():
    sc = sfm_scene(("stereo", "fisheye"), n_points=40, noise_px=0.3, seed=1)
    v, p = np.nonzero(sc.seen)
    tracks = Tracks(v, p, sc.pixels[v, p])
    return reconstruct(sc.models, tracks, ba="both", refine_rays=False), tracks


def test_round_trip_through_a_session(rec_tracks, tmp_path):
    rec, tracks = rec_tracks
    save_session(tmp_path / "s.raycal", Session(settings={"sfm": reconstruction_dict(rec, tracks)}))
    back, tr = reconstruction_from_dict(load_session(tmp_path / "s.raycal").settings["sfm"])
    for k in ("R", "t", "points", "point_ids", "n_obs", "registered", "linear_points", "used",
              "adjusted"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k))
    np.testing.assert_array_equal(tr.pixel, tracks.pixel)
    assert back.report() == rec.report() and back.warnings == rec.warnings
    for name, b in rec.bundles.items():
        c = back.bundles[name]
        np.testing.assert_array_equal(c.history, b.history)
        np.testing.assert_array_equal(c.residuals, b.residuals)
        assert (c.iterations, c.method, c.success) == (b.iterations, b.method, b.success)
    np.testing.assert_array_equal(back.motion.inliers, rec.motion.inliers)


def test_newer_and_malformed_trees_are_refused_with_the_reason(rec_tracks):
    d = reconstruction_dict(*rec_tracks)
    with pytest.raises(SfmError, match="newer Raycal"):
        reconstruction_from_dict({**d, "version": 2})
    with pytest.raises(SfmError, match=r"points must be a \d+×3 array"):
        reconstruction_from_dict({**d, "points": d["points"][:5]})
    with pytest.raises(SfmError, match="nullity"):
        reconstruction_from_dict({**d, "motion": {**d["motion"], "nullity": True}})
    with pytest.raises(SfmError, match="do not match its tracks"):
        reconstruction_from_dict({**d, "point_ids": d["point_ids"] + 1})
    bad = {**d["bundles"]["ray-point"], "history": np.zeros(1)}
    with pytest.raises(SfmError, match="ray-point bundle adjustment: history"):
        reconstruction_from_dict({**d, "bundles": {**d["bundles"], "ray-point": bad}})
    with pytest.raises(SfmError, match="no version"):
        reconstruction_from_dict([1, 2])
