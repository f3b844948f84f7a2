"""The readable form of the compiled loops: each kernel's steps in numpy and Python, the
numbers the kernel must give to the bit (the same operations in the same order;
``tests/test_compiled.py`` holds them to it). Read these to see what a kernel does; the
kernels themselves are written for speed (one pass over the points, no temporary arrays).

Frames and units are the kernels': local ENU [m], times [s], unit normals with the sign
convention of :func:`mmsqa.planes.fit.fit_plane` (upward, else east).
"""

from __future__ import annotations

from collections import deque
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "body_vectors",
    "near_squares",
    "plane_fit",
    "grow_regions",
    "finish_regions",
    "best_plane_try",
    "box_pairs",
    "pair_separations",
    "nearest_rect_hits",
]


class PlaneFit(NamedTuple):
    """What :func:`plane_fit` gives: as :class:`mmsqa.planes.fit.PlaneFit`."""

    centroid: np.ndarray
    normal: np.ndarray
    eigenvalues: np.ndarray

    @property
    def thickness(self) -> float:
        return float(np.sqrt(max(self.eigenvalues[0], 0.0)))


def body_vectors(traj: Any, t: Any, x: Any) -> Any:
    """The world-to-body vectors of :meth:`mmsqa.core.local_trajectory.LocalTrajectory.to_body`:
    the pose interpolated between epochs, its rotation by the rotation vector's fraction.
    The numpy form of :func:`mmsqa.compiled.trajectory.body_vectors`."""
    i = np.clip(np.searchsorted(traj.time, t, side="right") - 1, 0, traj.time.size - 2)
    t0 = traj.time[i]
    f = (t - t0) / (traj.time[i + 1] - t0)
    d = x - traj.position[i] - f[:, None] * np.diff(traj.position, axis=0)[i]
    rows = traj.rotation.reshape(-1, 9)
    d0, d1, d2 = d[:, 0], d[:, 1], d[:, 2]
    u0 = rows[:, 0][i] * d0 + rows[:, 3][i] * d1 + rows[:, 6][i] * d2
    u1 = rows[:, 1][i] * d0 + rows[:, 4][i] * d1 + rows[:, 7][i] * d2
    u2 = rows[:, 2][i] * d0 + rows[:, 5][i] * d1 + rows[:, 8][i] * d2
    w = traj._increments[i]
    theta = traj._angles[i]
    phi = f * theta
    tiny = theta < 1e-6
    safe = np.where(tiny, 1.0, theta)
    a = np.where(tiny, f, np.sin(phi) / safe)
    b = np.where(tiny, 0.5 * f * f, (1.0 - np.cos(phi)) / (safe * safe))
    w0, w1, w2 = w[:, 0], w[:, 1], w[:, 2]
    c0, c1, c2 = w1 * u2 - w2 * u1, w2 * u0 - w0 * u2, w0 * u1 - w1 * u0
    e0, e1, e2 = w1 * c2 - w2 * c1, w2 * c0 - w0 * c2, w0 * c1 - w1 * c0
    return np.column_stack([u0 - a * c0 + b * e0, u1 - a * c1 + b * e1, u2 - a * c2 + b * e2])


def near_squares(control: Any, reach: Any, local: Any) -> Any:
    """The points in the squares of side ``reach`` around a control point's, by a boolean
    grid over the points' extent (all of them where that grid would be too large).
    The numpy form of :func:`mmsqa.compiled.cells.near_squares`."""
    ij = np.floor(local[:, :2] / reach).astype(np.int64)
    lo, hi = ij.min(axis=0), ij.max(axis=0)
    shape = hi - lo + 1
    if shape.prod() > 4 * len(local) + 65536:
        return np.arange(len(local))
    marked = np.zeros(shape, bool)
    for c in np.floor(control[:, :2] / reach).astype(np.int64) - lo:
        a, b = np.maximum(c - 1, 0), np.minimum(c + 2, shape)
        if np.all(a < b):
            marked[a[0] : b[0], a[1] : b[1]] = True
    return np.flatnonzero(marked[ij[:, 0] - lo[0], ij[:, 1] - lo[1]])


def plane_fit(n: Any, s: Any, ss: Any) -> Any:
    """The plane of a count, sum and sum of outer products: centroid, covariance, its
    eigenvector of the smallest eigenvalue with the sign convention (upward, else east).
    The numpy form of :func:`mmsqa.compiled.regions.plane_fit`."""
    c = s / n
    cov = ss / n - np.outer(c, c)
    w, v = np.linalg.eigh(cov)
    normal = v[:, 0]
    if normal[2] < -1e-9 or (abs(normal[2]) <= 1e-9 and normal[0] < 0):
        normal = -normal
    return PlaneFit(c, normal, w)


def grow_regions(
    order: Any,
    first: Any,
    nbrs: Any,
    normals: Any,
    centroid: Any,
    cells: Any,
    cnt: Any,
    s: Any,
    ss: Any,
    cos_max: Any,
    distance: Any,
) -> Any:
    """Region growing over planar cells: a breadth-first search from each seed in order,
    a neighbour joining while its normal and centroid agree with the region's plane, which is
    refitted every fourth member.
    The numpy form of :func:`mmsqa.compiled.regions.grow_regions`."""
    fit_plane = plane_fit

    region = [-1] * len(normals)
    regions: list[Any] = []
    for seed in order:
        if region[seed] >= 0:
            continue
        rid = len(regions)
        members = [seed]
        region[seed] = rid
        n_acc = cnt[cells[seed]]
        s_acc, ss_acc = s[cells[seed]].copy(), ss[cells[seed]].copy()
        plane = fit_plane(n_acc, s_acc, ss_acc)
        queue = deque([seed])
        while queue:
            cur = queue.popleft()
            for j in nbrs[first[cur] : first[cur + 1]]:
                if region[j] >= 0:
                    continue
                if abs(normals[j] @ plane.normal) < cos_max:
                    continue
                if abs(plane.normal @ (centroid[j] - plane.centroid)) > distance:
                    continue
                region[j] = rid
                members.append(j)
                queue.append(j)
                k = cells[j]
                n_acc += cnt[k]
                s_acc += s[k]
                ss_acc += ss[k]
                if len(members) % 4 == 0:
                    plane = fit_plane(n_acc, s_acc, ss_acc)
        regions.append(members)
    return region, regions


def finish_regions(
    joined: Any,
    starts: Any,
    cells: Any,
    cnt: Any,
    s: Any,
    ss: Any,
    normals: Any,
    centroid: Any,
    by_region: Any,
    first: Any,
    inv: Any,
    xyz: Any,
    t: Any,
    min_cells: Any,
    max_angle: Any,
    region_distance: Any,
    min_points: Any,
    max_thickness: Any,
    samples: Any,
) -> Any:
    """Patches of the grown regions: each region trimmed to the cells that agree with its
    plane, its points fitted, the close ones kept, summed and sampled evenly in time.
    The numpy form of :func:`mmsqa.compiled.regions.finish_regions`."""
    fit_plane = plane_fit

    def trim(members: Any) -> Any:
        cos_keep = np.cos(np.radians(max_angle / 3.0))
        for _ in range(3):
            k = cells[members]
            fit = fit_plane(cnt[k].sum(), s[k].sum(axis=0), ss[k].sum(axis=0))
            ok = (np.abs(normals[members] @ fit.normal) >= cos_keep) & (
                np.abs((centroid[members] - fit.centroid) @ fit.normal) <= 0.5 * region_distance
            )
            if ok.all():
                break
            members = members[ok]
            if len(members) < min_cells:
                break
        return members

    out = []
    for rid in range(starts.size - 1):
        grown = joined[starts[rid] : starts[rid + 1]]
        if len(grown) < min_cells:
            continue
        kept = trim(grown)
        if len(kept) < min_cells:
            continue
        keep_cell = np.zeros(cnt.size, bool)
        keep_cell[cells[kept]] = True
        sel = by_region[first[rid] : first[rid + 1]]
        sel = sel[keep_cell[inv[sel]]]
        if sel.size < min_points:
            continue
        pts = xyz[sel]
        fit = fit_plane(float(sel.size), pts.sum(axis=0), pts.T @ pts)
        if fit.thickness > max_thickness:
            continue
        close = np.abs((pts - fit.centroid) @ fit.normal) < 2.0 * max(fit.thickness, 0.003)
        keep = sel[close]
        if keep.size < min_points:
            continue
        kp, tk = pts[close], t[keep]
        order_t = keep[np.argsort(tk, kind="stable")]
        pick = order_t[
            np.linspace(0, order_t.size - 1, min(samples, order_t.size)).astype(np.int64)
        ]
        out.append((rid, keep.size, kp.sum(axis=0), kp.T @ kp, tk.min(), tk.max(), kept, pick))
    return out


def best_plane_try(xyz: Any, triples: Any, through: Any, reach: Any, inlier: Any, near: Any) -> Any:
    """The best of the RANSAC tries of :func:`mmsqa.planes.control.fit_plane_robust`: the
    plane through each triple, scored by its inliers (near ``through`` where given).
    The numpy form of :func:`mmsqa.compiled.ransac.best_plane_try`."""

    best, best_score = np.zeros(len(xyz), bool), 0
    for ia, ib, ic in triples:
        a, b, c = xyz[ia], xyz[ib], xyz[ic]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-6:
            continue
        if through is not None and abs((through - a) @ n) / norm > reach:
            continue
        unit = n / norm
        inl = np.abs((xyz - a) @ unit) < inlier
        if through is not None:
            rel = xyz - through
            along = rel - np.outer(rel @ unit, unit)
            score = int((inl & (np.einsum("ij,ij->i", along, along) < near**2)).sum())
        else:
            score = int(inl.sum())
        if score > best_score:
            best, best_score = inl, score
    return best


def box_pairs(lo: Any, hi: Any, files: Any, grid: Any = 10.0) -> Any:
    """The pairs of overlapping boxes of different files: a hash grid of ``grid`` m, every
    pair of boxes in one grid cell tested.
    The numpy form of :func:`mmsqa.compiled.overlap.box_pairs`."""
    cells: dict[Any, Any] = {}
    for i in range(len(lo)):
        for gx in range(int(np.floor(lo[i, 0] / grid)), int(np.floor(hi[i, 0] / grid)) + 1):
            for gy in range(int(np.floor(lo[i, 1] / grid)), int(np.floor(hi[i, 1] / grid)) + 1):
                cells.setdefault((gx, gy), []).append(i)
    pairs = [np.zeros((0, 2), np.int64)]
    for members in cells.values():
        m = np.array(members)
        a, b = np.triu_indices(m.size, 1)
        ii, jj = m[a], m[b]
        keep = (
            (files[ii] != files[jj])
            & np.all(lo[ii] <= hi[jj], axis=1)
            & np.all(lo[jj] <= hi[ii], axis=1)
        )
        pairs.append(np.column_stack([ii[keep], jj[keep]]))
    return np.unique(np.sort(np.vstack(pairs), axis=1), axis=0)


def pair_separations(
    a_rows: Any,
    a_keys: Any,
    a_step: Any,
    a_normal: Any,
    a_centroid: Any,
    b_rows: Any,
    b_keys: Any,
    b_normal: Any,
    b_centroid: Any,
    cos_max: Any,
    up: Any,
    side: Any,
) -> Any:
    """The swath separation of two passes' cells: each cell's owner in the other pass by a
    search per offset, the pairs whose normals agree, their separation along the mean normal.
    The numpy form of :func:`mmsqa.compiled.swath.pair_separations`."""
    found = np.full(a_rows.size, -1, np.int64)
    for off in (0, -1, 1):
        want = a_keys + off * a_step
        at = np.clip(np.searchsorted(b_keys, want), 0, b_keys.size - 1)
        hit = (b_keys[at] == want) & (found < 0)
        found[hit] = b_rows[at[hit]]
    keep = found >= 0
    ia, ib = a_rows[keep], found[keep]
    na, nb = a_normal[ia], b_normal[ib]
    agree = np.einsum("ij,ij->i", na, nb) >= cos_max
    ia, ib, n = ia[agree], ib[agree], na[agree] + nb[agree]
    n /= np.linalg.norm(n, axis=1)[:, None]
    d = np.einsum("ij,ij->i", b_centroid[ib] - a_centroid[ia], n)
    kind = np.where(np.abs(n[:, 2]) >= up, 0, np.where(np.abs(n[:, 2]) <= side, 1, 2))
    return ia, d, kind


def nearest_rect_hits(
    o: Any, d: Any, c: Any, nrm: Any, u: Any, v: Any, half: Any, max_range: Any
) -> Any:
    """The simulator's ray cast: each ray's nearest hit among the rectangles (range and
    index), every ray against every rectangle.
    The numpy form of :func:`mmsqa.compiled.raycast.nearest_rect_hits`."""
    n = len(o)
    denom = d @ nrm.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((c * nrm).sum(1)[None, :] - o @ nrm.T) / denom
    ou = o @ u.T - (c * u).sum(1)[None, :]
    ov = o @ v.T - (c * v).sum(1)[None, :]
    qu = ou + t * (d @ u.T)
    qv = ov + t * (d @ v.T)
    ok = (t > 0.05) & (t < max_range) & (np.abs(qu) <= half[:, 0]) & (np.abs(qv) <= half[:, 1])
    t = np.where(ok, t, np.inf)
    k = np.argmin(t, axis=1)
    return t[np.arange(n), k], k
