"""Eigen-decompositions of many symmetric 3 x 3 matrices (the swath separation's cell planes).

numpy's batched ``eigh`` calls LAPACK once per matrix, 1.4 us each, for a quarter of a million
cells per file, twice in the planes stage's read and twice in apply. Cyclic Jacobi rotations do
a 3 x 3 matrix in a third of that, and are as accurate (the rotations are skipped only where an
off-diagonal element is below the rounding of the diagonal elements it couples, which keeps the
small eigenvalue of a thin cell to its relative precision). Not numpy's bits: the eigenvalues
agree to about 1e-16 of the largest, the eigenvectors to 1e-15 (where the eigenvalues are
apart) and may point the other way (a cell's normal is oriented after, by its components).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["symmetric_eigh"]

#: a rotation is skipped where the off-diagonal element is below this share of the geometric
#: mean of the diagonal elements it couples (their rounding: relative accuracy, Demmel-Veselic)
_TINY = 2.2e-16
_SWEEPS = 32  #: more than ever needed (a 3 x 3 matrix converges in 4 to 6)


@kernel
def _rotation(app: float, aqq: float, apq: float) -> tuple[float, float, float]:
    """tan, cos and sin of the Jacobi rotation that takes ``apq`` to zero; (0, 1, 0) where
    ``apq`` is below the rounding of the diagonal elements it couples."""
    if apq == 0.0 or abs(apq) <= _TINY * np.sqrt(abs(app * aqq)):
        return 0.0, 1.0, 0.0
    theta = (aqq - app) / (2.0 * apq)
    if abs(theta) > 1e150:  # theta^2 would overflow: t ~ 1 / (2 theta)
        t = 0.5 / theta
    else:
        t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
        if theta < 0.0:
            t = -t
    c = 1.0 / np.sqrt(t * t + 1.0)
    return t, c, t * c


@kernel
def _turn(e: Any, p: int, q: int, c: float, s: float) -> None:
    """The columns ``p`` and ``q`` of ``e`` turned by the rotation: ``E' = E J``."""
    for r in range(3):
        ep, eq = e[r, p], e[r, q]
        e[r, p], e[r, q] = c * ep - s * eq, s * ep + c * eq


@kernel
def symmetric_eigh(cov: Any) -> tuple[Any, Any]:
    """Eigenvalues ``w`` (M, 3) ascending and eigenvectors ``v`` (M, 3, 3) (column ``k`` the
    ``k``-th) of the symmetric matrices ``cov`` (M, 3, 3), as ``numpy.linalg.eigh`` returns
    them; only the upper triangle is read."""
    m = cov.shape[0]
    w = np.empty((m, 3))
    v = np.empty((m, 3, 3))
    e = np.empty((3, 3))
    d = np.empty(3)
    for k in range(m):
        a00, a01, a02 = cov[k, 0, 0], cov[k, 0, 1], cov[k, 0, 2]
        a11, a12, a22 = cov[k, 1, 1], cov[k, 1, 2], cov[k, 2, 2]
        for i in range(3):
            for j in range(3):
                e[i, j] = 1.0 if i == j else 0.0
        for _ in range(_SWEEPS):
            # (p, q) = (0, 1), (0, 2), (1, 2): A' = J^T A J takes a_pq to zero, the third
            # index r's elements turn with it, the vectors E' = E J
            t, c, s = _rotation(a00, a11, a01)
            if s != 0.0:
                a00, a11 = a00 - t * a01, a11 + t * a01
                a01, a02, a12 = 0.0, c * a02 - s * a12, s * a02 + c * a12
                _turn(e, 0, 1, c, s)
            t2, c, s2 = _rotation(a00, a22, a02)
            if s2 != 0.0:
                a00, a22 = a00 - t2 * a02, a22 + t2 * a02
                a02, a01, a12 = 0.0, c * a01 - s2 * a12, s2 * a01 + c * a12
                _turn(e, 0, 2, c, s2)
            t3, c, s3 = _rotation(a11, a22, a12)
            if s3 != 0.0:
                a11, a22 = a11 - t3 * a12, a22 + t3 * a12
                a12, a01, a02 = 0.0, c * a01 - s3 * a02, s3 * a01 + c * a02
                _turn(e, 1, 2, c, s3)
            if s == 0.0 and s2 == 0.0 and s3 == 0.0:
                break
        d[0], d[1], d[2] = a00, a11, a22
        # ascending, the vectors with their values
        i0, i1, i2 = 0, 1, 2
        if d[i0] > d[i1]:
            i0, i1 = i1, i0
        if d[i1] > d[i2]:
            i1, i2 = i2, i1
        if d[i0] > d[i1]:
            i0, i1 = i1, i0
        for col, src in ((0, i0), (1, i1), (2, i2)):
            w[k, col] = d[src]
            for r in range(3):
                v[k, r, col] = e[r, src]
    return w, v
