"""Planes fitted to points: the one fit and in-plane basis that extraction, matching, control
location and the adjustment share.

Frames and units: points in the local ENU frame [m]; a normal is a unit vector with a sign
convention (upward, or east for a vertical plane) so that equal planes have equal normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..compiled.regions import plane_fit

__all__ = ["PlaneFit", "fit_plane", "plane_basis"]


@dataclass(frozen=True)
class PlaneFit:
    centroid: NDArray[np.float64]  #: (3,) [m], local frame
    normal: NDArray[np.float64]  #: (3,) unit
    eigenvalues: NDArray[np.float64]  #: (3,) ascending [m^2]

    @property
    def thickness(self) -> float:
        """RMS distance of the points from the plane [m]."""
        return float(np.sqrt(max(self.eigenvalues[0], 0.0)))

    @property
    def offset(self) -> float:
        """d in n . x + d = 0."""
        return float(-self.normal @ self.centroid)


def fit_plane(n: float, s: NDArray, ss: NDArray) -> PlaneFit:
    """Plane from the count, sum (3,) and sum of outer products (3, 3) of points: the centroid
    ``s / n``, the covariance ``ss / n - c c^T`` and its eigenvector of the smallest eigenvalue,
    with a sign convention so that equal planes have equal normals (upward, else east).
    Compiled (:func:`mmsqa.compiled.regions.plane_fit`: numba's ``eigh`` is LAPACK's, as
    numpy's is; the same numbers, in a quarter of the time a call)."""

    c, normal, w = plane_fit(float(n), np.asarray(s, np.float64), np.asarray(ss, np.float64))
    return PlaneFit(c, normal, w)


def _cross(a: NDArray, b: NDArray) -> NDArray:
    """a x b of two 3-vectors (np.cross costs microseconds of argument handling per call)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def plane_basis(normal: NDArray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Two orthonormal vectors (u, v) spanning the plane of the unit ``normal``, with
    (u, v, normal) right-handed: u is horizontal unless the plane is nearly horizontal."""
    normal = np.asarray(normal, dtype=np.float64)
    u = _cross(
        normal, np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    )
    u /= np.sqrt(u @ u)
    return u, _cross(normal, u)
