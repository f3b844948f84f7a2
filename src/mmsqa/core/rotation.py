"""The one rotation convention of mmsqa, stated once and tested in ``tests/test_rotation.py``.

Conventions
-----------
* All rotation matrices are *active* and map vectors of the frame named second into the frame named
  first: ``R_a_b @ v_b = v_a``.
* ``rot_x``, ``rot_y``, ``rot_z`` are right-handed rotations about the x, y, z axis of a frame
  (counter-clockwise when looking from the tip of the axis towards the origin).
* ``euler_zyx((a, b, c)) = rot_z(c) @ rot_y(b) @ rot_x(a)``. This one product is used for
  - vehicle attitude: ``R_ned_body = euler_zyx((roll, pitch, heading))``, with the body frame
    x forward, y right, z down and the navigation frame north-east-down at the vehicle: heading is
    clockwise from true north seen from above, pitch is positive nose up, roll positive right side
    down (the Applanix / aerospace convention);
  - the boresight ``B = R_body_scanner = euler_zyx((omega, phi, kappa))``;
  - small correction rotations (boresight and trajectory attitude corrections), whose three angles
    are rotations about the x, y, z axes of the frame they are applied in.
* Angles are in radians everywhere inside the library; files and the config say where degrees are used.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "euler_zyx",
    "euler_zyx_derivatives",
    "euler_zyx_from_matrix",
    "skew",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "ecef_from_ned",
    "ecef_from_enu",
]


def _elementary(angle: ArrayLike, axis: int) -> NDArray[np.float64]:
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def rot_x(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about x by ``angle`` [rad]; shape ``angle.shape + (3, 3)``."""
    return _elementary(angle, 0)


def rot_y(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about y by ``angle`` [rad]; shape ``angle.shape + (3, 3)``."""
    return _elementary(angle, 1)


def rot_z(angle: ArrayLike) -> NDArray[np.float64]:
    """Rotation about z by ``angle`` [rad]; shape ``angle.shape + (3, 3)``."""
    return _elementary(angle, 2)


def euler_zyx(angles: ArrayLike) -> NDArray[np.float64]:
    """``rot_z(angles[..., 2]) @ rot_y(angles[..., 1]) @ rot_x(angles[..., 0])``.

    ``angles``: (..., 3) [rad], rotations about x, y, z. Returns (..., 3, 3).
    """
    a = np.asarray(angles, dtype=np.float64)
    return rot_z(a[..., 2]) @ rot_y(a[..., 1]) @ rot_x(a[..., 0])


_GENERATORS = np.array(
    [
        [[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
    ]
)


def euler_zyx_derivatives(angles: ArrayLike) -> NDArray[np.float64]:
    """Partial derivatives of :func:`euler_zyx` with respect to each of the three angles.

    Returns (..., 3, 3, 3): ``out[..., k, :, :] = d euler_zyx(angles) / d angles[..., k]``.
    Uses ``d rot_x(a)/da = rot_x(a) @ G_x`` with the generator ``G_x = skew(e_x)``.
    """
    a = np.asarray(angles, dtype=np.float64)
    rx, ry, rz = rot_x(a[..., 0]), rot_y(a[..., 1]), rot_z(a[..., 2])
    d0 = rz @ ry @ rx @ _GENERATORS[0]
    d1 = rz @ ry @ _GENERATORS[1] @ rx
    d2 = rz @ _GENERATORS[2] @ ry @ rx
    return np.stack([d0, d1, d2], axis=-3)


def euler_zyx_from_matrix(matrix: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`euler_zyx`: (..., 3, 3) -> (..., 3) angles, the middle one in [-pi/2, pi/2]."""
    m = np.asarray(matrix, dtype=np.float64)
    a = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    b = np.arcsin(np.clip(-m[..., 2, 0], -1.0, 1.0))
    c = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrix: ``skew(v) @ w == cross(v, w)``; (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def rotvec_to_matrix(rotvec: ArrayLike) -> NDArray[np.float64]:
    """Rodrigues' formula: rotation vector (..., 3) [rad] -> rotation matrix (..., 3, 3).

    Series expansions keep it exact to float64 for tiny angles (trajectory interpolation works
    with rotations of a few milliradians between samples).
    """
    v = np.asarray(rotvec, dtype=np.float64)
    theta2 = np.einsum("...i,...i->...", v, v)
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - np.cos(safe)) / safe**2)
    k = skew(v)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def matrix_to_rotvec(matrix: ArrayLike) -> NDArray[np.float64]:
    """Logarithm of a rotation matrix: (..., 3, 3) -> rotation vector (..., 3) [rad]."""
    from scipy.spatial.transform import Rotation

    m = np.asarray(matrix, dtype=np.float64)
    flat = m.reshape(-1, 3, 3)
    return Rotation.from_matrix(flat).as_rotvec().reshape(m.shape[:-2] + (3,))


def ecef_from_ned(lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
    """``R_ecef_ned`` at geodetic latitude/longitude [rad]: columns are north, east, down in ECEF."""
    lat = np.asarray(lat, dtype=np.float64)
    lon = np.asarray(lon, dtype=np.float64)
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    out = np.empty(lat.shape + (3, 3))
    out[..., :, 0] = np.stack([-sp * cl, -sp * sl, cp], axis=-1)
    out[..., :, 1] = np.stack([-sl, cl, np.zeros_like(sl)], axis=-1)
    out[..., :, 2] = np.stack([-cp * cl, -cp * sl, -sp], axis=-1)
    return out


def ecef_from_enu(lat: ArrayLike, lon: ArrayLike) -> NDArray[np.float64]:
    """``R_ecef_enu`` at geodetic latitude/longitude [rad]: columns are east, north, up in ECEF."""
    ned = ecef_from_ned(lat, lon)
    return np.stack([ned[..., :, 1], ned[..., :, 0], -ned[..., :, 2]], axis=-1)
