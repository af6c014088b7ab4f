"""core.geometry: the small helpers against their definitions (scipy's rotations, ×)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.geometry import (d_rot_x, d_rot_y, frame_of, mad_sigma, pose_vectors,
                           poses_from_vectors, rodrigues, rot_x, rot_y, rotation_about,
                           rotation_vector, skew, unit)


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(0)
    v, w = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", skew(v), w), np.cross(v, w), atol=1e-14)
    np.testing.assert_allclose(skew(v[0]) @ w[0], np.cross(v[0], w[0]), atol=1e-14)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.3, 2.5])
def test_rodrigues_and_rotation_about_match_scipy(angle):
    axis = unit(np.array([0.3, -1.0, 2.0]))
    want = Rotation.from_rotvec(angle * axis).as_matrix()
    np.testing.assert_allclose(rodrigues(angle * axis), want, atol=1e-14)
    np.testing.assert_allclose(rotation_about(5.0 * axis, angle), want, atol=1e-14)


def test_elementary_rotations_and_their_derivatives():
    a = np.array([0.2, -1.1])
    np.testing.assert_allclose(rot_x(a), Rotation.from_euler("x", a[:, None]).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(rot_y(a), Rotation.from_euler("y", a[:, None]).as_matrix(), atol=1e-14)
    h = 1e-6
    np.testing.assert_allclose(d_rot_x(a), (rot_x(a + h) - rot_x(a - h)) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(d_rot_y(a), (rot_y(a + h) - rot_y(a - h)) / (2 * h), atol=1e-9)


def test_frame_of_is_a_rotation_with_the_direction_last():
    d = unit(np.random.default_rng(1).normal(size=(20, 3)))
    U = frame_of(d)
    np.testing.assert_allclose(U[:, :, 2], d, atol=1e-14)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", U, U), np.broadcast_to(np.eye(3), U.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(U), 1.0, atol=1e-14)


def test_pose_vectors_round_trip():
    rng = np.random.default_rng(2)
    R = Rotation.random(4, random_state=3).as_matrix()
    t = rng.normal(size=(4, 3))
    R2, t2 = poses_from_vectors(pose_vectors(R, t).ravel())
    np.testing.assert_allclose(R2, R, atol=1e-12)
    np.testing.assert_allclose(t2, t, atol=0)


@pytest.mark.parametrize("angle", [0.0, 1e-10, 1e-4, 1.0, 3.0, np.pi - 1e-7, np.pi])
def test_rotation_vector_inverts_rodrigues_at_every_angle(angle):
    rng = np.random.default_rng(5)
    w = angle * unit(rng.normal(size=(50, 3)))
    got = rotation_vector(rodrigues(w))
    if angle < np.pi - 1e-3:
        np.testing.assert_allclose(got, w, atol=1e-12)
    else:                                   # ±w are the same rotation at π
        np.testing.assert_allclose(np.linalg.norm(got, axis=1), angle, atol=1e-9)
        np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", unit(got), unit(w))), 1, atol=1e-9)
    np.testing.assert_allclose(rodrigues(got), rodrigues(w), atol=1e-12)
    np.testing.assert_allclose(rotation_vector(rodrigues(w[0])), got[0], atol=1e-15)


def test_rotation_vector_of_a_perturbed_matrix_is_a_nearby_rotation():
    rng = np.random.default_rng(6)
    w = 1.3 * unit(rng.normal(size=(20, 3)))
    R = rodrigues(w) + 1e-6 * rng.normal(size=(20, 3, 3))
    np.testing.assert_allclose(rotation_vector(R), w, atol=1e-5)
    np.testing.assert_allclose(rotation_vector(R), Rotation.from_matrix(R).as_rotvec(), atol=1e-5)


def test_mad_sigma_of_gaussian_residuals():
    r = np.random.default_rng(4).normal(scale=0.7, size=200_000)
    assert mad_sigma(r) == pytest.approx(0.7, rel=0.01)
