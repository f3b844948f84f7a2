"""A LAS chunk's coordinates as laspy scales them (``X * scale + offset`` per axis), the three
axes in one pass into one (N, 3) array (:func:`mmsqa.io.las.xyz_of`), and apply's shifted
integers with the coordinates they scale to (the same numbers as the numpy steps)."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["scaled_xyz", "shifted_integers"]


@kernel
def scaled_xyz(x: Any, y: Any, z: Any, scales: Any, offsets: Any) -> Any:
    """(N, 3): the stored integers ``x``, ``y``, ``z`` (N,) times ``scales`` (3,) plus
    ``offsets`` (3,)."""
    out = np.empty((x.size, 3))
    for k in range(x.size):
        out[k, 0] = x[k] * scales[0] + offsets[0]
        out[k, 1] = y[k] * scales[1] + offsets[1]
        out[k, 2] = z[k] * scales[2] + offsets[2]
    return out


@kernel
def shifted_integers(
    raw: Any, d: Any, scale: float, offset: float, stored: Any, scaled: Any
) -> None:
    """The stored integers ``raw`` (N,) moved by ``d`` (N,) [CRS units] on the grid of
    ``scale``: ``round(raw + d / scale)`` (half to even, as np.round) into ``stored`` (N,),
    and the coordinate each gives, ``stored * scale + offset``, into ``scaled`` (N,)."""
    for k in range(raw.size):
        v = np.int64(np.round(np.int64(raw[k]) + d[k] / scale))
        stored[k] = v
        scaled[k] = v * scale + offset
