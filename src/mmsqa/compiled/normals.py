"""One plane's part of the adjustment's normal equations (:func:`mmsqa.adjustment.solve._plane_normals`),
compiled: the plane fitted to its points, their offsets and derivatives, the products of the
rows ``[h, a, f]`` (the plane's three parameters, the parameters' derivatives, the offset) and the
plane's parameters eliminated.

Each point's row has a few nonzeros (its three plane terms, the offset and the derivatives of the
parameters it depends on) among the plane's hundreds of columns: the products are summed point by
point over those alone, where numpy's ``ha.T @ ha`` multiplies every zero too (BLAS, summed in an
order of its own). So are the other products of the numpy steps (dot products in the order of the
axes, the 3 x 3 system solved by Gaussian elimination with partial pivoting, as LAPACK's ``gesv``
does, in its own order): the numbers are numpy's to rounding, not to the bit (tested).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel
from .regions import plane_basis, plane_fit, point_moments

__all__ = ["plane_normals"]


@kernel
def _solve3(a: Any, b: Any) -> tuple[bool, Any]:
    """``np.linalg.solve(a, b)`` of a 3 x 3 ``a`` and (3, n) ``b`` by elimination with partial
    pivoting; False where ``a`` is singular (a zero pivot, where LAPACK raises)."""
    m = a.copy()
    x = b.copy()
    for col in range(3):
        p = col
        for r in range(col + 1, 3):
            if abs(m[r, col]) > abs(m[p, col]):
                p = r
        if m[p, col] == 0.0:
            return False, x
        if p != col:
            for c in range(3):
                m[col, c], m[p, c] = m[p, c], m[col, c]
            for c in range(x.shape[1]):
                x[col, c], x[p, c] = x[p, c], x[col, c]
        for r in range(col + 1, 3):
            factor = m[r, col] / m[col, col]
            for c in range(col, 3):
                m[r, c] -= factor * m[col, c]
            for c in range(x.shape[1]):
                x[r, c] -= factor * x[col, c]
    for col in range(2, -1, -1):
        for c in range(x.shape[1]):
            acc = x[col, c]
            for k in range(col + 1, 3):
                acc -= m[col, k] * x[k, c]
            x[col, c] = acc / m[col, col]
    return True, x


@kernel
def plane_normals(
    x: Any,
    cols: Any,
    jac: Any,
    file: Any,
    survey: Any,
    survey_sigma: Any,
    w: float,
    own_var: float,
    patch_var: float,
    cluster: Any,
) -> tuple[Any, ...]:
    """A plane's contribution from its active points ``x`` (m, 3) [m], their parameter indices
    ``cols`` (m, C) and derivatives ``jac`` (m, 3, C), their files ``file`` (m,) (a patch: its
    points share an error of variance ``patch_var`` beside their own ``own_var``; ``w`` is
    1 / ``own_var``), and a surveyed point on it (``survey`` (3,) with its horizontal and
    vertical ``survey_sigma`` (2,); NaN: none).

    Returns (solved: False where its 3 x 3 system is singular, cost, observations, unit normal
    (3,), centroid (3,), residuals (m,) [m], the surveyed point's offset [m] (NaN: none), the
    parameter indices (k,) sorted, the reduced matrix (k, k) and vector (k,), the matrix before
    elimination (k, k)): ``_plane_normals``'s numbers.

    With each point's ``cluster`` (m,) (a time block; empty: none), also the clusters (nc,)
    sorted, their scores (nc, k) and the surveyed point's (k,): the reduced vector's parts,
    each observation's derivative with the plane's parameters projected out times its weighted
    residual about the plane at its optimum, summed per cluster (they add up to the vector):
    :mod:`mmsqa.adjustment.sandwich`'s meat."""
    m, width = cols.shape
    # the plane (its points' sums in order), its basis and the offsets
    s, ss = point_moments(x, m)
    c0, n0, _ = plane_fit(float(m), s, ss)
    u, v = plane_basis(n0)
    # the parameters the points depend on, sorted (np.unique), and each derivative's column
    # (by marking them in a table of every index up to the largest: a sort costs more)
    top = 0
    for i in range(m):
        for c in range(width):
            top = max(top, cols[i, c])
    where = np.full(top + 1, -1)
    for i in range(m):
        for c in range(width):
            where[cols[i, c]] = 0
    k = 0
    for q in range(top + 1):
        if where[q] == 0:
            where[q] = k
            k += 1
    uniq = np.empty(k, np.int64)
    for q in range(top + 1):
        if where[q] >= 0:
            uniq[where[q]] = q
    place = np.empty((m, width), np.int64)
    for i in range(m):
        for c in range(width):
            place[i, c] = where[cols[i, c]]
    size = 3 + k + 1  # [h (3), a (k), f]
    g = np.zeros((size, size))
    files = np.unique(file) if patch_var > 0 else file[:0]
    sums = np.zeros((files.size, size))
    row = np.zeros(size)
    mark = np.full(size, -1)  # the last point whose row holds the column
    at = np.empty(3 + width + 1, np.int64)
    h = np.empty((m, 3))
    f = np.empty(m)
    for i in range(m):
        r0, r1, r2 = x[i, 0] - c0[0], x[i, 1] - c0[1], x[i, 2] - c0[2]
        h[i, 0] = r0 * u[0] + r1 * u[1] + r2 * u[2]
        h[i, 1] = r0 * v[0] + r1 * v[1] + r2 * v[2]
        h[i, 2] = 1.0
        f[i] = r0 * n0[0] + r1 * n0[1] + r2 * n0[2]
        # the row's nonzeros: a column met twice in a row takes its last derivative (numpy's
        # assignment a[i, inv] = grow)
        row[0], row[1], row[2], row[size - 1] = h[i, 0], h[i, 1], 1.0, f[i]
        at[0], at[1], at[2] = 0, 1, 2
        n = 3
        for c in range(width):
            q = 3 + place[i, c]
            d = n0[0] * jac[i, 0, c] + n0[1] * jac[i, 1, c] + n0[2] * jac[i, 2, c]
            if mark[q] != i:
                mark[q] = i
                at[n] = q
                n += 1
            row[q] = d
        at[n] = size - 1
        n += 1
        for p in range(n):  # the upper triangle (mirrored below): each pair once a point
            a = at[p]
            for t in range(p, n):
                b = at[t]
                if a <= b:
                    g[a, b] += row[a] * row[b]
                else:
                    g[b, a] += row[b] * row[a]
        if patch_var > 0:
            j = np.searchsorted(files, file[i])
            for p in range(n):
                sums[j, at[p]] += row[at[p]]
        for p in range(3, n - 1):
            row[at[p]] = 0.0
    for a in range(size):
        for b in range(a + 1, size):
            g[b, a] = g[a, b]
    prod = w * g
    if patch_var > 0:  # the error the points of one patch share, taken out of their sums
        count = np.zeros(files.size)
        for i in range(m):
            count[np.searchsorted(files, file[i])] += 1.0
        shared = np.zeros((size, size))
        for j in range(files.size):
            cj = patch_var / (own_var + count[j] * patch_var)
            for a in range(size):
                sa = sums[j, a] * cj
                if sa == 0.0:
                    continue
                for b in range(size):
                    shared[a, b] += sa * sums[j, b]
        for a in range(size):
            for b in range(size):
                prod[a, b] -= w * shared[a, b]
    npp = prod[:3, :3].copy()
    bp = prod[:3, size - 1].copy()
    cost = prod[size - 1, size - 1]
    nobs = m
    sig, fq, hq = 1.0, 0.0, np.zeros(3)
    if survey[0] == survey[0]:  # a surveyed point on the plane (not NaN)
        q0, q1, q2 = survey[0] - c0[0], survey[1] - c0[1], survey[2] - c0[2]
        sig = np.hypot(np.hypot(n0[0], n0[1]) * survey_sigma[0], n0[2] * survey_sigma[1])
        hq = np.array([q0 * u[0] + q1 * u[1] + q2 * u[2], q0 * v[0] + q1 * v[1] + q2 * v[2], 1.0])
        fq = q0 * n0[0] + q1 * n0[1] + q2 * n0[2]
        for a in range(3):
            for b in range(3):
                npp[a, b] += hq[a] * hq[b] / sig**2
            bp[a] += hq[a] * fq / sig**2
        cost += fq**2 / sig**2
        nobs += 1
    rhs3 = np.empty((3, k + 1))
    rhs3[:, :k] = prod[:3, 3 : 3 + k]
    rhs3[:, k] = bp
    solved, sol = _solve3(npp, rhs3)
    full = prod[3 : 3 + k, 3 : 3 + k].copy()
    reduced = full.copy()
    vector = prod[3 : 3 + k, size - 1].copy()
    unit = np.zeros(3)
    centroid = np.zeros(3)
    residual = np.zeros(m)
    offset = np.nan
    ids = np.empty(0, np.int64)
    scores = np.zeros((0, k))
    survey_score = np.zeros(k)
    if not solved:
        return (
            False, 0.0, 0, unit, centroid, residual, offset, uniq, reduced, vector, full,
            ids, scores, survey_score,
        )  # fmt: skip
    for a in range(k):
        for b in range(k):
            acc = 0.0
            for t in range(3):
                acc += prod[t, 3 + a] * sol[t, b]
            reduced[a, b] -= acc
        acc = 0.0
        for t in range(3):
            acc += prod[t, 3 + a] * sol[t, k]
        vector[a] -= acc
    dp = -sol[:, k]
    cost -= bp[0] * sol[0, k] + bp[1] * sol[1, k] + bp[2] * sol[2, k]
    normal = n0 + dp[0] * u + dp[1] * v
    scale = np.sqrt(normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2])
    unit = normal / scale
    centroid = c0 - n0 * dp[2]
    for i in range(m):
        residual[i] = (f[i] + (h[i, 0] * dp[0] + h[i, 1] * dp[1] + h[i, 2] * dp[2])) / scale
    if survey[0] == survey[0]:
        offset = (
            unit[0] * (survey[0] - centroid[0])
            + unit[1] * (survey[1] - centroid[1])
            + unit[2] * (survey[2] - centroid[2])
        )
    if cluster.size:
        ids, scores = _scores(
            x, cols, jac, file, cluster, n0, h, f, dp, sol, place, k, w, own_var, patch_var
        )
        if survey[0] == survey[0]:
            eq = fq + hq[0] * dp[0] + hq[1] * dp[1] + hq[2] * dp[2]
            for a in range(k):
                survey_score[a] = -(sol[0, a] * hq[0] + sol[1, a] * hq[1] + sol[2, a] * hq[2])
                survey_score[a] *= eq / sig**2
    return (
        True, cost, nobs, unit, centroid, residual, offset, uniq, reduced, vector, full,
        ids, scores, survey_score,
    )  # fmt: skip


@kernel
def _scores(
    x: Any,
    cols: Any,
    jac: Any,
    file: Any,
    cluster: Any,
    n0: Any,
    h: Any,
    f: Any,
    dp: Any,
    sol: Any,
    place: Any,
    k: int,
    w: float,
    own_var: float,
    patch_var: float,
) -> tuple[Any, Any]:
    """:func:`plane_normals`'s scores per cluster of its points: with ``e`` the residuals about
    the plane at its optimum (``f + h dp``) and ``W e`` their weighted form (a patch's shared
    error taken out, as in the normal equations), ``sum a_i (W e)_i - sol^T sum h_i (W e)_i``
    per cluster, ``a_i`` the point's derivatives (a column met twice takes its last, as there)."""
    m, width = cols.shape
    e = np.empty(m)
    for i in range(m):
        e[i] = f[i] + h[i, 0] * dp[0] + h[i, 1] * dp[1] + h[i, 2] * dp[2]
    ew = w * e
    if patch_var > 0:
        files = np.unique(file)
        total = np.zeros(files.size)
        count = np.zeros(files.size)
        for i in range(m):
            j = np.searchsorted(files, file[i])
            total[j] += e[i]
            count[j] += 1.0
        for i in range(m):
            j = np.searchsorted(files, file[i])
            ew[i] -= w * total[j] * patch_var / (own_var + count[j] * patch_var)
    ids = np.unique(cluster)
    sa = np.zeros((ids.size, k))
    sh = np.zeros((ids.size, 3))
    d = np.zeros(k)
    mark = np.full(k, -1)
    for i in range(m):
        c = np.searchsorted(ids, cluster[i])
        for t in range(width):  # the last derivative of a column met twice
            q = place[i, t]
            mark[q] = i
            d[q] = n0[0] * jac[i, 0, t] + n0[1] * jac[i, 1, t] + n0[2] * jac[i, 2, t]
        for t in range(width):
            q = place[i, t]
            if mark[q] == i:
                sa[c, q] += d[q] * ew[i]
                mark[q] = -1
        for t in range(3):
            sh[c, t] += h[i, t] * ew[i]
    out = sa.copy()
    for c in range(ids.size):
        for a in range(k):
            out[c, a] -= sol[0, a] * sh[c, 0] + sol[1, a] * sh[c, 1] + sol[2, a] * sh[c, 2]
    return ids, out
