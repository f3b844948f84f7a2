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

from ..io.las import LasSource, xyz_of
from ..project.mission import Mission

__all__ = ["TruthError", "point_errors"]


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
