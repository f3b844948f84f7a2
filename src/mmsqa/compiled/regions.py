"""Region growing over planar cells (:func:`mmsqa.planes.extract.extract_patches`), compiled:
the loop, its queue and its plane refits as the numpy code did them, decision by decision.

Numbers: a plane is fitted as :func:`mmsqa.planes.fit.fit_plane` fits it (``s / n``,
``ss / n - c c^T``, the eigenvector of the smallest eigenvalue, the same sign convention;
numba's ``eigh`` is LAPACK's, as numpy's is: the same bits, tested), the dot products of
3-vectors are summed in order as numpy sums them, and the accumulated sums are added cell by
cell in the same order: every comparison sees the numbers the numpy loop saw.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = [
    "plane_fit",
    "plane_basis",
    "plane_normal",
    "grow_regions",
    "point_moments",
    "finish_regions",
]


@kernel
def plane_fit(n: float, s: Any, ss: Any) -> tuple[Any, Any, Any]:
    """The centroid (3,), unit normal (3,) and eigenvalues (3,) ascending of the plane of the
    count, sum (3,) and sum of outer products (3, 3) of points: ``fit_plane``'s steps."""
    c = s / n
    cov = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            cov[a, b] = ss[a, b] / n - c[a] * c[b]
    w, v = np.linalg.eigh(cov)
    normal = v[:, 0].copy()
    if normal[2] < -1e-9 or (abs(normal[2]) <= 1e-9 and normal[0] < 0):
        normal = -normal
    return c, normal, w


@kernel
def plane_basis(normal: Any) -> tuple[Any, Any]:
    """:func:`mmsqa.planes.fit.plane_basis`'s (u, v) of the plane of the unit ``normal`` (3,): u
    horizontal unless the plane nearly is, v = normal x u; u's length summed in order (numpy's
    ``u @ u`` is BLAS's: the last bit may differ)."""
    n0, n1, n2 = normal[0], normal[1], normal[2]
    e0, e1, e2 = (0.0, 0.0, 1.0) if abs(n2) < 0.9 else (1.0, 0.0, 0.0)
    u0, u1, u2 = n1 * e2 - n2 * e1, n2 * e0 - n0 * e2, n0 * e1 - n1 * e0
    length = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / length, u1 / length, u2 / length
    u = np.array([u0, u1, u2])
    v = np.array([n1 * u2 - n2 * u1, n2 * u0 - n0 * u2, n0 * u1 - n1 * u0])
    return u, v


@kernel
def plane_normal(n: float, s: Any, ss: Any) -> tuple[Any, Any]:
    """The centroid (3,) and unit normal (3,) of the plane of the sums (as ``fit_plane``)."""
    c, normal, _ = plane_fit(n, s, ss)
    return c, normal


@kernel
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
    cos_max: float,
    distance: float,
) -> tuple[Any, Any, Any]:
    """Grow regions from the planar cells in ``order`` (seeds, thinnest first) over their
    planar neighbours (``nbrs[first[i]:first[i + 1]]``, breadth first): a neighbour joins
    while its normal is within ``cos_max`` of the region's plane and its centroid within
    ``distance`` [m] of it; the plane is refitted from the sums after every fourth cell.
    Returns every planar cell's region, and the regions' cells in the order they joined
    (``members[starts[r]:starts[r + 1]]``)."""
    k = normals.shape[0]
    region = np.full(k, -1, np.int64)
    members = np.empty(k, np.int64)
    starts = np.zeros(k + 1, np.int64)
    queue = np.empty(k, np.int64)
    count = 0  # cells placed in regions
    rid = 0
    for seed in order:
        if region[seed] >= 0:
            continue
        starts[rid] = count
        region[seed] = rid
        members[count] = seed
        count += 1
        size = 1
        c0 = cells[seed]
        n_acc = cnt[c0]
        s_acc = s[c0].copy()
        ss_acc = ss[c0].copy()
        centre, normal = plane_normal(n_acc, s_acc, ss_acc)
        head, tail = 0, 0
        queue[tail] = seed
        tail += 1
        while head < tail:
            cur = queue[head]
            head += 1
            for q in range(first[cur], first[cur + 1]):
                j = nbrs[q]
                if region[j] >= 0:
                    continue
                cos = (
                    normals[j, 0] * normal[0]
                    + normals[j, 1] * normal[1]
                    + normals[j, 2] * normal[2]
                )
                if abs(cos) < cos_max:
                    continue
                d0 = centroid[j, 0] - centre[0]
                d1 = centroid[j, 1] - centre[1]
                d2 = centroid[j, 2] - centre[2]
                if abs(normal[0] * d0 + normal[1] * d1 + normal[2] * d2) > distance:
                    continue
                region[j] = rid
                members[count] = j
                count += 1
                size += 1
                queue[tail] = j
                tail += 1
                c = cells[j]
                n_acc += cnt[c]
                s_acc += s[c]
                ss_acc += ss[c]
                if size % 4 == 0:
                    centre, normal = plane_normal(n_acc, s_acc, ss_acc)
        rid += 1
    starts[rid] = count
    return region, members, starts[: rid + 1]


@kernel
def _trimmed(
    grown: Any,
    cells: Any,
    cnt: Any,
    s: Any,
    ss: Any,
    normals: Any,
    centroid: Any,
    min_cells: int,
    cos_keep: float,
    half_distance: float,
) -> Any:
    """The cells of a region that fit its final plane: at most three refits, each dropping the
    cells that lean more than ``cos_keep`` from it or lie farther than ``half_distance`` [m] off it.

    Growing compares each cell with the plane as it was when the cell was reached, so a region can
    creep a few decimetres over a gentle crease (the crown between two road lanes of opposite cross
    slope): the cells there lean by a degree or two and lie a centimetre or two off. Against the
    region's final plane they stand out; trimming them, refitting and repeating keeps the patch
    on one surface."""
    members = grown.copy()
    for _ in range(3):
        n_acc = 0.0
        s_acc = np.zeros(3)
        ss_acc = np.zeros((3, 3))
        for j in members:  # the cells' sums added in order, as numpy adds rows
            c = cells[j]
            n_acc += cnt[c]
            s_acc += s[c]
            ss_acc += ss[c]
        centre, normal = plane_normal(n_acc, s_acc, ss_acc)
        ok = np.empty(members.size, np.bool_)
        for i in range(members.size):
            j = members[i]
            cos = normals[j, 0] * normal[0] + normals[j, 1] * normal[1] + normals[j, 2] * normal[2]
            off = (
                (centroid[j, 0] - centre[0]) * normal[0]
                + (centroid[j, 1] - centre[1]) * normal[1]
                + (centroid[j, 2] - centre[2]) * normal[2]
            )
            ok[i] = abs(cos) >= cos_keep and abs(off) <= half_distance
        if ok.all():
            break
        members = members[ok]
        if members.size < min_cells:
            break
    return members


@kernel
def point_moments(pts: Any, k: int) -> tuple[Any, Any]:
    """The sum (3,) and sum of outer products (3, 3) of the points ``pts[:k]``, point by point in
    order (numpy's ``pts.T @ pts`` is BLAS's, summed in an order of its own); the sums kept in
    registers, not in arrays (a store and a load a point each)."""
    s0 = s1 = s2 = 0.0
    xx = xy = xz = yy = yz = zz = 0.0
    for i in range(k):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        s0 += x
        s1 += y
        s2 += z
        xx += x * x
        xy += x * y
        xz += x * z
        yy += y * y
        yz += y * z
        zz += z * z
    s = np.empty(3)
    s[0], s[1], s[2] = s0, s1, s2
    ss = np.empty((3, 3))
    ss[0, 0], ss[0, 1], ss[0, 2] = xx, xy, xz
    ss[1, 0], ss[1, 1], ss[1, 2] = xy, yy, yz
    ss[2, 0], ss[2, 1], ss[2, 2] = xz, yz, zz
    return s, ss


@kernel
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
    min_cells: int,
    cos_keep: float,
    half_distance: float,
    min_points: int,
    max_thickness: float,
    samples: int,
) -> tuple[Any, ...]:
    """The patches of the grown regions (``joined[starts[r]:starts[r + 1]]``, planar cells) of
    one tile: each region trimmed to its final plane (:func:`_trimmed`), its points in the cells
    kept (``by_region[first[r]:first[r + 1]]``, in order, those whose cell ``inv`` is kept), its
    plane fitted to them, rejected thicker than ``max_thickness`` [m], its points closer to that
    plane than twice its thickness (3 mm at least) kept, their sums, their times' range, and an
    evenly-timed sample of ``samples`` of them (the positions ``np.linspace`` gives, truncated, in
    the points' stable order by time). Fewer than ``min_cells`` cells or ``min_points`` points at
    any step: no patch.

    Returns, per patch: its region, point count, sums (p, 3), sums of outer products
    (p, 3, 3), least and greatest time, its cells (``kept[kept_at[i]:kept_at[i + 1]]``, indices
    of planar cells) and its samples (``picks[pick_at[i]:pick_at[i + 1]]``, rows of the tile).
    The points' sums are added point by point in order; numpy's were BLAS's (their last bits
    differ, and a point at the threshold of twice the thickness may fall the other side)."""
    regions = starts.size - 1
    keep_cell = np.zeros(cnt.size, np.bool_)
    region = np.empty(regions, np.int64)
    count = np.empty(regions, np.int64)
    sums = np.empty((regions, 3))
    outer = np.empty((regions, 3, 3))
    t_min = np.empty(regions)
    t_max = np.empty(regions)
    kept = np.empty(joined.size, np.int64)
    kept_at = np.zeros(regions + 1, np.int64)
    picks = np.empty(regions * samples, np.int64)
    pick_at = np.zeros(regions + 1, np.int64)
    rows = np.empty(by_region.size, np.int64)
    close = np.empty(by_region.size, np.int64)
    pts = np.empty((by_region.size, 3))  # a region's points, gathered once, then its close ones
    tk = np.empty(by_region.size)
    found = 0
    for rid in range(regions):
        grown = joined[starts[rid] : starts[rid + 1]]
        if grown.size < min_cells:
            continue
        members = _trimmed(
            grown, cells, cnt, s, ss, normals, centroid, min_cells, cos_keep, half_distance
        )
        if members.size < min_cells:
            continue
        for j in members:
            keep_cell[cells[j]] = True
        k = 0
        for i in range(first[rid], first[rid + 1]):
            p = by_region[i]
            if keep_cell[inv[p]]:
                rows[k] = p
                pts[k, 0], pts[k, 1], pts[k, 2] = xyz[p, 0], xyz[p, 1], xyz[p, 2]
                k += 1
        for j in members:
            keep_cell[cells[j]] = False
        if k < min_points:
            continue
        ps, pss = point_moments(pts, k)
        centre, normal, w = plane_fit(float(k), ps, pss)
        thickness = np.sqrt(max(w[0], 0.0))
        if thickness > max_thickness:
            continue
        limit = 2.0 * max(thickness, 0.003)
        kk = 0
        ordered = True
        for i in range(k):  # the close points moved to the front, in order
            x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
            d = (
                (x - centre[0]) * normal[0]
                + (y - centre[1]) * normal[1]
                + (z - centre[2]) * normal[2]
            )
            if abs(d) < limit:
                p = rows[i]
                close[kk] = p
                pts[kk, 0], pts[kk, 1], pts[kk, 2] = x, y, z
                tk[kk] = t[p]
                ordered = ordered and (kk == 0 or tk[kk - 1] <= tk[kk])
                kk += 1
        if kk < min_points:
            continue
        ks, kss = point_moments(pts, kk)
        # the points in their stable order by time: as they are, where their times never fall
        # (the points of a file come in time order, mostly), else sorted (stable: equal times
        # in the order numpy keeps them)
        by_time = np.arange(kk) if ordered else np.argsort(tk[:kk], kind="mergesort")
        m = min(samples, kk)
        # np.linspace(0, kk - 1, m).astype(np.int64): i * step, the last one kk - 1
        step = (kk - 1) / (m - 1) if m > 1 else 0.0
        at = pick_at[found]
        for i in range(m):
            pos = kk - 1 if i == m - 1 and m > 1 else int(i * step)
            picks[at + i] = close[by_time[pos]]
        pick_at[found + 1] = at + m
        region[found], count[found] = rid, kk
        sums[found], outer[found] = ks, kss
        t_min[found], t_max[found] = tk[:kk].min(), tk[:kk].max()
        a = kept_at[found]
        kept[a : a + members.size] = members
        kept_at[found + 1] = a + members.size
        found += 1
    return (
        region[:found],
        count[:found],
        sums[:found],
        outer[:found],
        t_min[:found],
        t_max[:found],
        kept[: kept_at[found]],
        kept_at[: found + 1],
        picks[: pick_at[found]],
        pick_at[: found + 1],
    )
