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

__all__ = ["plane_fit", "plane_normal", "grow_regions"]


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
def plane_normal(n: float, s: Any, ss: Any) -> tuple[Any, Any]:
    """The centroid (3,) and unit normal (3,) of the plane of the sums (as ``fit_plane``)."""
    c, normal, _ = plane_fit(n, s, ss)
    return c, normal


@kernel
def grow_regions(order: Any, first: Any, nbrs: Any, normals: Any, centroid: Any, cells: Any,
                 cnt: Any, s: Any, ss: Any, cos_max: float, distance: float
                 ) -> tuple[Any, Any, Any]:  # fmt: skip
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
