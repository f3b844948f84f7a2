"""Trajectory segmentation by position accuracy (section 3.2, Figures 2 and 3 of the paper).

1. **Laser-on intervals** come from the point times: a gap longer than ``laser_gap`` ends one.
2. Each interval is **split where the total position RMS jumps**: walking along the interval, a
   segment ends where the RMS departs from its value at the segment's start by more than
   ``rms_jump`` *and* by more than ``rms_jump_relative`` of that value.
3. Segments shorter than ``min_duration`` are merged into the neighbour whose RMS is closest on a
   log scale (shortest first), so a clear jump keeps its boundary while a gradual rise does not
   cut the trajectory into slivers.
4. Each boundary is then moved, within the minimum-duration limits, to where it best separates the
   RMS levels on its two sides (least squares on log RMS): the boundary of a GNSS outage lands on
   the jump, not on the first threshold crossing of a slope next to it.
5. Next to every jump, a long segment is cut ``poor_max_duration`` from it (a *shoulder*): the
   trajectory error starts to change at the jump, and a short quadratic piece can bend with it.
6. Segments of poor GNSS (mean RMS above ``poor_rms``, or above ``poor_ratio`` times the
   mission's good level: the median RMS over the laser-on time) are split evenly into parts no
   longer than ``poor_max_duration``, so that the corrections can follow an error that changes
   quickly (a 30 cm outage over 12 s, a 6 cm multipath bump over 6 s: where a long piece cannot
   follow it, what it leaves goes into the calibration, and the covariance, which takes the model
   for exact, does not see it: docs/precision.md); other segments longer than ``max_duration``
   are split evenly, at the split points that leave the most control in every part. No segment
   is shorter than ``shortest``.
7. Segments with no control and fewer than ``min_ties`` tie planes are flagged: the adjustment can
   determine their corrections only through the continuity with their neighbours.

All times are trajectory seconds; RMS in metres.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..core.trajectory import TrajectoryAccuracy
from .bins import laser_on_intervals
from .settings import SegmentConfig

if TYPE_CHECKING:
    from ..project.mission import Mission

__all__ = [
    "Segment",
    "Segmentation",
    "control_times",
    "split_interval",
    "segment_mission",
    "control_in_reach",
    "availability",
    "describe_segments",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Segment:
    interval: int  #: 1-based number of the laser-on interval
    start: float  #: [s]
    end: float  #: [s]

    @property
    def duration(self) -> float:
        return self.end - self.start


@dataclass(frozen=True)
class Segmentation:
    """Laser-on intervals and the segments that tile each of them."""

    intervals: tuple[tuple[float, float], ...]  #: (start, end) [s] of each laser-on interval
    segments: tuple[Segment, ...]
    #: times [s] at which some control point is within reach, for the figure's control strip
    control_available: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))


# --- laser-on intervals ------------------------------------------------------------------------


# --- control availability ----------------------------------------------------------------------


def control_times(mission: Mission, radius: float, step: float = 0.1) -> list[NDArray[np.float64]]:
    """For each control point, the trajectory times [s] at which the vehicle is within ``radius``.

    Sampled every ``step`` seconds; control and check points alike are located (only control
    counts for the segments, see :func:`segment_mission`).
    """
    control = mission.control
    if control is None or len(control) == 0:
        return []
    traj = mission.local_trajectory
    t = np.arange(traj.span[0], traj.span[1], step)
    pos = traj.pose_at(t).position
    out = []
    for p in mission.control_local():
        near = np.linalg.norm(pos[:, :2] - p[:2], axis=1) < radius
        out.append(t[near])
    return out


# --- splitting ---------------------------------------------------------------------------------


def _jump_boundaries(t: NDArray, rms: NDArray, cfg: SegmentConfig) -> list[float]:
    """Greedy step detection: a boundary where the RMS leaves its segment's starting value."""
    cuts = []
    ref = rms[0]
    for k in range(1, t.size):
        change = abs(rms[k] - ref)
        if change > cfg.rms_jump and change > cfg.rms_jump_relative * ref:
            # the boundary lies where the RMS crossed the threshold, between samples k-1 and k
            level = ref + np.sign(rms[k] - ref) * max(cfg.rms_jump, cfg.rms_jump_relative * ref)
            a, b = rms[k - 1], rms[k]
            f = 0.0 if b == a else np.clip((level - a) / (b - a), 0.0, 1.0)
            cuts.append(float(t[k - 1] + f * (t[k] - t[k - 1])))
            ref = rms[k]
    return cuts


def _merge_short(edges: list[float], level: list[float], min_duration: float) -> list[float]:
    """Merge segments shorter than ``min_duration`` into their most similar neighbour."""
    edges, level = list(edges), list(level)
    while len(edges) > 2:
        dur = np.diff(edges)
        k = int(np.argmin(dur))
        if dur[k] >= min_duration:
            break
        n = len(dur)
        if k == 0:
            j = 1
        elif k == n - 1:
            j = k - 1
        else:
            # closest on a log scale: 6 cm is nearer 10 cm than 2.6 cm
            d_prev = abs(np.log(level[k - 1] / level[k]))
            d_next = abs(np.log(level[k + 1] / level[k]))
            j = k - 1 if d_prev <= d_next else k + 1
        lo, hi = min(j, k), max(j, k)
        w = (dur[lo] * level[lo] + dur[hi] * level[hi]) / (dur[lo] + dur[hi])
        del edges[hi]  # the boundary between segments lo and hi
        level[lo] = w
        del level[hi]
    return edges


def _refine(
    edges: list[float], accuracy: TrajectoryAccuracy, min_duration: float, step: float = 0.05
) -> list[float]:
    """Move each inner boundary, within the minimum-duration limits, to where it best separates
    the RMS levels of its two segments (least squares on log RMS)."""
    if len(edges) < 3:
        return edges
    g = np.arange(edges[0], edges[-1] + step / 2, step)
    logr = np.log(np.maximum(np.interp(g, accuracy.time, accuracy.total_position_rms), 1e-6))
    c1 = np.concatenate([[0.0], np.cumsum(logr)])
    c2 = np.concatenate([[0.0], np.cumsum(logr * logr)])

    def sse(i: int | np.ndarray, j: int | np.ndarray) -> np.ndarray:  # samples i..j-1
        n = np.maximum(j - i, 1)
        s1 = c1[j] - c1[i]
        return (c2[j] - c2[i]) - s1 * s1 / n

    edges = list(edges)
    for _ in range(2):
        for k in range(1, len(edges) - 1):
            i0 = int(np.searchsorted(g, edges[k - 1]))  # g[i0] >= the previous boundary
            i1 = int(np.searchsorted(g, edges[k + 1], side="right")) - 1  # g[i1] <= the next one
            # a millisecond of margin: boundaries are rounded to the segments file's resolution
            shortest = min_duration + 1e-3
            cand = np.arange(i0, i1 + 1)
            cand = cand[(g[cand] - edges[k - 1] >= shortest) & (edges[k + 1] - g[cand] >= shortest)]
            if cand.size == 0:
                continue
            cost = sse(i0, cand) + sse(cand, i1)
            edges[k] = float(g[cand[int(np.argmin(cost))]])
    return edges


def _split_long(
    edges: list[float], cfg: SegmentConfig, ctrl: list[NDArray], longest: list[float] | None = None
) -> list[float]:
    """Split segments longer than their longest duration (``max_duration``, or ``longest`` per
    segment) evenly, preferring splits that keep control."""
    out = [edges[0]]
    longest = longest or [cfg.max_duration] * (len(edges) - 1)
    for a, b, top in zip(edges[:-1], edges[1:], longest, strict=True):
        parts = int(np.ceil((b - a) / top - 1e-9))
        if parts > 1:
            # try shifting the even split points by up to a third of a part, keep the best
            base = a + (b - a) * np.arange(1, parts) / parts
            span = (b - a) / parts
            best, best_score = base, -1
            shifts = np.linspace(-span / 3, span / 3, 9)
            for shift in shifts[np.argsort(np.abs(shifts), kind="stable")]:  # even split first
                cand = np.clip(base + shift, a + cfg.min_duration, b - cfg.min_duration)
                bounds = np.concatenate([[a], cand, [b]])
                if np.diff(bounds).min() < cfg.min_duration or np.diff(bounds).max() > top:
                    continue
                score = min(
                    _count_in(ctrl, x, y) for x, y in zip(bounds[:-1], bounds[1:], strict=True)
                )
                if score > best_score:
                    best, best_score = cand, score
            out.extend(float(v) for v in best)
        out.append(b)
    return out


def _shoulders(edges: list[float], cfg: SegmentConfig) -> list[float]:
    """Cut a long segment ``poor_max_duration`` from each end where the RMS jumps: the trajectory
    error starts to change at the jump, and a quadratic piece that long can bend with it."""
    out = [edges[0]]
    for k, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        room = cfg.poor_max_duration + cfg.min_duration
        cut_a = k > 0 and b - a >= room
        cut_b = k < len(edges) - 2 and b - a >= room + (cfg.poor_max_duration if cut_a else 0.0)
        if cut_a:
            out.append(a + cfg.poor_max_duration)
        if cut_b:
            out.append(b - cfg.poor_max_duration)
        out.append(b)
    return out


def _count_in(times: list[NDArray], a: float, b: float) -> int:
    """How many of the time arrays (one per control point or tie plane) have a time in [a, b]."""
    return sum(bool(((t >= a) & (t <= b)).any()) for t in times)


def _mean_rms(accuracy: TrajectoryAccuracy, a: float, b: float) -> float:
    """Time-average of the total position RMS over [a, b] (linear between the records)."""
    t, rms = accuracy.total_rms_over(a, b)
    return float(np.trapezoid(rms, t) / (b - a))


def good_level(accuracy: TrajectoryAccuracy, intervals: list[tuple[float, float]]) -> float:
    """The mission's good-GNSS level: the median total position RMS [m] of the accuracy records
    within the laser-on ``intervals`` (of all records when none falls inside)."""
    t, rms = accuracy.time, accuracy.total_position_rms
    inside = np.zeros(t.size, bool)
    for a, b in intervals:
        inside |= (t >= a) & (t <= b)
    return float(np.median(rms[inside] if inside.any() else rms))


def split_interval(
    start: float,
    end: float,
    accuracy: TrajectoryAccuracy | None,
    cfg: SegmentConfig,
    ctrl: list[NDArray] | None = None,
    good: float = np.inf,
) -> list[float]:
    """Boundaries (knots) [s] of the segments of one laser-on interval, ends included. ``good``:
    the mission's good-GNSS level [m] (:func:`good_level`; inf: only ``poor_rms`` makes a
    segment poor)."""
    ctrl = ctrl or []
    edges = [start, end]
    if accuracy is not None:
        t, rms = accuracy.total_rms_over(start, end)
        cuts = _jump_boundaries(t, rms, cfg)
        edges = [start, *cuts, end]
        level = [_mean_rms(accuracy, a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        edges = _merge_short(edges, level, cfg.min_duration)
        edges = _refine(edges, accuracy, cfg.min_duration)
        edges = _shoulders(edges, cfg)
        # poor GNSS: the error changes quickly, so the quadratic pieces must be short to follow it
        poor = min(cfg.poor_rms, cfg.poor_ratio * good)
        longest = [
            cfg.poor_max_duration if _mean_rms(accuracy, a, b) > poor else cfg.max_duration
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
        return _split_long(edges, cfg, ctrl, longest)
    return _split_long(edges, cfg, ctrl)


def control_in_reach(mission: Mission, radius: float) -> list[NDArray[np.float64]]:
    """:func:`control_times` of the control points only (check points never steer anything)."""
    if mission.control is None:
        return []
    times = control_times(mission, radius)
    return [t for t, role in zip(times, mission.control.role, strict=True) if role == "control"]


def availability(ctrl: list[NDArray[np.float64]]) -> NDArray[np.float64]:
    """Sorted times at which at least one control point is in reach."""
    return np.unique(np.concatenate(ctrl)) if ctrl else np.zeros(0)


def segment_mission(
    mission: Mission,
    cfg: SegmentConfig | None = None,
    intervals: list[tuple[float, float]] | None = None,
    ctrl: list[NDArray[np.float64]] | None = None,
) -> Segmentation:
    """Segment a mission's trajectory (laser-on intervals from its point clouds)."""
    cfg = cfg or mission.config.segment
    if intervals is None:
        intervals = laser_on_intervals(mission, cfg.laser_gap)
    if ctrl is None:
        ctrl = control_in_reach(mission, cfg.control_radius)
    if mission.accuracy is None:
        log.warning("no accuracy file: segments follow the maximum duration only")
    segments = []
    good = np.inf if mission.accuracy is None else good_level(mission.accuracy, intervals)
    for k, (a, b) in enumerate(intervals, start=1):
        edges = split_interval(a, b, mission.accuracy, cfg, ctrl, good)
        # inner boundaries to the millisecond, as the segments file holds them
        edges = [edges[0], *(round(e, 3) for e in edges[1:-1]), edges[-1]]
        segments += [Segment(k, x, y) for x, y in zip(edges[:-1], edges[1:], strict=True)]
    return Segmentation(tuple(intervals), tuple(segments), availability(ctrl))


def describe_segments(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    ctrl: list[NDArray] | None = None,
    tie_times: list[NDArray] | None = None,
    min_ties: int = 10,
) -> list[dict]:
    """One row per segment: times, RMS statistics, control and tie counts, and a flag."""
    rows = []
    for n, s in enumerate(seg.segments, start=1):
        row: dict = {
            "segment": n,
            "interval": s.interval,
            "start": s.start,
            "end": s.end,
            "duration": s.duration,
        }
        if accuracy is not None:
            _, rms = accuracy.total_rms_over(s.start, s.end)
            row.update(
                rms_min=float(rms.min()), rms_mean=float(rms.mean()), rms_max=float(rms.max())
            )
        row["control"] = _count_in(ctrl or [], s.start, s.end)
        row["ties"] = None if tie_times is None else _count_in(tie_times, s.start, s.end)
        weak = row["control"] == 0 and (row["ties"] is None or row["ties"] < min_ties)
        row["flag"] = ("no control" + ("" if row["ties"] is None else ", few ties")) if weak else ""
        rows.append(row)
    return rows
