"""How far from the truth: the delivered and the corrected points of a simulated mission against
the true coordinates beside them (``truth/lidar``, the same points in the same order).

The true coordinates carry the same range noise as the delivered ones (both are made from one
noisy range), so the difference is what the trajectory and calibration errors did, and what the
corrections left of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import repeat
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..io.las import LasSource, xyz_of
from ..project.mission import Mission

__all__ = ["TruthError", "point_errors", "TrackErrors", "track_errors"]

#: [s] the time bins the along- and cross-track errors are summed in
TRACK_BIN = 1.0


@dataclass(frozen=True)
class TruthError:
    """RMS 3-D distance of every point from its true position [m] (in the CRS's coordinates: a
    projection's scale differs from 1 by less than 0.1 %)."""

    points: int
    before: float  #: the delivered points
    after: float  #: the corrected points; NaN when none were written

    def text(self) -> str:
        after = f"{1000 * self.after:.1f} mm" if np.isfinite(self.after) else "no corrected files"
        return (
            f"against the simulated truth, every point ({self.points:,}): {1000 * self.before:.1f} mm "
            f"RMS 3-D before, {after} after"
        )


def point_errors(mission: Mission, corrected: Path | None) -> TruthError:
    """The delivered points of ``mission`` (a simulated one) and their corrected copies in
    ``corrected`` (the run's ``corrected/lidar``; None: not written) against the truth."""
    truth_folder = mission.root / "truth" / "lidar"
    n, before, after = 0, 0.0, 0.0
    have_after = corrected is not None and all(
        (corrected / p.name).is_file() for p in mission.paths()
    )
    for path in mission.paths():
        with (
            LasSource.open(truth_folder / path.name, threads=False) as truth,
            LasSource.open(path, threads=False) as src,
        ):
            fixed = (
                LasSource.open(Path(corrected or "") / path.name, threads=False)
                if have_after
                else None
            )
            try:
                # the same points in the same order; without corrected files, None beside each
                parts = zip(
                    truth.chunks(),
                    src.chunks(),
                    fixed.chunks() if fixed else repeat(None),
                    strict=False,
                )
                for t, d, c in parts:
                    true_xyz = xyz_of(t)
                    before += float(((xyz_of(d) - true_xyz) ** 2).sum())
                    if c is not None:
                        after += float(((xyz_of(c) - true_xyz) ** 2).sum())
                    n += len(true_xyz)
            finally:
                if fixed is not None:
                    fixed.close()
    m = max(n, 1)
    return TruthError(
        n, float(np.sqrt(before / m)), float(np.sqrt(after / m)) if have_after else float("nan")
    )


@dataclass(frozen=True)
class TrackErrors:
    """Every corrected point's error from its true position split along the track, across it
    and vertically, summed in time bins of ``TRACK_BIN`` (trajectory seconds): what a stretch's
    along-track error is, where the check points (facades face across the street) cannot see
    it. Along and across: the direction of travel of the recorded trajectory at the point's
    time, in the CRS's grid (its convergence from grid north, under 2 degrees in a UTM zone,
    mixes under 4 % of one into the other)."""

    start: NDArray[np.float64]  #: (B,) [s] each bin's start
    count: NDArray[np.float64]  #: (B,) points
    squares: NDArray[np.float64]  #: (B, 3) sums of squared along, cross, vertical errors [m^2]

    def rms(self, t0: float, t1: float) -> tuple[float, float, float]:
        """RMS along, across, vertical [m] of the points in the bins within [t0, t1)."""
        return self._rms((self.start >= t0) & (self.start + TRACK_BIN <= t1 + 1e-9))

    def rms_outside(self, t0: float, t1: float, a: float, b: float) -> tuple[float, float, float]:
        """As :meth:`rms`, over the bins within [t0, t1) that do not touch [a, b)."""
        within = (self.start >= t0) & (self.start + TRACK_BIN <= t1 + 1e-9)
        return self._rms(within & ((self.start + TRACK_BIN <= a) | (self.start >= b)))

    def _rms(self, inside: NDArray[np.bool_]) -> tuple[float, float, float]:
        n = float(self.count[inside].sum())
        if n == 0:
            return float("nan"), float("nan"), float("nan")
        a, c, v = np.sqrt(self.squares[inside].sum(axis=0) / n)
        return float(a), float(c), float(v)


def track_errors(mission: Mission, corrected: Path) -> TrackErrors:
    """The corrected points of ``mission`` (a simulated one) in ``corrected`` (the run's
    ``corrected/lidar``) against the truth, along the track, across it and vertically."""
    traj = mission.local_trajectory
    velocity = np.gradient(traj.position[:, :2], traj.time, axis=0)
    t0 = float(traj.time[0])
    nbins = int(np.ceil((float(traj.time[-1]) - t0) / TRACK_BIN)) + 1
    count, squares = np.zeros(nbins), np.zeros((nbins, 3))
    truth_folder = mission.root / "truth" / "lidar"
    for path in mission.paths():
        with (
            LasSource.open(truth_folder / path.name, threads=False) as truth,
            LasSource.open(Path(corrected) / path.name, threads=False) as fixed,
        ):
            for t, c in zip(truth.chunks(), fixed.chunks(), strict=True):
                time = mission.point_times(fixed, np.asarray(c.gps_time))
                err = xyz_of(c) - xyz_of(t)
                h = np.column_stack([np.interp(time, traj.time, velocity[:, k]) for k in (0, 1)])
                h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-9)
                along = err[:, 0] * h[:, 0] + err[:, 1] * h[:, 1]
                cross = -err[:, 0] * h[:, 1] + err[:, 1] * h[:, 0]
                b = np.clip(((time - t0) / TRACK_BIN).astype(np.int64), 0, nbins - 1)
                count += np.bincount(b, minlength=nbins)
                for k, e in enumerate((along, cross, err[:, 2])):
                    squares[:, k] += np.bincount(b, weights=e * e, minlength=nbins)
    return TrackErrors(t0 + TRACK_BIN * np.arange(nbins), count, squares)
