"""The point times binned as a read streams them, for the laser-on intervals (a gap in the times
longer than the laser gap ends one), and the passes of a stream told apart by those intervals."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.las import LasSource
from ..runtime.progress import progress

if TYPE_CHECKING:
    from ..project.mission import Mission

__all__ = [
    "KnownPasses",
    "StreamPasses",
    "TimeBins",
    "laser_on_intervals",
    "pass_of",
]


class TimeBins:
    """The earliest and latest point time [s] in every bin, a quarter of the laser gap wide,
    of the trajectory's span (inf and -inf where no point falls): what the laser-on intervals
    are found from. Streamed chunk by chunk and file by file; the bins of two readers merge by
    their minimum and maximum, the same numbers in any order."""

    def __init__(self, t0: float, laser_gap: float, nbins: int) -> None:
        self.t0, self.laser_gap = t0, laser_gap
        self.lo = np.full(nbins, np.inf)
        self.hi = np.full(nbins, -np.inf)

    @classmethod
    def of(cls, mission: Mission, laser_gap: float) -> TimeBins:
        """Empty bins over ``mission``'s trajectory (an error where it has none)."""
        t0, t1 = mission.require_trajectory("the segmentation").span
        return cls(t0, laser_gap, int(np.ceil((t1 - t0) / (laser_gap / 4.0))) + 1)

    def add(self, t: NDArray[np.float64]) -> None:
        """Times [s] inside the trajectory's span (checked by the reader)."""
        b = ((t - self.t0) / (self.laser_gap / 4.0)).astype(np.int64)
        np.minimum.at(self.lo, b, t)
        np.maximum.at(self.hi, b, t)

    def merged(self, other: TimeBins) -> TimeBins:
        out = TimeBins(self.t0, self.laser_gap, 0)
        out.lo, out.hi = np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi)
        return out

    @property
    def span(self) -> tuple[float, float] | None:
        """The earliest and latest time binned; None if none was."""
        used = np.isfinite(self.lo)
        return (float(self.lo[used].min()), float(self.hi[used].max())) if used.any() else None

    def intervals(self, where: str | Path | None) -> list[tuple[float, float]]:
        """Runs of bins whose gaps are at most the laser gap, as (start, end) [s]; an error
        naming ``where`` (the project) when no point was binned."""
        used = np.flatnonzero(np.isfinite(self.lo))
        if used.size == 0:
            raise InputError(
                where, "the point clouds hold no points", "Check the [[sensors]] files"
            )
        lo, hi = self.lo, self.hi
        intervals = []
        start, last = lo[used[0]], hi[used[0]]
        for b in used[1:]:
            if lo[b] - last > self.laser_gap:
                intervals.append((float(start), float(last)))
                start = lo[b]
            last = hi[b]
        intervals.append((float(start), float(last)))
        return intervals


class StreamPasses:
    """A file's own passes as its point times stream by: a new one wherever consecutive times
    lie more than the laser gap apart (forward, or back: a file that holds one pass after
    another out of time order). Within one of them every step is within the gap, so it lies in
    one laser-on interval of the mission; the intervals' passes are these, joined where another
    file fills a gap (:func:`mmsqa.planes.stage.scan_mission` checks)."""

    def __init__(self, laser_gap: float) -> None:
        self.laser_gap = laser_gap
        self.last = np.nan  # the time before the next chunk's first
        self.starts: list[float] = []  #: [s] the earliest time of each pass (1-based by order)

    def of(self, t: NDArray[np.float64]) -> NDArray[np.int64]:
        """The pass (1, 2, ...) of each time of the next chunk."""
        if t.size == 0:
            return np.zeros(0, np.int64)
        step = np.diff(t, prepend=t[0] if np.isnan(self.last) else self.last)
        new = np.abs(step) > self.laser_gap
        if np.isnan(self.last):
            new[0] = True
        ids = len(self.starts) + np.cumsum(new)
        for k in np.flatnonzero(new):
            self.starts.append(float(t[k]))
        # the earliest time of each pass seen in this chunk (a pass may step back in time)
        first = int(ids[0])
        for j in range(first, int(ids[-1]) + 1):
            at = ids == j
            self.starts[j - 1] = min(self.starts[j - 1], float(t[at].min()))
        self.last = float(t[-1])
        return ids.astype(np.int64)


class KnownPasses:
    """The passes of a read where the laser-on intervals are known: the interval of each point
    (:func:`pass_of`; none known: every point's pass is 0)."""

    def __init__(self, intervals: Sequence[tuple[float, float]]) -> None:
        self.intervals = intervals

    def of(self, t: NDArray[np.float64]) -> NDArray[np.int64]:
        return pass_of(self.intervals, t)


def laser_on_intervals(mission: Mission, laser_gap: float) -> list[tuple[float, float]]:
    """Laser-on intervals from the point times of every file (streamed, order-independent).

    Times are binned at a quarter of ``laser_gap`` (:class:`TimeBins`); each bin keeps its
    earliest and latest time, so the interval ends are exact. Runs of bins whose gaps are at
    most ``laser_gap`` form one interval. A run finds them in the planes stage's read of the
    points (:func:`mmsqa.planes.stage.scan_mission`); this reads the times alone (the segment
    command, a hand-edited segments file).
    """
    bins = TimeBins.of(mission, laser_gap)  # the trajectory is needed: said before any read
    for path in progress(mission.paths(), desc="laser-on intervals", unit="file"):
        with LasSource.open(path, only=("gps_time",)) as src:
            src.require_gps_time()
            for pts in src.chunks():
                t = mission.point_times(src, np.asarray(pts.gps_time))
                mission.local_trajectory.check_times(t, path)
                bins.add(t)
    return bins.intervals(mission.path)


def pass_of(intervals: Sequence[tuple[float, float]], t: NDArray[np.float64]) -> NDArray[np.int64]:
    """The laser-on interval (1-based) of each time ``t`` [s]; 0 outside every interval."""
    if not intervals:
        return np.zeros(len(t), np.int64)
    start = np.array([a for a, _ in intervals])
    end = np.array([b for _, b in intervals])
    k = np.searchsorted(start, t, side="right") - 1
    inside = (k >= 0) & (t <= end[np.clip(k, 0, None)])
    return np.where(inside, k + 1, 0)
