"""Tests of nav.rotations: the spec's Euler convention and round trips."""

import numpy as np
import pytest

from nav import rotations as rot


def _rand_euler(n, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1.4, 1.4, n), rng.uniform(-3.0, 3.0, n), rng.uniform(0, 2 * np.pi, n))


def test_spec_heading_90_points_east():
    m = rot.euler_to_mat_nb(0.0, 0.0, np.radians(90.0))
    np.testing.assert_allclose(m @ [0, 1, 0], [1, 0, 0], atol=1e-15)  # forward -> East
    np.testing.assert_allclose(m @ [1, 0, 0], [0, -1, 0], atol=1e-15)  # right -> South
    m = rot.euler_to_mat_nb(0.0, 0.0, np.radians(30.0))  # clockwise from north
    y = m @ [0, 1, 0]
    assert y[0] > 0 and y[1] > 0 and np.degrees(np.arctan2(y[0], y[1])) == pytest.approx(30)


def test_pitch_and_roll_signs():
    m = rot.euler_to_mat_nb(np.radians(10.0), 0.0, np.radians(200.0))
    assert (m @ [0, 1, 0])[2] == pytest.approx(np.sin(np.radians(10)))  # nose up: y goes up
    m = rot.euler_to_mat_nb(0.0, np.radians(5.0), np.radians(200.0))
    assert (m @ [1, 0, 0])[2] == pytest.approx(-np.sin(np.radians(5)))  # right side down
    # gravity seen by a level accelerometer: specific force +g along body z
    m = rot.euler_to_mat_nb(0.0, 0.0, 1.0)
    np.testing.assert_allclose(m.T @ [0, 0, 9.8], [0, 0, 9.8], atol=1e-14)


def test_sequence_matches_elementary_rotations():
    def rx(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])

    def rz(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    th, ph, ps = 0.3, -0.7, 2.5
    np.testing.assert_allclose(rot.euler_to_mat_nb(th, ph, ps), rz(-ps) @ rx(th) @ ry(ph),
                               atol=1e-15)


def test_euler_round_trip():
    th, ph, ps = _rand_euler(500)
    m = rot.euler_to_mat_nb(th, ph, ps)
    assert m.shape == (500, 3, 3)
    np.testing.assert_allclose(m @ np.swapaxes(m, -1, -2), np.broadcast_to(np.eye(3), m.shape),
                               atol=1e-14)
    e = rot.mat_nb_to_euler(m)
    np.testing.assert_allclose(e[:, 0], th, atol=1e-12)
    np.testing.assert_allclose(e[:, 1], ph, atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (e[:, 2] - ps))), 0, atol=1e-12)
    assert np.all((e[:, 2] >= 0) & (e[:, 2] < 2 * np.pi))
    q = rot.euler_to_quat_nb(th, ph, ps)
    np.testing.assert_allclose(rot.quat_nb_to_euler(q)[:, :2], e[:, :2], atol=1e-12)


def test_quat_mat_rotvec_round_trips():
    th, ph, ps = _rand_euler(300, seed=3)
    m = rot.euler_to_mat_nb(th, ph, ps)
    q = rot.mat_to_quat(m)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1, atol=1e-14)
    np.testing.assert_allclose(rot.quat_to_mat(q), m, atol=1e-13)
    v = rot.mat_to_rotvec(m)
    np.testing.assert_allclose(rot.rotvec_to_mat(v), m, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_mat(rot.quat_from_rotvec(v)), m, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_rotvec(rot.quat_from_rotvec(v)), v, atol=1e-12)
    # small angles through the series branches
    small = np.array([[1e-7, -2e-7, 3e-8], [1e-5, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(rot.mat_to_rotvec(rot.rotvec_to_mat(small)), small, atol=1e-15)
    np.testing.assert_allclose(rot.quat_to_rotvec(rot.quat_from_rotvec(small)), small,
                               atol=1e-16)
    # rotation about z by a (active): x -> [cos a, sin a, 0]
    np.testing.assert_allclose(rot.rotvec_to_mat([0, 0, 0.4]) @ [1, 0, 0],
                               [np.cos(0.4), np.sin(0.4), 0], atol=1e-15)


def test_quat_mul_composes_like_matrices():
    th, ph, ps = _rand_euler(50, seed=5)
    p = rot.euler_to_quat_nb(th, ph, ps)
    q = rot.euler_to_quat_nb(ps * 0.1, th, ph)
    np.testing.assert_allclose(rot.quat_to_mat(rot.quat_mul(p, q)),
                               rot.quat_to_mat(p) @ rot.quat_to_mat(q), atol=1e-13)
    np.testing.assert_allclose(rot.quat_mul(p, rot.quat_conj(p)),
                               np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-14)
    v = np.random.default_rng(2).normal(size=(50, 3))
    np.testing.assert_allclose(rot.quat_rotate(p, v), np.einsum("nij,nj->ni",
                                                                rot.quat_to_mat(p), v))


def test_skew_and_orthonormalize():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-0.5, 0.2, 4.0])
    np.testing.assert_allclose(rot.skew(a) @ b, np.cross(a, b))
    assert rot.skew(np.ones((4, 3))).shape == (4, 3, 3)
    m = rot.euler_to_mat_nb(0.1, 0.2, 0.3) + 1e-6
    o = rot.orthonormalize(m)
    np.testing.assert_allclose(o @ o.T, np.eye(3), atol=1e-14)
