"""The in-plane overlap of two patches (:func:`mmsqa.planes.match._overlap`), compiled: which
of the smaller patch's cells lie inside the other's box grown by the reach, and how many of
those have a cell of the other within the reach, every pair compared (the same squared
distances ``dx dx + dy dy`` and strict comparisons as the numpy code: the same counts).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["shared_cells", "box_pairs"]


@kernel
def shared_cells(small: Any, big: Any, reach: float, brute_pairs: int) -> tuple[Any, int, int]:
    """(which cells of ``small`` (k, 2) lie inside ``big``'s box grown by ``reach``, how many,
    how many of them have a cell of ``big`` (m, 2) closer than ``reach``); the last is -1
    where the inside cells and ``big`` make more than ``brute_pairs`` pairs (a tree is faster:
    the caller's, on the inside cells)."""
    lo0, lo1 = big[:, 0].min() - reach, big[:, 1].min() - reach
    hi0, hi1 = big[:, 0].max() + reach, big[:, 1].max() + reach
    inside = np.empty(small.shape[0], np.bool_)
    n = 0
    for i in range(small.shape[0]):
        x, y = small[i, 0], small[i, 1]
        inside[i] = x >= lo0 and y >= lo1 and x <= hi0 and y <= hi1
        n += inside[i]
    if n == 0 or n * big.shape[0] > brute_pairs:
        return inside, n, -1 if n else 0
    limit = reach * reach
    shared = 0
    for i in range(small.shape[0]):
        if not inside[i]:
            continue
        for j in range(big.shape[0]):
            dx = small[i, 0] - big[j, 0]
            dy = small[i, 1] - big[j, 1]
            if dx * dx + dy * dy < limit:
                shared += 1
                break
    return inside, n, shared


@kernel
def box_pairs(lo: Any, hi: Any, files: Any) -> Any:
    """Every pair (i, j), i < j, of boxes ``lo``, ``hi`` (n, 3) of different ``files`` that
    meet (``lo <= hi`` of the other on every axis, as the numpy code compares them), sorted: a
    sweep along x over the boxes in the order of their ``lo`` x."""
    n = lo.shape[0]
    order = np.argsort(lo[:, 0], kind="mergesort")
    found = []
    for a in range(n):
        i = order[a]
        for b in range(a + 1, n):
            j = order[b]
            if lo[j, 0] > hi[i, 0]:
                break  # this box and all after it begin beyond i's end
            if files[i] == files[j]:
                continue
            if (lo[i, 1] <= hi[j, 1] and lo[j, 1] <= hi[i, 1] and lo[i, 2] <= hi[j, 2]
                    and lo[j, 2] <= hi[i, 2] and lo[i, 0] <= hi[j, 0]):  # fmt: skip
                found.append((min(i, j), max(i, j)))
    out = np.empty((len(found), 2), np.int64)
    for k in range(len(found)):
        out[k, 0], out[k, 1] = found[k]
    if out.shape[0] > 1:  # sorted by (i, j), as np.unique sorts rows
        key = out[:, 0] * n + out[:, 1]
        out = out[np.argsort(key)]
    return out
