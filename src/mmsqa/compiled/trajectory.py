"""The trajectory's interpolation point by point (:class:`mmsqa.core.local_trajectory.LocalTrajectory`):
where each time falls between the records, the body-frame vectors of points, the poses near a
time, and apply's correction shift made of them. The formulas and their order are those of the
numpy code they replaced (the docstrings of ``LocalTrajectory.to_body`` and ``pose_near``; the
shift's 3 x 3 products, which numpy leaves to BLAS, in the order of the axes: see
:func:`plain_shift`); the arrays are the trajectory's cached ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["locate", "locate_from", "body_vectors", "near_poses", "rotate_near", "plain_shift"]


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
def locate_from(time: Any, t: float, i: int) -> tuple[int, float]:
    """:func:`locate`, asking first whether ``t`` falls in the interval ``i`` or the next one
    (a chunk's points come in time order: the interval of the point before), before the binary
    search: the same interval and fraction."""
    last = time.size - 2
    for j in (i, i + 1):
        if 0 <= j <= last and (j == 0 or time[j] <= t) and (j == last or t < time[j + 1]):
            t0 = time[j]
            return j, (t - t0) / (time[j + 1] - t0)
    return locate(time, t)


@kernel
def _body(
    position: Any,
    dpos: Any,
    rows: Any,
    increments: Any,
    angles: Any,
    i: int,
    f: float,
    x: Any,
    k: int,
    lever: Any,
) -> tuple[float, float, float]:
    """``R(t)^T (x_k - p(t)) - lever`` at the fraction ``f`` of the records' interval ``i``
    (:func:`body_vectors`)."""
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
    return v0, v1, v2


@kernel
def body_vectors(
    time: Any,
    position: Any,
    dpos: Any,
    rows: Any,
    increments: Any,
    angles: Any,
    t: Any,
    x: Any,
    lever: Any,
    mount: Any,
    out: Any,
) -> None:
    """``mount^T (R(t)^T (x - p(t)) - lever)`` of every point into ``out`` (N, 3): the
    body-frame vector (``lever`` 0, ``mount`` I) or the scanner-frame vector of equation (1)
    inverted. ``R(t) = R_i exp(f K_i)`` is applied by Rodrigues' formula to ``R_i^T (x - p)``
    (``rows``: the records' rotations as (M, 9), ``increments`` and ``angles`` their rotation
    vectors to the next record)."""
    i = 0
    for k in range(t.size):
        i, f = locate_from(time, t[k], i)
        v0, v1, v2 = _body(position, dpos, rows, increments, angles, i, f, x, k, lever)
        for j in range(3):
            out[k, j] = v0 * mount[0, j] + v1 * mount[1, j] + v2 * mount[2, j]


@kernel
def near_poses(
    time: Any, position: Any, dpos: Any, rows: Any, t: Any, p_out: Any, r_out: Any
) -> None:
    """Positions (linear) and rotation matrices interpolated element by element
    (``r0 + f (r1 - r0)``, as (N, 9)) at the times ``t``."""
    i = 0
    for k in range(t.size):
        i, f = locate_from(time, t[k], i)
        for j in range(3):
            p_out[k, j] = position[i, j] + f * dpos[i, j]
        for e in range(9):
            r0 = rows[i, e]
            r_out[k, e] = r0 + f * (rows[i + 1, e] - r0)


@kernel
def _near_turned(rows: Any, i: int, f: float, a: int, v0: float, v1: float, v2: float) -> float:
    """Component ``a`` of ``R v`` with ``R`` interpolated element by element at the fraction
    ``f`` of the records' interval ``i`` (:func:`rotate_near`)."""
    r0 = rows[i, 3 * a] + f * (rows[i + 1, 3 * a] - rows[i, 3 * a])
    r1 = rows[i, 3 * a + 1] + f * (rows[i + 1, 3 * a + 1] - rows[i, 3 * a + 1])
    r2 = rows[i, 3 * a + 2] + f * (rows[i + 1, 3 * a + 2] - rows[i, 3 * a + 2])
    return (r0 * v0 + r2 * v2) + r1 * v1


@kernel
def rotate_near(time: Any, rows: Any, t: Any, v: Any, out: Any) -> None:
    """``R v`` of every vector ``v`` (N, 3) with ``R`` the rotation of :func:`near_poses` at its
    time, never stored. Summed as numpy's ``einsum("nij,nj->ni")`` sums three terms,
    ``(r0 v0 + r2 v2) + r1 v1``: the same bits as the matrices of ``near_poses`` through einsum
    (any order is within a unit in the last place)."""
    i = 0
    for k in range(t.size):
        i, f = locate_from(time, t[k], i)
        for a in range(3):
            out[k, a] = _near_turned(rows, i, f, a, v[k, 0], v[k, 1], v[k, 2])


@kernel
def _grid_index(grid: Any, x: float, j: int) -> int:
    """Where ``x`` falls in the increasing ``grid`` (n,), as ``np.interp`` finds it: -1 before
    it, n after it, else the j with ``grid[j] <= x < grid[j + 1]`` (n - 1 at its end); asking
    first whether it is ``j`` or the next one (the points come in time order)."""
    n = grid.size
    if x > grid[n - 1]:
        return n
    if x < grid[0]:
        return -1
    for g in (j, j + 1):
        if 0 <= g < n and grid[g] <= x and (g == n - 1 or x < grid[g + 1]):
            return g
    return int(np.searchsorted(grid, x, side="right")) - 1


@kernel
def _slopes(grid: Any, values: Any) -> Any:
    """The slopes (G - 1, 3) of ``values`` between the nodes ``grid``, as numpy's ``interp``
    works them out beforehand."""
    out = np.empty((max(grid.size - 1, 0), values.shape[1]))
    for j in range(grid.size - 1):
        for c in range(values.shape[1]):
            out[j, c] = (values[j + 1, c] - values[j, c]) / (grid[j + 1] - grid[j])
    return out


@kernel
def _interp(grid: Any, values: Any, slopes: Any, x: float, j: int, c: int) -> float:
    """``np.interp(x, grid, values[:, c])`` with ``x``'s place ``j`` (:func:`_grid_index`) and
    the ``slopes`` (:func:`_slopes`): numpy's C loop, its ends and its NaN for a NaN ``x``, for
    finite ``grid`` and ``values`` (numpy's second try, where the first sum is NaN, needs an
    infinite one: the caller sees to it; a test of the sum here would cost a call per value)."""
    if x != x:
        return x
    n = grid.size
    if j < 0:
        return values[0, c]
    if j >= n - 1 or grid[j] == x:
        return values[min(j, n - 1), c]
    return slopes[j, c] * (x - grid[j]) + values[j, c]


@kernel
def plain_shift(
    time: Any,
    position: Any,
    dpos: Any,
    rows: Any,
    increments: Any,
    angles: Any,
    t: Any,
    x: Any,
    lever: Any,
    matrix: Any,
    da: Any,
    mount: Any,
    dp: Any,
    grid: Any,
    values: Any,
    out: Any,
) -> None:
    """How far a sensor's corrections move the points ``x`` (N, 3) at times ``t`` into ``out``
    (N, 3), where they are a lever-arm change ``da``, a corrected ``mount`` (the boresight's
    rotation times the nominal ``matrix``) and the trajectory's position correction ``dp``
    (N, 3) at the points' times, or where ``grid`` has nodes, its ``values`` (G, 3) there
    (finite) interpolated at them as ``np.interp`` interpolates (the same bits; ``dp`` is not
    read):
    :func:`mmsqa.core.georeference.correction_shift` without scanner
    or attitude corrections or a latency, ``dp + R (da + mount r - matrix r)``, in one pass and
    none of its (N, 3) steps stored. ``r`` as :func:`body_vectors` recovers it (``lever``, the
    nominal lever arm), ``R`` as :func:`rotate_near` forms it, in their order of operations;
    the 3 x 3 products summed in the order of the axes (numpy leaves those to BLAS: the last
    bits may differ)."""
    i = 0
    g = 0
    on_grid = grid.size > 0
    slopes = _slopes(grid, values)
    for k in range(t.size):
        i, f = locate_from(time, t[k], i)
        if on_grid:
            g = _grid_index(grid, t[k], g)
        v0, v1, v2 = _body(position, dpos, rows, increments, angles, i, f, x, k, lever)
        r0 = v0 * matrix[0, 0] + v1 * matrix[1, 0] + v2 * matrix[2, 0]
        r1 = v0 * matrix[0, 1] + v1 * matrix[1, 1] + v2 * matrix[2, 1]
        r2 = v0 * matrix[0, 2] + v1 * matrix[1, 2] + v2 * matrix[2, 2]
        s0 = (
            da[0]
            + (r0 * mount[0, 0] + r1 * mount[0, 1] + r2 * mount[0, 2])
            - (r0 * matrix[0, 0] + r1 * matrix[0, 1] + r2 * matrix[0, 2])
        )
        s1 = (
            da[1]
            + (r0 * mount[1, 0] + r1 * mount[1, 1] + r2 * mount[1, 2])
            - (r0 * matrix[1, 0] + r1 * matrix[1, 1] + r2 * matrix[1, 2])
        )
        s2 = (
            da[2]
            + (r0 * mount[2, 0] + r1 * mount[2, 1] + r2 * mount[2, 2])
            - (r0 * matrix[2, 0] + r1 * matrix[2, 1] + r2 * matrix[2, 2])
        )
        for j in range(3):
            d = _interp(grid, values, slopes, t[k], g, j) if on_grid else dp[k, j]
            out[k, j] = (d + _near_turned(rows, i, f, j, s0, s1, s2)) + 0.0
