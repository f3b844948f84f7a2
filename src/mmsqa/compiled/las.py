"""A LAS chunk's coordinates as laspy scales them (``X * scale + offset`` per axis), the three
axes in one pass into one (N, 3) array (:func:`mmsqa.io.las.xyz_of`; the same numbers)."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernel

__all__ = ["scaled_xyz"]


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
