"""The attitude convention on real data: leeward's airborne strip and its SBET.

Inverting the georeferencing with zero lever arm and identity boresight must give beam directions
on one plane through the sensor (the scan plane), with the across-track angle following the
scan_angle_rank the scanner recorded (facts stated in ../shared/data/README.md).
"""

import numpy as np
from conftest import shared_file

from mmsqa.core.frames import LocalFrame
from mmsqa.core.georeference import SensorCalibration, inverse_georeference
from mmsqa.io.las import LasSource, xyz_of
from mmsqa.io.sbet import read_sbet


def test_leeward_scan_lines_are_planar_and_follow_the_scan_angle():
    traj = read_sbet(shared_file("leeward", "sbet.out"))
    with LasSource.open(shared_file("leeward", "points.las")) as src:
        crs = src.crs()
        pts = next(src.chunks())
    frame = LocalFrame.at(crs.geodetic, traj.lat.mean(), traj.lon.mean(), traj.height.mean())
    local_traj = traj.in_frame(frame, crs.geodetic)
    xyz = xyz_of(pts)
    local = frame.from_ecef(crs.to_ecef(xyz[:, 0], xyz[:, 1], xyz[:, 2]))
    pose = local_traj.pose_at(np.asarray(pts.gps_time))
    r = inverse_georeference(local, pose, SensorCalibration("leeward", [0, 0, 0], [0, 0, 0]))
    u = r / np.linalg.norm(r, axis=1)[:, None]
    _, _, vt = np.linalg.svd(u, full_matrices=False)
    scatter = np.sqrt(np.mean((u @ vt[2]) ** 2))
    assert scatter < 0.2e-3  # rad; 0.07 mrad expected
    across = np.arctan2(u[:, 1], u[:, 2])  # body y over body z: the across-track angle
    assert np.corrcoef(across, np.asarray(pts.scan_angle_rank))[0, 1] > 0.999
