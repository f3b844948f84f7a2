"""Points into cells: the distinct cell keys of a chunk and every point's cell, the sums of the
points per cell, a chunk's keys on the swath separation's grid (and the few per-point sums the
plane extraction and apply take of whole arrays: column sums, row lengths). What :func:`numpy.unique` (a
sort of every key), :func:`numpy.bincount` (one pass per sum) and the grid's array steps did,
in one pass each, with the same numbers: the sums are added point by point in the points'
order, as ``bincount`` adds them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = [
    "unique_inverse",
    "chunk_cells",
    "add_parts",
    "rehash",
    "binned_sums",
    "grid_keys",
    "cell_keys",
    "grouped_order",
    "column_sums",
    "row_norms",
    "near_squares",
    "tile_keys",
]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing: the key times 2^64 / phi


@kernel
def _shift(table: Any) -> Any:
    """64 minus the bits of a slot of ``table`` (a power of two slots): a key's hash is its
    product with ``_GOLDEN`` shifted right by this."""
    bits = 0
    while (1 << bits) < table.size:
        bits += 1
    return np.uint64(64 - bits)


@kernel
def _slot(key: Any, table: Any, ids: Any, shift: Any) -> Any:
    """The slot of ``key`` in the hash ``table`` (a power of two slots: -1 or an index into
    ``ids``, the distinct keys; ``shift``: :func:`_shift`): where it is, else the free slot
    where it goes."""
    mask = np.int64(table.size - 1)
    slot = np.int64((np.uint64(key) * _GOLDEN) >> shift)
    while table[slot] >= 0 and ids[table[slot]] != key:  # taken by another key: the next one
        slot = (slot + np.int64(1)) & mask
    return slot


@kernel
def unique_inverse(keys: Any) -> tuple[Any, Any]:
    """``numpy.unique(keys, return_inverse=True)`` of int64 keys: by a hash table of the
    distinct keys (most points fall in the cell of the point before: that is asked first),
    then a sort of the distinct keys alone."""
    n = keys.size
    size = 1
    while size < 2 * n:
        size *= 2
    table = np.full(max(size, 2), -1, np.int64)  # slot -> index among the distinct keys
    shift = _shift(table)
    distinct = np.empty(n, np.int64)
    inv = np.empty(n, np.int64)
    m = 0
    last_key, last = np.int64(0), -1
    for k in range(n):
        key = keys[k]
        if last >= 0 and key == last_key:
            inv[k] = last
            continue
        slot = _slot(key, table, distinct, shift)
        j = table[slot]
        if j < 0:
            table[slot] = m
            distinct[m] = key
            j = m
            m += 1
        inv[k] = j
        last_key, last = key, j
    order = np.argsort(distinct[:m])
    rank = np.empty(m, np.int64)
    for r in range(m):
        rank[order[r]] = r
    for k in range(n):
        inv[k] = rank[inv[k]]
    return distinct[:m][order], inv


@kernel
def _add_point(cnt: Any, s: Any, ss: Any, c: int, x: float, y: float, z: float) -> None:
    """One point ``x, y, z`` added to cell ``c``'s count, sums and sums of products (xx, xy,
    xz, yy, yz, zz), in that order (what :func:`binned_sums` and :func:`chunk_cells` add)."""
    cnt[c] += 1.0
    s[c, 0] += x
    s[c, 1] += y
    s[c, 2] += z
    ss[c, 0] += x * x
    ss[c, 1] += x * y
    ss[c, 2] += x * z
    ss[c, 3] += y * y
    ss[c, 4] += y * z
    ss[c, 5] += z * z


@kernel
def chunk_cells(
    keys: Any,
    rel: Any,
    start: int,
    t: int,
    table: Any,
    ids: Any,
    m: int,
    stamp: Any,
    local: Any,
    touched: Any,
    chunk: int,
    pc: Any,
    ps: Any,
    pss: Any,
) -> tuple[int, int, int]:
    """A chunk's points (their cells' ``keys`` and positions ``rel`` (N, 3) in them) from point
    ``start`` on, among the distinct keys of the chunks before, by a hash table kept from chunk
    to chunk (:class:`mmsqa.qa.cells._Sums`): ``table`` (a power of two slots, at most half
    of them taken: -1 or an id), ``ids`` (each id's key; ``m`` of them so far), and per id the
    ``chunk`` that last touched it (``stamp``) and its index among that chunk's cells
    (``local``; ``touched`` holds their ids, ``t`` of them so far). By that index, the chunk's
    own count ``pc``, sums ``ps`` and sums of products ``pss`` (xx, xy, xz, yy, yz, zz) of its
    points, added point by point in their order (:func:`binned_sums`). Returns ``t``, ``m``
    and the points done: all of them, unless ``ids`` or the chunk's sums ran out of room (the
    caller grows the arrays, :func:`rehash`, and goes on from there)."""
    n = keys.size
    shift = _shift(table)
    last_key, c = np.int64(0), -1
    for k in range(start, n):
        key = keys[k]
        if c < 0 or key != last_key:  # most points fall in the cell of the point before
            slot = _slot(key, table, ids, shift)
            j = table[slot]
            if j < 0:
                if m == ids.size:  # no room for another cell
                    return t, m, k
                table[slot] = m
                ids[m] = key
                j = m
                m += 1
            if stamp[j] != chunk:  # the chunk's first point in the cell
                if t == pc.size:  # no room for another of the chunk's cells
                    return t, m, k
                stamp[j] = chunk
                local[j] = t
                touched[t] = j
                pc[t] = 0.0
                ps[t, :] = 0.0
                pss[t, :] = 0.0
                t += 1
            last_key, c = key, local[j]
        _add_point(pc, ps, pss, c, rel[k, 0], rel[k, 1], rel[k, 2])
    return t, m, n


@kernel
def add_parts(touched: Any, t: int, pc: Any, ps: Any, pss: Any, cnt: Any, s: Any, ss: Any) -> None:
    """The chunk's sums of its ``t`` cells (:func:`chunk_cells`) added to the cells' sums so far:
    old + part, one addition each."""
    for i in range(t):
        j = touched[i]
        cnt[j] += pc[i]
        for a in range(3):
            s[j, a] += ps[i, a]
        for a in range(6):
            ss[j, a] += pss[i, a]


@kernel
def rehash(ids: Any, m: int, table: Any) -> None:
    """The hash ``table`` (all -1, a power of two slots) of the first ``m`` ``ids`` (distinct
    keys), as :func:`chunk_cells` finds them."""
    shift = _shift(table)
    for j in range(m):
        table[_slot(ids[j], table, ids, shift)] = j


@kernel
def binned_sums(inv: Any, m: int, p: Any, origin: Any) -> tuple[Any, Any, Any]:
    """Per cell of ``m``: the count, the sums (m, 3) and the sums of products (m, 6; xx, xy,
    xz, yy, yz, zz) of the points ``p - origin`` (N, 3) whose cells ``inv`` gives."""
    cnt = np.zeros(m)
    s = np.zeros((m, 3))
    ss = np.zeros((m, 6))
    for k in range(inv.size):
        c = inv[k]
        _add_point(cnt, s, ss, c, p[k, 0] - origin[0], p[k, 1] - origin[1], p[k, 2] - origin[2])
    return cnt, s, ss


@kernel
def grid_keys(xyz: Any, origin: Any, cell: float, size: Any, pack: int) -> tuple[Any, Any]:
    """Every point's cell on the grid of ``cell`` [m] from ``origin`` (clipped to ``size``
    cells along each axis), as one key ``(i pack + j) pack + k``, and the point relative to
    its cell's corner [m]."""
    n = xyz.shape[0]
    keys = np.empty(n, np.int64)
    rel = np.empty((n, 3))
    for k in range(n):
        key = 0
        for a in range(3):
            d = xyz[k, a] - origin[a]
            i = int(np.floor(d / cell))
            if i < 0:
                i = 0
            elif i > size[a] - 1:
                i = size[a] - 1
            rel[k, a] = d - i * cell
            key = key * pack + i
        keys[k] = key
    return keys, rel


@kernel
def cell_keys(xyz: Any, origin: Any, size: float) -> tuple[Any, Any]:
    """The flat key of every point's cubic cell of ``size`` on a grid from ``origin`` padded by
    one cell on each side, and the grid's size ``dims`` (3,): what
    ``k = floor((xyz - origin) / size)``, ``dims = k.max(axis=0) + 3`` and
    ``(k0 + 1) dims1 dims2 + (k1 + 1) dims2 + (k2 + 1)`` give (the same operations)."""
    n = xyz.shape[0]
    dims = np.zeros(3, np.int64)
    for i in range(n):
        for j in range(3):
            k = np.int64(np.floor((xyz[i, j] - origin[j]) / size))
            if i == 0 or k > dims[j]:
                dims[j] = k
    dims += 3
    flat = np.empty(n, np.int64)
    for i in range(n):
        k0 = np.int64(np.floor((xyz[i, 0] - origin[0]) / size))
        k1 = np.int64(np.floor((xyz[i, 1] - origin[1]) / size))
        k2 = np.int64(np.floor((xyz[i, 2] - origin[2]) / size))
        flat[i] = (k0 + 1) * dims[1] * dims[2] + (k1 + 1) * dims[2] + (k2 + 1)
    return flat, dims


@kernel
def grouped_order(group: Any, count: int) -> tuple[Any, Any]:
    """The points ordered by ``group`` (values -1 .. count - 1), in their order within a group
    (``argsort(group, kind="stable")``, by counting), and where each group 0 .. count - 1
    starts in that order and where the last ends (``count + 1``; the -1s come first)."""
    first = np.zeros(count + 2, np.int64)  # first[g + 1]: where group g starts (g = -1 ...)
    for g in group:
        first[g + 2] += 1
    for g in range(1, count + 2):
        first[g] += first[g - 1]
    order = np.empty(group.size, np.int64)
    at = first[:-1].copy()
    for i in range(group.size):
        g = group[i] + 1
        order[at[g]] = i
        at[g] += 1
    return order, first[1:]


@kernel
def column_sums(a: Any) -> Any:
    """``a.sum(axis=0)`` of an (N, 3) array: row by row, in order, as numpy adds along the
    long axis of a C-ordered array (its inner loop runs over the three columns)."""
    s0 = s1 = s2 = 0.0
    for i in range(a.shape[0]):
        s0 += a[i, 0]
        s1 += a[i, 1]
        s2 += a[i, 2]
    out = np.empty(3)
    out[0], out[1], out[2] = s0, s1, s2
    return out


@kernel
def row_norms(a: Any) -> Any:
    """``np.linalg.norm(a, axis=1)`` of an (N, 3) array: each row's squares added in order, as
    numpy adds three numbers."""
    out = np.empty(a.shape[0])
    for i in range(a.shape[0]):
        out[i] = np.sqrt(a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2])
    return out


@kernel
def near_squares(local: Any, control: Any, reach: float) -> Any:
    """The indices of the points ``local`` (N, 3), in order, that lie in the square of side
    ``reach`` of a ``control`` point (C, 3) or in one of the eight beside it, on the grid of
    :func:`mmsqa.planes.near._near_control` (``floor(x / reach)``), in two passes over the points
    and no array of them; with True, or False where that grid would be larger than
    ``4 N + 65536`` squares (scattered points: no indices then)."""
    n = local.shape[0]
    lo0, lo1, hi0, hi1 = 0, 0, 0, 0
    for k in range(n):
        i, j = int(np.floor(local[k, 0] / reach)), int(np.floor(local[k, 1] / reach))
        if k == 0 or i < lo0:
            lo0 = i
        if k == 0 or j < lo1:
            lo1 = j
        if k == 0 or i > hi0:
            hi0 = i
        if k == 0 or j > hi1:
            hi1 = j
    s0, s1 = hi0 - lo0 + 1, hi1 - lo1 + 1
    if s0 * s1 > 4 * n + 65536:
        return np.zeros(0, np.int64), False
    marked = np.zeros((s0, s1), np.bool_)
    for c in range(control.shape[0]):
        c0 = int(np.floor(control[c, 0] / reach)) - lo0
        c1 = int(np.floor(control[c, 1] / reach)) - lo1
        a0, b0, a1, b1 = max(c0 - 1, 0), min(c0 + 2, s0), max(c1 - 1, 0), min(c1 + 2, s1)
        for i in range(a0, b0):
            for j in range(a1, b1):
                marked[i, j] = True
    out = np.empty(n, np.int64)
    m = 0
    for k in range(n):
        i, j = int(np.floor(local[k, 0] / reach)) - lo0, int(np.floor(local[k, 1] / reach)) - lo1
        if marked[i, j]:
            out[m] = k
            m += 1
    return out[:m], True


@kernel
def tile_keys(xyz: Any, size: float, stride: int) -> Any:
    """The key of every point's square tile of ``size``: ``i stride + j`` with ``i, j`` its
    ``floor(x / size)``, ``floor(y / size)`` (the extraction's tiles; the same operations)."""
    out = np.empty(xyz.shape[0], np.int64)
    for k in range(xyz.shape[0]):
        i = np.int64(np.floor(xyz[k, 0] / size))
        j = np.int64(np.floor(xyz[k, 1] / size))
        out[k] = i * stride + j
    return out
