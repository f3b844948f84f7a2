"""Stream a mission's points: read in chunks, align times, move to the local frame, invert the
georeferencing back to scanner-frame vectors with the nominal calibration."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import laspy
import numpy as np
from numpy.typing import NDArray

from .georeference import inverse_georeference
from .io.las import DEFAULT_CHUNK, LasSource, xyz_of
from .mission import Mission
from .trajectory import Pose

__all__ = ["PointBatch", "stream_points"]


@dataclass(frozen=True)
class PointBatch:
    """One chunk of one file, in every form the stages need."""

    sensor: str
    path: Path
    points: laspy.ScaleAwarePointRecord  #: the chunk as read (every dimension)
    time: NDArray[np.float64]  #: (N,) trajectory seconds
    local: NDArray[np.float64]  #: (N, 3) [m], local ENU
    pose: Pose  #: vehicle poses at the point times
    scanner: NDArray[np.float64]  #: (N, 3) [m], scanner-frame vectors (nominal calibration)


def stream_points(
    mission: Mission, sensor: str, path: Path, chunk_size: int = DEFAULT_CHUNK
) -> Iterator[PointBatch]:
    """Yield :class:`PointBatch` chunks of one file; never holds more than one chunk."""
    calib = mission.calibration[sensor]
    traj = mission.local_trajectory
    with LasSource.open(path) as src:
        src.require_gps_time()
        crs = mission.point_crs
        for points in src.chunks(chunk_size):
            t = mission.point_times(src, np.asarray(points.gps_time))
            xyz = xyz_of(points)
            local = mission.frame.from_ecef(crs.to_ecef(xyz[:, 0], xyz[:, 1], xyz[:, 2]))
            pose = traj.pose_at(t, path)
            r = inverse_georeference(local, pose, calib)
            yield PointBatch(sensor, path, points, t, local, pose, r)
