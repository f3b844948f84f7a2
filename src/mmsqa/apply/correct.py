"""Apply the estimated corrections: every point of every file, and the trajectory.

For each chunk of a file the points are taken back to their scanner-frame vectors with the
nominal calibration (:func:`mmsqa.runtime.pointstream.stream_points`), and the difference between
equations (2) and (1) is added (:func:`mmsqa.core.georeference.correction_shift`: the vehicle's
rotation enters only through a vector of centimetres, so it is interpolated between epochs
element by element rather than by slerp). The correction of a point is a small vector in the
local frame; the
projection's Jacobian at the chunk's centre maps it into the file's CRS, so no point needs two
more pyproj transforms (over a chunk the Jacobian changes by far less than 1e-6, a micrometre on
a decimetre correction). Only X, Y, Z change: every other dimension, the extra bytes, the VLRs
and the CRS are copied from the input, and the output is written atomically, file by file.

The corrected trajectory is the recorded one with ``p + dp(t)`` and ``dR(t) R(t)``, written as
SBET with the velocities of the corrected positions and the recorded body accelerations and
angular rates; outside the laser-on intervals the correction is continued as
:meth:`mmsqa.adjustment.corrections.Corrections.position_at` says.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..adjustment.corrections import Corrections
from ..compiled.cells import column_sums, row_norms
from ..compiled.las import shifted_integers
from ..core.local_trajectory import LocalTrajectory
from ..core.rotation import euler_zyx
from ..core.trajectory import Trajectory
from ..errors import OutputError
from ..io.las import LasSink, LasSource
from ..io.sbet import write_sbet
from ..project.mission import Mission
from ..qa.cells import CellsPlan, FileCells
from ..qa.gather import CellSums, pass_groups, require_split
from ..runtime.pointstream import block_pool, correction_shift_of, georeferenced
from ..segmentation.bins import pass_of

__all__ = ["apply_file", "apply_trajectory", "crs_jacobian", "AppliedFile", "APPLY_CHUNK"]

log = logging.getLogger(__name__)

#: points apply reads, corrects and writes at a time: half the planes stage's chunk, since each
#: point in flight holds about 200 bytes here (the record, its local and written coordinates, its
#: shift), and two workers' chunks are most of the run's memory peak at the end of apply (the
#: city: 44 MB less in each worker, in the same time)
APPLY_CHUNK = 500_000


@dataclass(frozen=True)
class AppliedFile:
    source: Path
    target: Path
    points: int
    rms_shift: float  #: RMS length of the corrections applied [m]
    max_shift: float  #: [m]
    #: the corrected points' smooth cells for the swath separation (with a plan), by sensor
    #: and pass
    cells: tuple[FileCells, ...] = field(default=(), repr=False)


def crs_jacobian(
    mission: Mission, at: NDArray[np.float64], step: float = 1.0
) -> NDArray[np.float64]:
    """d (CRS x, y, z) / d (local x, y, z) at the local point ``at`` (3,), by central
    differences through pyproj (the transform is smooth: the error is of order step^2 * 1e-14)."""
    pts = at + step * np.vstack([np.eye(3), -np.eye(3)])
    crs = mission.point_crs.from_ecef(mission.frame.to_ecef(pts))
    return (crs[:3] - crs[3:]).T / (2 * step)


def apply_file(
    mission: Mission,
    corrections: Corrections,
    path: Path,
    target: Path,
    workers: int = 1,
    sensors: Sequence[str] = (),
    cells: CellsPlan | None = None,
    intervals: Sequence[tuple[float, float]] = (),
    decoded: Path | None = None,
) -> AppliedFile:
    """Write ``target``: the points of ``path`` with the corrections applied, each scanner's
    with its own where the file holds several (told apart by their channels; the points of a
    channel no sensor takes are copied as they are). ``sensors``: whose points the file holds
    (by default the project's sensors that name it). With ``cells``, the corrected points' cells
    for the swath separation are gathered on the side, by pass (``intervals``, the laser-on
    intervals, or ``cells.split``), for the sensors of the mission's files. ``decoded``: the
    file's decoded copy (:mod:`mmsqa.io.decoded`), which the points are read from where it is
    complete (nothing decoded)."""

    path, target = Path(path), Path(target)
    inputs = tuple(mission.paths())
    if target.exists() and any(target.resolve() == p.resolve() for p in inputs):
        raise OutputError(
            f"{target}: refusing to overwrite an input file; choose another output folder"
        )
    sensors = list(sensors) or mission.sensors_of(path)
    if not sensors:
        raise OutputError(f"{path}: no sensor of the project takes its points; nothing to correct")
    n, ss, mx, untouched = 0, 0.0, 0.0, 0
    # the corrected cells of each sensor of the mission's files, by its index among them
    mine = mission.all_files()
    index = {s: mine.index((s, path)) for s in sensors if (s, path) in mine}
    swath = {} if cells is None else {s: CellSums(cells.frame) for s in index}
    with (
        LasSource.open(path, threads=workers > 1, decoded=decoded) as src,
        LasSink(target, src.header, protect=inputs, threads=workers > 1) as sink,
        block_pool(workers) as pool,
    ):
        src.require_gps_time()
        if cells is not None and cells.split:
            require_split(src, cells.split)
        for pts in src.chunks(APPLY_CHUNK):
            d = np.zeros((len(pts), 3))
            own: dict[str, tuple[NDArray[np.bool_] | slice, NDArray[np.float64]]] = {}
            length = np.zeros(len(pts))
            taken = np.zeros(len(pts), bool)
            for sensor in sensors:
                channel = mission.channel(sensor)
                if channel is None:
                    sel: NDArray[np.bool_] | slice = slice(None)
                    batch = georeferenced(mission, sensor, src, pts, pool, scanner=False)
                else:
                    src.require_scanner_channel(sensor)
                    mask = np.asarray(pts.scanner_channel) == channel
                    if not mask.any():
                        continue
                    sel = mask
                    batch = georeferenced(mission, sensor, src, pts[mask], pool, scanner=False)
                # the scanner vectors recovered with the shift, in one pass where they can be
                shift = correction_shift_of(mission, sensor, batch.time, batch.local, corrections)
                # the chunk's mean and the shifts' lengths compiled (numpy's sums, its bits)
                centre = column_sums(batch.local) / len(batch.local)  # local.mean(axis=0)
                d[sel] = shift @ crs_jacobian(mission, centre).T
                length[sel] = row_norms(shift)
                taken[sel] = True
                own[sensor] = (sel, batch.time)
            # the stored integer plus the shift on the file's grid (scale and offset kept), and
            # the coordinate it gives as laspy scales it (xyz_of of the points written)
            written, stored = np.empty((3, len(pts))), np.empty(len(pts), np.int64)
            for k, dim in enumerate(("X", "Y", "Z")):
                shifted_integers(
                    np.asarray(pts[dim]),
                    np.ascontiguousarray(d[:, k]),
                    float(pts.scales[k]),
                    float(pts.offsets[k]),
                    stored,
                    written[k],
                )
                pts[dim] = stored
            sink.write(pts)
            if swath and cells is not None:
                xyz = written.T  # as written: the stored integers on the file's grid
                for sensor, (sel, t) in own.items():
                    if sensor in swath:
                        part = pts[sel] if isinstance(sel, np.ndarray) else pts
                        by_time = pass_of(intervals, t) if intervals else None
                        swath[sensor].add(
                            xyz[sel], pass_groups(part, cells.split, by_time, index[sensor] + 1)
                        )
            n += len(pts)
            untouched += int((~taken).sum())
            ss += float((length**2).sum())
            mx = max(mx, float(length.max())) if length.size else mx
    if untouched:
        log.warning(
            "%s: %d points of scanner channels no sensor takes were copied uncorrected",
            path.name,
            untouched,
        )
    gathered = tuple(
        c
        for sensor, sums in swath.items()
        if cells is not None
        for c in sums.cells(index[sensor], sensor, cells.config)
    )
    return AppliedFile(path, target, n, float(np.sqrt(ss / max(n, 1))), mx, gathered)


def apply_trajectory(mission: Mission, corrections: Corrections, target: Path) -> Path:
    """Write the corrected trajectory as SBET (the recorded one's times and sampling)."""

    original = mission.require_trajectory("the corrected trajectory")
    local = mission.local_trajectory
    t = local.time
    position = local.position + corrections.position_at(t)
    rotation = euler_zyx(corrections.attitude_at(t)) @ local.rotation
    corrected = LocalTrajectory(t, position, rotation)
    geodetic = mission.trajectory_datum or mission.point_crs.geodetic
    traj = Trajectory.from_local(corrected, mission.frame, geodetic, wander=original.wander)
    # the body-frame accelerations and angular rates are the IMU's: the corrections move the
    # trajectory, not what the vehicle felt
    traj = dataclasses.replace(
        traj, acceleration=original.acceleration, angular_rate=original.angular_rate
    )
    write_sbet(target, traj)
    return Path(target)
