"""Points binned into integer cells: which cells a set of cell keys occupies (counted on the
dense grid where that is compact, else by a hash table), and the bounds of tall narrow arrays
column by column. Shared by the planes' cells (:mod:`mmsqa.planes.extract`), the swath separation's
(:mod:`mmsqa.qa.separation`) and the grid around the control (:mod:`mmsqa.planes.control`).
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from ..compiled.cells import unique_inverse

__all__ = ["column_min", "column_max", "occupied"]

_T = TypeVar("_T", bound=np.generic)


def column_min(a: NDArray[_T]) -> NDArray[_T]:
    """``a.min(axis=0)`` of a tall narrow array (N, k), column by column: the same numbers, at
    a twentieth of the time numpy's reduction over the long axis takes."""
    out: NDArray[_T] = np.array([a[:, k].min() for k in range(a.shape[1])], dtype=a.dtype)
    return out


def column_max(a: NDArray[_T]) -> NDArray[_T]:
    """``a.max(axis=0)``, as :func:`column_min`."""
    out: NDArray[_T] = np.array([a[:, k].max() for k in range(a.shape[1])], dtype=a.dtype)
    return out


def occupied(flat: NDArray[np.int64], size: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``np.unique(flat, return_inverse=True)`` of cell keys below ``size``: by counting on the
    dense grid where it is not much larger than the points (no sort), else by a hash table
    (:func:`mmsqa.compiled.cells.unique_inverse`)."""
    if size > 8 * flat.size + 65536:
        return unique_inverse(np.ascontiguousarray(flat, np.int64))
    taken = np.bincount(flat, minlength=size) > 0
    ukeys = np.flatnonzero(taken)
    rank = np.cumsum(taken) - 1
    return ukeys, rank[flat]
