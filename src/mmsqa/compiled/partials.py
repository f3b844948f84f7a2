"""The adjustment's derivatives point by point (:func:`mmsqa.georeference.georeference_partials`):
the products of three factors that ``numpy.einsum`` evaluates one index at a time, in its order
of operations (the same numbers, to the bit: tested)."""

from __future__ import annotations

from typing import Any

from . import kernel

__all__ = ["turned_derivatives"]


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
