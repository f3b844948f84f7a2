"""The control locator's read side: the points near each control point, gathered as a read streams a file's chunks (the fit: :mod:`mmsqa.planes.control`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..compiled.cells import near_squares

__all__ = ["NearControl", "gather_near"]


@dataclass
class NearControl:
    """Lidar points of one file around one control point (for :mod:`mmsqa.planes.control`)."""

    xyz: list = field(default_factory=list)  #: local [m]
    t: list = field(default_factory=list)  #: [s]
    r: list = field(default_factory=list)  #: scanner vectors [m]
    intensity: list = field(default_factory=list)
    index: list = field(default_factory=list)

    def arrays(self) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        if not self.xyz:
            z = np.zeros((0, 3))
            return z, np.zeros(0), z, np.zeros(0), np.zeros(0, np.int64)
        return (
            np.concatenate(self.xyz),
            np.concatenate(self.t),
            np.concatenate(self.r),
            np.concatenate(self.intensity),
            np.concatenate(self.index),
        )


def gather_near(
    near: dict[int, NearControl],
    tree: Any,
    reach: float,
    local: NDArray,
    t: NDArray,
    r: NDArray | Callable[[NDArray[np.int64]], NDArray],
    intensity: NDArray,
    index: NDArray,
) -> None:
    """Add the points of one chunk within ``reach`` [m] of a control point (``tree``: a cKDTree
    of the control in the local frame) to ``near``, by control point. ``r``: the scanner
    vectors of the chunk's points, or a function that gives those of the points at the
    indices it is handed (the few near control)."""
    candidates = _near_control(np.asarray(tree.data), reach, local)
    dist, which = tree.query(local[candidates], distance_upper_bound=reach)
    found = np.isfinite(dist)
    hit, which = candidates[found], which[found]
    for c in np.unique(which):
        sel = hit[which == c]
        nc = near.setdefault(int(c), NearControl())
        nc.xyz.append(local[sel])
        nc.t.append(t[sel])
        nc.r.append(r(sel) if callable(r) else r[sel])
        nc.intensity.append(np.asarray(intensity[sel], np.float64))
        nc.index.append(index[sel])


def _near_control(control: NDArray, reach: float, local: NDArray) -> NDArray[np.int64]:
    """The indices of the points ``local`` in the squares of side ``reach`` around a control
    point's (its own and the eight beside it): all that can lie within ``reach`` of one, found
    on a grid over the chunk before the tree is asked about the few (a chunk holds a million
    points, a control point's reach a few hundred)."""

    if len(local) == 0 or len(control) == 0:
        return np.zeros(0, np.int64)
    near, gridded = near_squares(
        np.asarray(local, np.float64), np.asarray(control, np.float64), float(reach)
    )
    return near if gridded else np.arange(len(local))  # scattered points: the tree alone
