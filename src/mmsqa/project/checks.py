"""The inputs checked against each other before the expensive work: what stops a run (an
accuracy file that does not cover the laser-on times) and what the verdict notes (a calibrated
sensor with no files, control far from every pass). The scan-geometry check, which needs the
points, is made where the planes stage reads them (:mod:`mmsqa.planes.scangeometry`)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .mission import Mission

__all__ = [
    "check_accuracy_covers",
    "check_accuracy_covers_times",
    "input_notes",
    "unused_sensors",
    "far_control",
    "CONTROL_REACH",
]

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
    return [note for note in (unused_sensors(mission), far_control(mission)) if note]


def unused_sensors(mission: Mission) -> str:
    """The sentence that names the calibrated sensors with no point-cloud files ("" if none)."""
    unused = sorted(set(mission.calibration) - set(mission.files))
    if not unused:
        return ""
    return (
        f"the calibration names sensors with no point-cloud files: {', '.join(unused)} (a missing "
        "[[sensors]] table, or files in another sensor's group)"
    )


def far_control(mission: Mission) -> str:
    """The sentence that names the control points further than ``CONTROL_REACH`` from every
    trajectory epoch, with their distances and the likely cause ("" if there are none): easting
    and northing swapped where swapping them brings the points near the track, else a wrong CRS
    or a typing error."""
    if mission.control is None or not len(mission.control) or mission.trajectory is None:
        return ""
    from scipy.spatial import cKDTree

    track = mission.local_trajectory.position[:, :2]
    tree = cKDTree(track[:: max(1, len(track) // 20000)])
    dist, _ = tree.query(mission.control_local()[:, :2])
    far = np.flatnonzero(dist > CONTROL_REACH)
    if not far.size:
        return ""
    named = [f"{mission.control.ids[i]} ({dist[i]:.0f} m)" for i in far]
    swapped = mission.control.xyz[far]
    local = mission.point_crs.to_local(mission.frame, swapped[:, 1], swapped[:, 0], swapped[:, 2])
    near_swapped = tree.query(local[:, :2])[0] <= CONTROL_REACH
    if near_swapped.all():
        cause = "their easting and northing look swapped: swapped, they lie on the track"
    else:
        cause = (
            "likely causes: a wrong CRS ([control] crs), easting and northing swapped, or a typing "
            "error in the coordinates"
        )
    return (
        f"{far.size} control points lie further than {CONTROL_REACH:.0f} m from every pass: "
        f"{', '.join(named[:10])}{' ...' if far.size > 10 else ''}; {cause}"
    )
