"""The CRS -> local frame polynomial of :meth:`mmsqa.core.frames.PointCrs.to_local`, evaluated point
by point: what building the (20, N) design of monomials (:func:`mmsqa.core.frames._cubic_design`)
and three vector-matrix products did, in one pass, with no array of monomials and no fresh
array of results. The monomials are those of the design; they are summed in four partial sums
(the terms without ``w``, then ``w`` times the sum of those with it), where BLAS sums them in an
order of its own: the coordinates differ from the products' in the last bits (1e-13 m on a
town's coordinates; the fit itself is held to 1e-7 m).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["cubic_local"]


@kernel
def cubic_local(x: Any, y: Any, z: Any, centre: Any, half: Any, coef: Any, out: Any) -> None:
    """Into ``out`` (N, 3): ``coef`` (20, 3) times the monomials ``u^a v^b`` (``a + b <= 3``),
    each times 1 and ``w``, of every point's ``u, v, w = ((x, y, z) - centre) / half``."""
    n = x.size
    c = np.ascontiguousarray(coef.T)  # (3, 20): each output's coefficients side by side
    for i in range(n):
        u = (x[i] - centre[0]) / half[0]
        v = (y[i] - centre[1]) / half[1]
        w = (z[i] - centre[2]) / half[2]
        uu, uv, vv = u * u, u * v, v * v
        uuu, uuv, uvv, vvv = uu * u, uu * v, vv * u, vv * v
        for j in range(3):
            a = c[j]
            # four partial sums side by side, not one chain of twenty additions
            p = a[0] + a[1] * u + a[2] * v + a[3] * uu + a[4] * uv
            q = a[5] * vv + a[6] * uuu + a[7] * uuv + a[8] * uvv + a[9] * vvv
            r = a[10] + a[11] * u + a[12] * v + a[13] * uu + a[14] * uv
            s = a[15] * vv + a[16] * uuu + a[17] * uuv + a[18] * uvv + a[19] * vvv
            out[i, j] = (p + q) + w * (r + s)
