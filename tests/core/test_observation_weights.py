"""Per-corner uncertainty in the match set: ``sigma_px`` defaults, the weight rule of
``observation_weights``, and that sessions and edits keep it (old sessions load)."""
import json

import numpy as np
import pytest

from core.edits import AddPoint, DeletePoint, RestorePoint
from core.io.session import Session, load_session, save_session
from core.matches import (AUTO, EDITED, FLAG_UNSTABLE, REJECTED, WEIGHT_RANGE, ImageMatches,
                          MatchSet, observation_weights)


def image(sigma, flags=None, status=None):
    n = len(sigma)
    return ImageMatches.new("img0", np.arange(2 * n, dtype=float).reshape(n, 2), np.arange(n),
                            np.zeros((n, 3)), sigma_px=sigma,
                            point_flags=np.zeros(n) if flags is None else flags,
                            point_status=np.zeros(n) if status is None else status)


def test_defaults_are_unknown_sigma_and_unit_weights():
    im = ImageMatches.new("a", np.zeros((4, 2)), np.arange(4), np.zeros((4, 3)))
    assert im.sigma_px.shape == (4,) and np.isnan(im.sigma_px).all()
    direct = ImageMatches("b", np.zeros((3, 2)), np.arange(3), np.zeros((3, 3)),
                          np.zeros(3, np.int8))
    assert np.isnan(direct.sigma_px).all() and len(direct.copy().sigma_px) == 3
    np.testing.assert_array_equal(observation_weights(im), np.ones(4))
    with pytest.raises(ValueError, match="differ in length"):
        ImageMatches.new("c", np.zeros((2, 2)), np.arange(2), np.zeros((2, 3)), sigma_px=[1.0])


def test_weight_rule():
    sigma = np.array([0.1, 0.1, 0.2, 0.05, 0.01, 1.0, np.nan, 0.1, 0.1, 0.3])
    flags = np.zeros(10, np.uint8)
    flags[7] = FLAG_UNSTABLE
    status = np.full(10, AUTO)
    status[8] = REJECTED
    status[9] = EDITED
    w = observation_weights(image(sigma, flags, status))
    # median over AUTO, known, stable: sigma of 0..5 → median 0.1
    np.testing.assert_allclose(w[:6], [1.0, 1.0, 0.5, 2.0, WEIGHT_RANGE[1], WEIGHT_RANGE[0]])
    assert w[6] == 1.0                    # unknown sigma
    assert w[7] == 0.0 and w[8] == 0.0    # unstable, rejected
    assert w[9] == 1.0                    # the user's decision


def test_restored_unstable_point_counts_again():
    flags = np.array([0, FLAG_UNSTABLE, 0], np.uint8)
    ms = MatchSet(images={"img0": image(np.array([0.1, 0.2, 0.1]), flags)})
    assert observation_weights(ms["img0"])[1] == 0.0
    RestorePoint("img0", 1).apply(ms)
    assert observation_weights(ms["img0"])[1] == 1.0


def test_edits_keep_sigma_rows_aligned():
    ms = MatchSet(images={"img0": image(np.array([0.1, 0.2, 0.3]))})
    DeletePoint("img0", 1).apply(ms)
    np.testing.assert_allclose(ms["img0"].sigma_px, [0.1, 0.3])
    cmd = AddPoint("img0", (5.0, 6.0), 7, (0.0, 0.0, 0.0))
    cmd.apply(ms)
    assert len(ms["img0"].sigma_px) == 3 and np.isnan(ms["img0"].sigma_px[-1])
    cmd.revert(ms)
    assert len(ms["img0"].sigma_px) == 2


def test_session_keeps_sigma_and_old_sessions_load(tmp_path):
    ms = MatchSet(target="chessboard:3x1:1", image_size=(64, 48),
                  images={"img0": image(np.array([0.1, np.nan, 0.3]))})
    save_session(tmp_path / "s.raycal", Session(matches=ms))
    back = load_session(tmp_path / "s.raycal").matches
    assert back.same_as(ms)
    # a session written before sigma_px existed: no such array → unknown (NaN)
    f = tmp_path / "s.raycal" / "session.json"
    tree = json.loads(f.read_text())
    for e in tree["matches"]["images"]:
        e.get("extra", {}).pop("sigma_px", None)
    f.write_text(json.dumps(tree))
    old = load_session(tmp_path / "s.raycal").matches["img0"]
    assert old.sigma_px.shape == (3,) and np.isnan(old.sigma_px).all()
