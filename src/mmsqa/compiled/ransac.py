"""The tries of a robust plane fit (:func:`mmsqa.planes.control.fit_plane_robust`), compiled: every
candidate plane through three points scored against all points in one loop, not three array
passes per try.

Numbers: the candidate's normal, its length and the test against the control point are summed
as numpy sums 3-vectors (in order); a point's distance to the candidate is too, where numpy's
matrix-vector product (BLAS) sums in blocks of its own: the distances may differ in the last
bit, which moves a point across the inlier threshold only if it lies within 1e-16 m of it.
The tries' points are numpy's ``Generator.choice`` of three, drawn from the generator's raw
stream in one pass (:func:`choose_triples`: the same triples; the choice's Python call per try
took four fifths of a fit).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["best_plane_try", "choose_triples"]

_U32 = np.uint64(0xFFFFFFFF)


@kernel
def _bounded(u32: Any, pos: int, top: int) -> tuple[Any, int]:
    """A number in [0, ``top``] from the 32-bit stream ``u32`` at ``pos``, and the position
    after it: numpy's ``random_bounded_uint64(bitgen, 0, top, 0, False)`` for ``top`` below
    2^32 (Lemire's multiply-shift with its rejection; nothing drawn for ``top`` 0), or -1
    where the stream ends first."""
    if top == 0:
        return 0, pos
    excl = np.uint64(top + 1)
    if pos >= u32.size:
        return -1, pos
    m = np.uint64(u32[pos]) * excl
    pos += 1
    left = m & _U32
    if left < excl:
        threshold = (_U32 - np.uint64(top)) % excl
        while left < threshold:
            if pos >= u32.size:
                return -1, pos
            m = np.uint64(u32[pos]) * excl
            pos += 1
            left = m & _U32
    return np.int64(m >> np.uint64(32)), pos


@kernel
def choose_triples(u32: Any, n: int, tries: int) -> tuple[Any, bool]:
    """``[rng.choice(n, 3, replace=False) for _ in range(tries)]`` of a fresh generator, from its
    32-bit stream ``u32`` (its raw 64-bit outputs, each as its low then its high half, as
    numpy's PCG64 hands them to its 32-bit draws): numpy's Floyd sampling (each j from n - 3
    to n - 1 draws in [0, j], and takes j where the draw was taken already), then its shuffle
    of the three (i from 2 down to 1 swaps with a draw in [0, i]). False where ``n`` is below 3
    or above 2^32, or the stream ends first (the caller draws them with numpy then)."""
    out = np.empty((tries, 3), np.int64)
    if n < 3 or n > 0xFFFFFFFF:
        return out, False
    pos = 0
    for k in range(tries):
        for slot in range(3):
            j = n - 3 + slot
            val, pos = _bounded(u32, pos, j)
            if val < 0:
                return out, False
            taken = False
            for q in range(slot):
                if out[k, q] == val:
                    taken = True
            out[k, slot] = j if taken else val
        for i in range(2, 0, -1):
            swap, pos = _bounded(u32, pos, i)
            if swap < 0:
                return out, False
            out[k, i], out[k, swap] = out[k, swap], out[k, i]
    return out, True


@kernel
def best_plane_try(
    xyz: Any, triples: Any, through: Any, reach: float, inlier: float, near: float
) -> Any:
    """The inlier mask of the best of the planes through the point ``triples`` (tries, 3):
    the most points within ``inlier`` [m]; with ``through`` (3,; NaN: none), only planes
    within ``reach`` of it, scored by their inliers within ``near`` of it along the plane."""
    n_pts = xyz.shape[0]
    best = np.zeros(n_pts, np.bool_)
    inl = np.zeros(n_pts, np.bool_)
    best_score = 0
    at_point = not np.isnan(through[0])
    for t in range(triples.shape[0]):
        a, b, c = triples[t, 0], triples[t, 1], triples[t, 2]
        u0, u1, u2 = xyz[b, 0] - xyz[a, 0], xyz[b, 1] - xyz[a, 1], xyz[b, 2] - xyz[a, 2]
        v0, v1, v2 = xyz[c, 0] - xyz[a, 0], xyz[c, 1] - xyz[a, 1], xyz[c, 2] - xyz[a, 2]
        n0, n1, n2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
        norm = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if norm < 1e-6:
            continue
        if at_point:
            d0, d1, d2 = through[0] - xyz[a, 0], through[1] - xyz[a, 1], through[2] - xyz[a, 2]
            if abs(d0 * n0 + d1 * n1 + d2 * n2) / norm > reach:
                continue
        e0, e1, e2 = n0 / norm, n1 / norm, n2 / norm
        score = 0
        for k in range(n_pts):
            w0, w1, w2 = xyz[k, 0] - xyz[a, 0], xyz[k, 1] - xyz[a, 1], xyz[k, 2] - xyz[a, 2]
            inside = abs(w0 * e0 + w1 * e1 + w2 * e2) < inlier
            inl[k] = inside
            if not inside:
                continue
            if at_point:
                r0, r1, r2 = xyz[k, 0] - through[0], xyz[k, 1] - through[1], xyz[k, 2] - through[2]
                h = r0 * e0 + r1 * e1 + r2 * e2
                g0, g1, g2 = r0 - h * e0, r1 - h * e1, r2 - h * e2
                if g0 * g0 + g1 * g1 + g2 * g2 < near * near:
                    score += 1
            else:
                score += 1
        if score > best_score:
            best[:] = inl
            best_score = score
    return best
