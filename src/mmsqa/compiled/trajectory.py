"""The trajectory's interpolation point by point (:class:`mmsqa.trajectory.LocalTrajectory`):
where each time falls between the records, the body-frame vectors of points, the poses near a
time. The formulas and their order are those of the numpy code they replaced (the docstrings
of ``LocalTrajectory.to_body`` and ``pose_near``); the arrays are the trajectory's cached ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["locate", "body_vectors", "near_poses", "rotate_near"]


@kernel
def locate(time: Any, t: float) -> tuple[int, float]:
    """The interval i (records i, i + 1; clipped to the first and last) and the fraction in it
    of the time ``t``: ``searchsorted(time, t, "right") - 1``."""
    i = int(np.searchsorted(time, t, side="right")) - 1
    if i < 0:
        i = 0
    if i > time.size - 2:
        i = time.size - 2
    t0 = time[i]
    return i, (t - t0) / (time[i + 1] - t0)


@kernel
def body_vectors(time: Any, position: Any, dpos: Any, rows: Any, increments: Any, angles: Any,
                 t: Any, x: Any, lever: Any, mount: Any, out: Any) -> None:  # fmt: skip
    """``mount^T (R(t)^T (x - p(t)) - lever)`` of every point into ``out`` (N, 3): the
    body-frame vector (``lever`` 0, ``mount`` I) or the scanner-frame vector of equation (1)
    inverted. ``R(t) = R_i exp(f K_i)`` is applied by Rodrigues' formula to ``R_i^T (x - p)``
    (``rows``: the records' rotations as (M, 9), ``increments`` and ``angles`` their rotation
    vectors to the next record)."""
    for k in range(t.size):
        i, f = locate(time, t[k])
        d0 = x[k, 0] - position[i, 0] - f * dpos[i, 0]
        d1 = x[k, 1] - position[i, 1] - f * dpos[i, 1]
        d2 = x[k, 2] - position[i, 2] - f * dpos[i, 2]
        u0 = rows[i, 0] * d0 + rows[i, 3] * d1 + rows[i, 6] * d2
        u1 = rows[i, 1] * d0 + rows[i, 4] * d1 + rows[i, 7] * d2
        u2 = rows[i, 2] * d0 + rows[i, 5] * d1 + rows[i, 8] * d2
        w0, w1, w2 = increments[i, 0], increments[i, 1], increments[i, 2]
        theta = angles[i]
        phi = f * theta
        if theta < 1e-6:
            a, b = f, 0.5 * f * f
        else:
            a, b = np.sin(phi) / theta, (1.0 - np.cos(phi)) / (theta * theta)
        c0, c1, c2 = w1 * u2 - w2 * u1, w2 * u0 - w0 * u2, w0 * u1 - w1 * u0
        e0, e1, e2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
        v0 = u0 - a * c0 + b * e0 - lever[0]
        v1 = u1 - a * c1 + b * e1 - lever[1]
        v2 = u2 - a * c2 + b * e2 - lever[2]
        for j in range(3):
            out[k, j] = v0 * mount[0, j] + v1 * mount[1, j] + v2 * mount[2, j]


@kernel
def near_poses(time: Any, position: Any, dpos: Any, rows: Any, t: Any, p_out: Any, r_out: Any
               ) -> None:  # fmt: skip
    """Positions (linear) and rotation matrices interpolated element by element
    (``r0 + f (r1 - r0)``, as (N, 9)) at the times ``t``."""
    for k in range(t.size):
        i, f = locate(time, t[k])
        for j in range(3):
            p_out[k, j] = position[i, j] + f * dpos[i, j]
        for e in range(9):
            r0 = rows[i, e]
            r_out[k, e] = r0 + f * (rows[i + 1, e] - r0)


@kernel
def rotate_near(time: Any, rows: Any, t: Any, v: Any, out: Any) -> None:
    """``R v`` of every vector ``v`` (N, 3) with ``R`` the rotation of :func:`near_poses` at its
    time, never stored. Summed as numpy's ``einsum("nij,nj->ni")`` sums three terms,
    ``(r0 v0 + r2 v2) + r1 v1``: the same bits as the matrices of ``near_poses`` through einsum
    (any order is within a unit in the last place)."""
    for k in range(t.size):
        i, f = locate(time, t[k])
        for a in range(3):
            r0 = rows[i, 3 * a] + f * (rows[i + 1, 3 * a] - rows[i, 3 * a])
            r1 = rows[i, 3 * a + 1] + f * (rows[i + 1, 3 * a + 1] - rows[i, 3 * a + 1])
            r2 = rows[i, 3 * a + 2] + f * (rows[i + 1, 3 * a + 2] - rows[i, 3 * a + 2])
            out[k, a] = (r0 * v[k, 0] + r2 * v[k, 2]) + r1 * v[k, 1]
