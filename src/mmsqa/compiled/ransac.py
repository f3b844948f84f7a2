"""The tries of a robust plane fit (:func:`mmsqa.control.fit_plane_robust`), compiled: every
candidate plane through three points scored against all points in one loop, not three array
passes per try.

Numbers: the candidate's normal, its length and the test against the control point are summed
as numpy sums 3-vectors (in order); a point's distance to the candidate is too, where numpy's
matrix-vector product (BLAS) sums in blocks of its own: the distances may differ in the last
bit, which moves a point across the inlier threshold only if it lies within 1e-16 m of it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["best_plane_try"]


@kernel
def best_plane_try(xyz: Any, triples: Any, through: Any, reach: float, inlier: float,
                   near: float) -> Any:  # fmt: skip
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
