"""The one rotation convention (mmsqa.core.rotation), pinned down by what each angle does."""

import numpy as np
import pytest

from mmsqa.core.rotation import (
    ecef_from_enu,
    ecef_from_ned,
    euler_zyx,
    euler_zyx_derivatives,
    euler_zyx_from_matrix,
    matrix_to_rotvec,
    rot_x,
    rot_z,
    rotvec_to_matrix,
    skew,
)

FWD, RIGHT, DOWN = np.eye(3)


def test_heading_is_clockwise_from_north():
    # body x (forward) at heading 90 deg points east in NED
    r = euler_zyx([0.0, 0.0, np.radians(90.0)])
    np.testing.assert_allclose(r @ FWD, [0.0, 1.0, 0.0], atol=1e-15)


def test_pitch_positive_is_nose_up():
    r = euler_zyx([0.0, np.radians(10.0), 0.0])
    assert (r @ FWD)[2] < 0  # forward axis gains an upward (negative down) component


def test_roll_positive_is_right_side_down():
    r = euler_zyx([np.radians(10.0), 0.0, 0.0])
    assert (r @ RIGHT)[2] > 0


def test_order_is_heading_after_pitch_after_roll():
    a = np.radians([3.0, -7.0, 120.0])
    expected = (
        rot_z(a[2])
        @ np.array([[np.cos(a[1]), 0, np.sin(a[1])], [0, 1, 0], [-np.sin(a[1]), 0, np.cos(a[1])]])
        @ rot_x(a[0])
    )
    np.testing.assert_allclose(euler_zyx(a), expected, atol=1e-15)


def test_matrix_to_angles_round_trip():
    rng = np.random.default_rng(0)
    a = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (100, 3))
    np.testing.assert_allclose(euler_zyx_from_matrix(euler_zyx(a)), a, atol=1e-12)


def test_derivatives_match_finite_differences():
    rng = np.random.default_rng(1)
    a = rng.normal(0, 0.5, (20, 3))
    d = euler_zyx_derivatives(a)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (euler_zyx(a + e) - euler_zyx(a - e)) / (2 * h)
        np.testing.assert_allclose(d[:, k], fd, atol=1e-9)


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 0.3, 2.5])
def test_rotvec_round_trip(scale):
    rng = np.random.default_rng(2)
    v = rng.normal(0, 1, (50, 3))
    v = scale * v / np.linalg.norm(v, axis=1)[:, None]
    m = rotvec_to_matrix(v)
    np.testing.assert_allclose(
        m @ np.swapaxes(m, 1, 2), np.broadcast_to(np.eye(3), m.shape), atol=1e-14
    )
    np.testing.assert_allclose(matrix_to_rotvec(m), v, atol=1e-12 * max(scale, 1))
    np.testing.assert_allclose(m @ v[:, :, None], v[:, :, None], atol=1e-15)  # axis is fixed


def test_skew_is_cross_product():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.7, -1.1])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def test_local_level_frames_at_known_places():
    # at lat 0, lon 0: north = +Z, east = +Y, down = -X (ECEF)
    np.testing.assert_allclose(
        ecef_from_ned(0.0, 0.0), [[0, 0, -1], [0, 1, 0], [1, 0, 0]], atol=1e-15
    )
    # at the north pole, lon 0: up = +Z
    np.testing.assert_allclose(ecef_from_enu(np.pi / 2, 0.0)[:, 2], [0, 0, 1], atol=1e-15)
    m = ecef_from_enu(0.8, 0.2)
    np.testing.assert_allclose(m.T @ m, np.eye(3), atol=1e-15)
    assert np.linalg.det(m) == pytest.approx(1.0)
