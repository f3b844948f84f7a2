"""The inputs checked against each other before the expensive work: what stops a run (an
accuracy file that does not cover the laser-on times) and what the verdict notes (a calibrated
sensor with no files, control far from every pass). The scan-geometry check, which needs the
points, is made where the planes stage reads them (:mod:`mmsqa.scangeometry`)."""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .mission import Mission

__all__ = ["check_accuracy_covers", "check_accuracy_covers_times", "input_notes", "CONTROL_REACH"]

CONTROL_REACH = 100.0  #: [m] control further than this from every trajectory epoch is listed


def check_accuracy_covers(mission: Mission, intervals: list[tuple[float, float]]) -> None:
    """The accuracy file must cover every laser-on interval (held values at its ends would be
    taken for the trajectory's accuracy there); a gap of up to two of its records is allowed."""
    if intervals:
        check_accuracy_covers_times(mission, intervals[0][0], intervals[-1][1])


def check_accuracy_covers_times(mission: Mission, a: float, b: float, where: str = "") -> None:
    """:func:`check_accuracy_covers` for the point times from ``a`` to ``b`` [s] (those of one
    chunk of the file ``where``, as the planes stage's first read sees them: it fails at the
    first chunk the accuracy file does not cover, before the laser-on intervals are known)."""
    acc = mission.accuracy
    if acc is None:
        return
    step = float(np.median(np.diff(acc.time)))
    t0, t1 = float(acc.time[0]), float(acc.time[-1])
    if a < t0 - 2 * step or b > t1 + 2 * step:
        raise InputError(
            acc.source or mission.path,
            f"the accuracy file covers {t0:.1f} to {t1:.1f} s (GPS seconds of week), but the lasers are on from "
            f"{a:.1f} to {b:.1f} s{f' (in {where})' if where else ''}",
            "Give the accuracy file (SMRMSG) of this trajectory's processing, which covers the whole mission",
        )


def input_notes(mission: Mission) -> list[str]:
    """What the verdict notes about the inputs: calibrated sensors with no files, and control
    points far from every trajectory epoch (another project's, or in another CRS)."""
    notes = []
    unused = sorted(set(mission.calibration) - set(mission.files))
    if unused:
        notes.append(f"the calibration names sensors with no point-cloud files: {', '.join(unused)} (a missing "
                     "[[sensors]] table, or files in another sensor's group)")  # fmt: skip
    if mission.control is not None and len(mission.control) and mission.trajectory is not None:
        from scipy.spatial import cKDTree

        track = mission.local_trajectory.position[:, :2]
        dist, _ = cKDTree(track[:: max(1, len(track) // 20000)]).query(
            mission.control_local()[:, :2]
        )
        far = [
            f"{cid} ({d:.0f} m)"
            for cid, d in zip(mission.control.ids, dist, strict=True)
            if d > CONTROL_REACH
        ]
        if far:
            notes.append(f"{len(far)} control points lie further than {CONTROL_REACH:.0f} m from every pass: "
                         f"{', '.join(far[:10])}{' ...' if len(far) > 10 else ''} (another project's points, or "
                         "coordinates in another CRS)")  # fmt: skip
    return notes
