"""The simulator's ray casting against rectangles (:meth:`mmsqa.simulate.scene.Scene.cast`),
compiled: the nearest rectangle each ray hits, from the products numpy's BLAS formed (passed in,
so their bits are numpy's), with the same operations in the same order as the numpy steps it
replaces and the first of equal distances, as ``argmin`` takes it: the same hits to the bit,
without the dozen (rays x rectangles) temporary arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["nearest_rect_hits"]


@kernel
def nearest_rect_hits(
    dn: Any,
    on: Any,
    ou: Any,
    ov: Any,
    du: Any,
    dv: Any,
    cn: Any,
    cu: Any,
    cv: Any,
    half_u: Any,
    half_v: Any,
    max_range: float,
) -> tuple[Any, Any]:
    """For rays i and rectangles j, given ``dn = d @ n^T``, ``on = o @ n^T``, ``ou = o @ u^T``,
    ``ov = o @ v^T``, ``du = d @ u^T``, ``dv = d @ v^T`` (N, R) and each rectangle's ``c . n``,
    ``c . u``, ``c . v`` and half sides (R,): the distance ``t = (c . n - o . n) / (d . n)`` of
    the nearest rectangle hit within (0.05, ``max_range``) (inf: none) and its index (0 if none).
    """
    n, r = dn.shape
    best = np.full(n, np.inf)
    index = np.zeros(n, np.int64)
    for i in range(n):
        b, k = np.inf, 0
        for j in range(r):
            t = (cn[j] - on[i, j]) / dn[i, j]
            qu = (ou[i, j] - cu[j]) + t * du[i, j]
            qv = (ov[i, j] - cv[j]) + t * dv[i, j]
            if t > 0.05 and t < max_range and abs(qu) <= half_u[j] and abs(qv) <= half_v[j]:
                if t < b:
                    b, k = t, j
        best[i], index[i] = b, k
    return best, index
