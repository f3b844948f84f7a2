"""Trajectory corrections as quadratic B-splines with their knots at the segment boundaries.

Within one laser-on interval the correction is quadratic in time on every segment (offset, drift,
acceleration) and has equal value and equal slope at every boundary between segments: that is
exactly the space of quadratic B-splines with a simple knot at every boundary (section 4 of
DESIGN.md), so the continuity needs no constraint equations. Each laser-on interval has its own
spline: across a laser-off gap nothing ties the corrections together.

An interval with ``k`` segments has ``k + 2`` basis functions; at any time three of them are
non-zero. Every basis function (a *coefficient*) carries one value per axis (east, north, up for
position [m]; rotations about east, north, up for attitude [rad]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import BSpline

from ..segmentation.segments import Segmentation

__all__ = ["TrajectorySpline", "DEGREE"]

DEGREE = 2


@dataclass(frozen=True)
class TrajectorySpline:
    """The basis of the trajectory corrections over all laser-on intervals."""

    intervals: tuple[tuple[float, float], ...]  #: (start, end) [s]
    knots: tuple[NDArray[np.float64], ...]  #: per interval, the full knot vector [s]
    first: NDArray[np.int64]  #: index of each interval's first coefficient; last entry = total

    @classmethod
    def from_segmentation(cls, seg: Segmentation) -> TrajectorySpline:
        knots, first = [], [0]
        for k, (a, b) in enumerate(seg.intervals, start=1):
            inner = [s.start for s in seg.segments if s.interval == k and s.start > a]
            t = np.concatenate([[a] * (DEGREE + 1), inner, [b] * (DEGREE + 1)])
            knots.append(t)
            first.append(first[-1] + len(t) - DEGREE - 1)
        return cls(tuple(seg.intervals), tuple(knots), np.array(first))

    @property
    def size(self) -> int:
        """Number of coefficients (per axis)."""
        return int(self.first[-1])

    def interval_of(self, t: ArrayLike) -> NDArray[np.int64]:
        """0-based interval of each time; -1 outside every interval."""
        t = np.asarray(t, dtype=np.float64)
        starts = np.array([a for a, _ in self.intervals])
        ends = np.array([b for _, b in self.intervals])
        i = np.searchsorted(starts, t, side="right") - 1
        ok = (i >= 0) & (t <= ends[np.clip(i, 0, None)])
        return np.where(ok, i, -1)

    def basis(self, t: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """For each time, the indices (M, 3) of its three non-zero coefficients and their weights
        (M, 3). Times outside every interval raise ``ValueError``."""
        t = np.asarray(t, dtype=np.float64)
        which = self.interval_of(t)
        if (which < 0).any():
            bad = t[which < 0]
            raise ValueError(
                f"{bad.size} times outside the laser-on intervals (first {bad[0]:.3f} s)"
            )
        cols = np.zeros((t.size, DEGREE + 1), np.int64)
        vals = np.zeros((t.size, DEGREE + 1))
        for k in np.unique(which):
            sel = np.flatnonzero(which == k)
            knots = self.knots[k]
            a, b = self.intervals[k]
            tk = np.clip(t[sel], a, b)
            # the knot span of each time: the last span for the interval's end
            span = np.clip(
                np.searchsorted(knots, tk, side="right") - 1, DEGREE, len(knots) - DEGREE - 2
            )
            dm = BSpline.design_matrix(tk, knots, DEGREE).tocsr()
            base = span - DEGREE
            for j in range(DEGREE + 1):
                cols[sel, j] = self.first[k] + base + j
                vals[sel, j] = np.asarray(dm[np.arange(sel.size), base + j]).ravel()
        return cols, vals

    def evaluate(self, coef: NDArray[np.float64], t: ArrayLike) -> NDArray[np.float64]:
        """Correction (M, axes) at times ``t`` from coefficients (size, axes)."""
        cols, vals = self.basis(t)
        return np.einsum("mj,mja->ma", vals, coef[cols])

    def support_knots(self, j: int) -> NDArray[np.float64]:
        """The inner knots of coefficient ``j``'s support; their mean is its Greville abscissa."""
        k = self.interval_of_coefficient(j)
        local = j - self.first[k]
        return self.knots[k][local + 1 : local + DEGREE + 1]

    def support(self, j: int) -> tuple[float, float]:
        """The time span [s] over which coefficient ``j``'s basis function is not zero."""
        k = self.interval_of_coefficient(j)
        local = j - int(self.first[k])
        return float(self.knots[k][local]), float(self.knots[k][local + DEGREE + 1])

    def interval_of_coefficient(self, j: int) -> int:
        return int(np.searchsorted(self.first, j, side="right") - 1)
