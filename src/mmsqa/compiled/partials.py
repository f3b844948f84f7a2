"""The adjustment's derivatives point by point (:func:`mmsqa.core.georeference.georeference_partials`):
the products of three factors that ``numpy.einsum`` evaluates one index at a time, in its order
of operations (the same numbers, to the bit: tested)."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["turned_derivatives", "mean_columns"]


@kernel
def turned_derivatives(rot: Any, d: Any, v: Any, out: Any) -> None:
    """``einsum("nij,kjl,nl->nik", rot, d, v)`` into ``out`` (N, 3, 3): the rotations ``rot``
    (N, 3, 3) times the derivatives ``d`` (3, 3, 3) of a rotation by each of its angles, applied
    to the vectors ``v`` (N, 3); each element summed over j, then l, as einsum sums it."""
    for n in range(rot.shape[0]):
        for i in range(3):
            for k in range(3):
                acc = 0.0
                for j in range(3):
                    for m in range(3):
                        acc += rot[n, i, j] * d[k, j, m] * v[n, m]
                out[n, i, k] = acc


@kernel
def mean_columns(inv: Any, jac: Any, size: int) -> Any:
    """The derivatives of a mean of ``m`` points by each of ``size`` parameters: (3, size),
    from every point's parameter index ``inv`` (m, K) and derivatives ``jac`` (m, 3, K),
    ``np.add.at(out, (slice(None), inv[:, k]), jac[:, :, k].T / m)`` for k = 0, 1, ... in turn
    (each element's terms added in that order, the points' in theirs: add.at's numbers)."""
    m = inv.shape[0]
    out = np.zeros((3, size))
    for k in range(inv.shape[1]):
        for p in range(m):
            c = inv[p, k]
            for a in range(3):
                out[a, c] += jac[p, a, k] / m
    return out
