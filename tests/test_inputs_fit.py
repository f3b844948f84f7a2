"""Inputs that do not belong together, found by the scan-geometry check and said in the verdict:
a calibration file that is not the georeferencing one, point times 8 s late, two scanners in one
sensor group. Each: red, untrustworthy, no corrected files, and the reason with the measured
angles. Built from the small simulated mission (its inputs copied, one thing changed)."""

from __future__ import annotations

import re
import shutil

import laspy
import numpy as np
import pytest
from conftest import INPUTS

from mmsqa.core.georeference import SensorCalibration
from mmsqa.io.calibration import read_calibration, write_calibration
from mmsqa.pipeline import run
from mmsqa.planes.scangeometry import ScanGeometry
from mmsqa.project.mission import load_mission

pytestmark = pytest.mark.slow


def _copy(small_mission, folder):
    for n in INPUTS:
        shutil.copy(small_mission / n, folder / n)
    shutil.copytree(small_mission / "lidar", folder / "lidar")
    return folder


def _verdict(folder):
    result = run(load_mission(folder), folder / "qa", workers=2)
    v = result.summary.verdict
    assert v.status == "red" and v.untrustworthy
    assert result.applied is None and not (folder / "qa" / "corrected").exists()
    return " | ".join(r.text for r in v.reasons if r.kind == "untrustworthy")


def test_a_calibration_file_that_is_not_the_georeferencing_one(small_mission, tmp_path):
    folder = _copy(small_mission, tmp_path)
    cal = read_calibration(folder / "calibration.toml")
    s1 = cal["S1"]
    cal["S1"] = SensorCalibration("S1", s1.lever_arm, s1.boresight + np.radians([0.0, 0.0, 5.0]))
    write_calibration(folder / "calibration.toml", cal)
    why = _verdict(folder)
    assert why.count("the calibration file is not the one the points were georeferenced with") == 4
    assert "pass01_S1.laz" in why and "S2.laz" not in why
    turned = [float(x) for x in re.findall(r"turned by ([0-9.]+) deg", why)]
    assert all(4.5 < t < 5.5 for t in turned)  # the 5 degrees, measured


def test_point_times_that_do_not_match_the_trajectory(small_mission, tmp_path):
    folder = _copy(small_mission, tmp_path)
    for p in (folder / "lidar").glob("*.laz"):
        las = laspy.read(p)
        las.gps_time = las.gps_time + 8.0
        las.write(p)
    why = _verdict(folder)
    assert why.count("the point times do not match the trajectory") == 8


def test_two_scanners_in_one_sensor_group(small_mission, tmp_path):
    folder = _copy(small_mission, tmp_path)
    text = (folder / "project.toml").read_text()
    text = re.sub(r'\[\[sensors\]\]\nname = "S2"\nfiles = \["lidar/\*_S2.laz"\]\n', "", text)
    (folder / "project.toml").write_text(
        text.replace('files = ["lidar/*_S1.laz"]', 'files = ["lidar/*.laz"]')
    )
    why = _verdict(folder)
    assert why.count("its points fit the scan plane of S2") == 4
    assert "and not that of S1" in why and "the file is in the wrong sensor group" in why


def test_the_scan_plane_fit_measures_a_rotation_and_a_scatter():
    """Beams in the scan plane, turned by 0.3 deg about the scanner's z axis: a tilt of 0.3 deg
    and no scatter; with noise out of the plane, a scatter and no tilt."""
    from mmsqa.core.rotation import euler_zyx

    theta = np.linspace(-2.5, 2.5, 5000)
    r = np.column_stack([np.zeros_like(theta), -np.sin(theta), np.cos(theta)]) * 10.0
    cal = {"S1": SensorCalibration("S1", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])}
    turned = ScanGeometry("S1")
    turned.add(r @ euler_zyx(np.radians([0.0, 0.0, 0.3])).T, cal)
    assert turned.tilt_deg == pytest.approx(0.3, rel=0.02) and turned.scatter_deg < 1e-3
    noisy = ScanGeometry("S1")
    off = r.copy()
    off[:, 0] = np.random.default_rng(1).normal(0.0, np.radians(0.2) * 10.0, len(r))
    noisy.add(off, cal)
    assert noisy.scatter_deg == pytest.approx(0.2, rel=0.1) and noisy.tilt_deg < 0.05
