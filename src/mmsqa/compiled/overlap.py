"""The in-plane overlap of two patches (:mod:`mmsqa.planes.match`), compiled: which of the
smaller patch's cells lie inside the other's box grown by the reach, and how many of those have
a cell of the other within the reach (the squared distances ``dx dx + dy dy`` and strict
comparisons a tree of the cells makes: the same counts); every candidate pair of patches in one
pass (:func:`pair_overlaps`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel
from .regions import plane_basis

__all__ = ["shared_cells", "box_pairs", "pair_overlaps"]


#: pairs of cells up to which :func:`shared_cells` compares every pair (most candidate pairs of
#: patches: a grid costs more than the pairs there)
BRUTE_PAIRS = 2048


@kernel
def shared_cells(
    small: Any, big: Any, reach: float, brute_pairs: int = BRUTE_PAIRS
) -> tuple[Any, int, int]:
    """(which cells of ``small`` (k, 2) lie inside ``big``'s box grown by ``reach``, how many,
    how many of them have a cell of ``big`` (m, 2) closer than ``reach``: ``dx dx + dy dy <
    reach^2``). Up to ``brute_pairs`` pairs of the inside cells and ``big`` every pair is
    compared; above, only the pairs in neighbouring squares of a grid over ``big`` (a cell
    within the reach lies in one of the 3 x 3 squares around: they are a billionth wider than
    the reach, far more than the rounding of their indices), the same comparisons."""
    lo0, lo1 = big[:, 0].min() - reach, big[:, 1].min() - reach
    hi0, hi1 = big[:, 0].max() + reach, big[:, 1].max() + reach
    inside = np.empty(small.shape[0], np.bool_)
    n = 0
    for i in range(small.shape[0]):
        x, y = small[i, 0], small[i, 1]
        inside[i] = x >= lo0 and y >= lo1 and x <= hi0 and y <= hi1
        n += inside[i]
    if n == 0:
        return inside, 0, 0
    limit = reach * reach
    shared = 0
    if n * big.shape[0] <= brute_pairs:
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
    side = reach * (1.0 + 1e-9)
    nx = int((hi0 - lo0) / side) + 1
    ny = int((hi1 - lo1) / side) + 1
    square = np.empty(big.shape[0], np.int64)  # big's cells by square (a counting sort)
    start = np.zeros(nx * ny + 1, np.int64)
    for j in range(big.shape[0]):
        square[j] = int((big[j, 0] - lo0) / side) * ny + int((big[j, 1] - lo1) / side)
        start[square[j] + 1] += 1
    for q in range(nx * ny):
        start[q + 1] += start[q]
    order = np.empty(big.shape[0], np.int64)
    fill = start[:-1].copy()
    for j in range(big.shape[0]):
        order[fill[square[j]]] = j
        fill[square[j]] += 1
    for i in range(small.shape[0]):
        if not inside[i]:
            continue
        x, y = small[i, 0], small[i, 1]
        gx, gy = int((x - lo0) / side), int((y - lo1) / side)
        hit = False
        for ax in range(max(gx - 1, 0), min(gx + 2, nx)):
            for ay in range(max(gy - 1, 0), min(gy + 2, ny)):
                q = ax * ny + ay
                for k in range(start[q], start[q + 1]):
                    j = order[k]
                    dx = x - big[j, 0]
                    dy = y - big[j, 1]
                    if dx * dx + dy * dy < limit:
                        hit = True
                        break
                if hit:
                    break
            if hit:
                break
        shared += hit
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
            if (
                lo[i, 1] <= hi[j, 1]
                and lo[j, 1] <= hi[i, 1]
                and lo[i, 2] <= hi[j, 2]
                and lo[j, 2] <= hi[i, 2]
                and lo[i, 0] <= hi[j, 0]
            ):
                found.append((min(i, j), max(i, j)))
    out = np.empty((len(found), 2), np.int64)
    for k in range(len(found)):
        out[k, 0], out[k, 1] = found[k]
    if out.shape[0] > 1:  # sorted by (i, j), as np.unique sorts rows
        key = out[:, 0] * n + out[:, 1]
        out = out[np.argsort(key)]
    return out


@kernel
def _in_plane(cells: Any, normal: Any) -> Any:
    """``cells`` (k, 3) in the basis of the plane of ``normal`` (k, 2)
    (:func:`mmsqa.compiled.regions.plane_basis`), every product of three terms summed in order
    (numpy's ``cells @ basis`` is BLAS's: the last bits differ)."""
    u, v = plane_basis(normal)
    u0, u1, u2 = u[0], u[1], u[2]
    v0, v1, v2 = v[0], v[1], v[2]
    out = np.empty((cells.shape[0], 2))
    for k in range(cells.shape[0]):
        c0, c1, c2 = cells[k, 0], cells[k, 1], cells[k, 2]
        out[k, 0] = c0 * u0 + c1 * u1 + c2 * u2
        out[k, 1] = c0 * v0 + c1 * v1 + c2 * v2
    return out


@kernel
def pair_overlaps(
    pairs: Any, cells: Any, at: Any, normals: Any, cell: float, min_area: float, min_fraction: float
) -> Any:
    """Which candidate ``pairs`` (P, 2) of patches overlap in the plane of the first one
    (the overlap rule of :mod:`mmsqa.planes.match`, pair by pair): the cells of patch ``i`` are
    ``cells[at[i]:at[i + 1]]``, its plane's normal ``normals[i]``; the smaller patch's cells
    with one of the other's within 0.75 ``cell`` [m] count, their area (count x cell^2) must
    reach ``min_area`` [m^2] and their share of the smaller one ``min_fraction``
    (:func:`shared_cells`). Returns whether each pair overlaps. The pairs come sorted by their
    first patch, whose cells are projected once."""
    reach = 0.75 * cell
    out = np.zeros(pairs.shape[0], np.bool_)
    last = -1
    pa = np.empty((0, 2))
    for q in range(pairs.shape[0]):
        i, j = pairs[q, 0], pairs[q, 1]
        if i != last:
            pa = _in_plane(cells[at[i] : at[i + 1]], normals[i])
            last = i
        pb = _in_plane(cells[at[j] : at[j + 1]], normals[i])
        small, big = (pa, pb) if pa.shape[0] <= pb.shape[0] else (pb, pa)
        _, n, shared = shared_cells(small, big, reach)
        area, fraction = (shared * cell * cell, shared / small.shape[0]) if n > 0 else (0.0, 0.0)
        out[q] = area >= min_area and fraction >= min_fraction
    return out
