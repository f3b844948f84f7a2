"""The swath separation of two files' smooth cells (:func:`mmsqa.qa.separation.separations`), cell
by cell: the cell of the other file that owns the same surface, whether their normals agree,
and the distance between their planes along the mean normal. What the numpy steps did (a
search per offset, gathers, ``einsum``, ``norm``) in one pass; the dot products are summed in
the order of the axes, where ``einsum`` sums three terms in an order of its own: the distances
may differ from numpy's in the last bit, the cells and classes are the same.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["pair_separations"]


@kernel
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
    cos_max: float,
    up: float,
    side: float,
) -> tuple[Any, Any, Any]:
    """For each owning cell of ``a`` (its rows, sorted keys and steps to the neighbour along
    its normal's axis) the owning cell of ``b`` at the same key, else at the key one step
    back, else one step on (``b_keys`` sorted); where one is found and the unit normals agree
    (their dot product at least ``cos_max``): the row in ``a``, the distance [m] from ``a``'s
    centroid to ``b``'s along the normalised sum of the normals, and the class (0 ground:
    the normal's up component at least ``up``; 1 facade: at most ``side``; 2 other)."""
    n = a_rows.size
    rows = np.empty(n, np.int64)
    dist = np.empty(n)
    kind = np.empty(n, np.int64)
    m = 0
    nb = b_keys.size
    if nb == 0:
        return rows[:0], dist[:0], kind[:0]
    for k in range(n):
        found = -1
        for off in (0, -1, 1):
            want = a_keys[k] + off * a_step[k]
            at = np.searchsorted(b_keys, want)
            if at < nb and b_keys[at] == want:
                found = b_rows[at]
                break
        if found < 0:
            continue
        i = a_rows[k]
        n0, n1, n2 = a_normal[i, 0], a_normal[i, 1], a_normal[i, 2]
        m0, m1, m2 = b_normal[found, 0], b_normal[found, 1], b_normal[found, 2]
        if n0 * m0 + n1 * m1 + n2 * m2 < cos_max:
            continue
        s0, s1, s2 = n0 + m0, n1 + m1, n2 + m2
        length = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        s0, s1, s2 = s0 / length, s1 / length, s2 / length
        d = (
            (b_centroid[found, 0] - a_centroid[i, 0]) * s0
            + (b_centroid[found, 1] - a_centroid[i, 1]) * s1
            + (b_centroid[found, 2] - a_centroid[i, 2]) * s2
        )
        rows[m] = i
        dist[m] = d
        kind[m] = 0 if abs(s2) >= up else (1 if abs(s2) <= side else 2)
        m += 1
    return rows[:m], dist[:m], kind[:m]
