"""Loading a mission: the project file resolved, and every way its inputs can disagree."""

import shutil

import laspy
import numpy as np
import pytest

from mmsqa.errors import ConfigError, CrsError, InputError, TimeRangeError
from mmsqa.project.info import format_info, mission_info
from mmsqa.project.mission import load_mission
from mmsqa.runtime.pointstream import stream_points


def test_load_and_info(copy):
    m = load_mission(copy)
    assert m.point_crs.crs.to_epsg() == 25832
    info = mission_info(m)
    assert m.gps_week == 2423
    assert [f["point_source_ids"] for f in info["files"]] == [[1], [1]]
    text = format_info(info)
    for expected in (
        "EPSG:25832",
        "200.0 Hz",
        "total position RMS",
        "plane/control",
        "pass01_S1.laz",
    ):
        assert expected in text


def test_points_of_another_week_name_both_time_ranges(copy):
    p = copy / "project.toml"
    p.write_text(p.read_text() + "\n[time]\ngps_week = 2422\n")
    m = load_mission(copy)
    with pytest.raises(
        TimeRangeError,
        match=r"pass01_S1.laz: \d+ of \d+ point times \(89\d+\.\d+ to 89\d+\.\d+ s, GPS seconds of week\) fall outside "
        r"the trajectory .*trajectory.sbet \(288018.000 to 288\d+\.\d+ s\)",
    ):
        next(stream_points(m, "S1", m.files["S1"][0]))
    assert "PROBLEM" in format_info(mission_info(m))


def test_file_without_crs_needs_the_project_crs(copy):
    path = copy / "lidar" / "pass01_S1.laz"
    las = laspy.read(path)
    las.header.vlrs.clear()
    las.header.global_encoding.wkt = False
    las.write(path)
    with pytest.raises(CrsError, match="pass01_S1.laz: the file declares no CRS"):
        load_mission(copy)
    p = copy / "project.toml"
    p.write_text(p.read_text().replace("[project]\n", '[project]\ncrs = "EPSG:25832"\n'))
    assert load_mission(copy).point_crs.crs.to_epsg() == 25832


def test_files_in_different_crs_are_refused(copy):
    path = copy / "lidar" / "pass01_S2.laz"
    las = laspy.read(path)
    las.header.vlrs.clear()
    las.header.add_crs(__import__("pyproj").CRS("EPSG:32632"))
    las.write(path)
    with pytest.raises(CrsError, match="pass01_S2.laz: its CRS .* differs from"):
        load_mission(copy)


def test_sensor_without_calibration(copy):
    cal = copy / "calibration.toml"
    cal.write_text(cal.read_text().replace("[sensors.S2]", "[sensors.S9]"))
    with pytest.raises(ConfigError, match="calibration.toml: no calibration for sensor 'S2'"):
        load_mission(copy)


def test_pattern_that_matches_nothing(copy):
    (copy / "lidar" / "pass01_S2.laz").unlink()
    with pytest.raises(
        InputError, match=r"project.toml: sensor S2: no file matches 'lidar/\*_S2.laz'"
    ):
        load_mission(copy)


def test_no_project_file(tmp_path):
    with pytest.raises(ConfigError, match="no project file here"):
        load_mission(tmp_path)


def test_inputs_are_not_modified(copy):
    before = {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    m = load_mission(copy)
    mission_info(m)
    for batch in stream_points(m, "S1", m.files["S1"][0]):
        assert np.isfinite(batch.scanner).all()
    assert {p: p.read_bytes() for p in copy.rglob("*") if p.is_file()} == before


def test_a_mission_is_frozen_and_settings_change_by_a_copy(mission):
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):
        mission.gps_week = 1  # type: ignore[misc]
    assert mission.gps_week is not None  # found at load, from the adjusted standard times
    other = mission.with_settings(adjust={"attitude": True}, planes={"cell_size": 1.0})
    assert other.config.adjust.attitude is True and other.config.planes.cell_size == 1.0
    assert mission.config.adjust.attitude == "auto" and mission.config.planes.cell_size == 0.8
    assert other.config.segment == mission.config.segment and other.files == mission.files


def test_settings_from_python_are_checked_as_the_project_files_are(mission):
    with pytest.raises(ConfigError, match=r"unknown key 'atitude' in \[adjust\].*Valid keys there"):
        mission.with_settings(adjust={"atitude": True})
    with pytest.raises(ConfigError, match="adjust.point_sigma must be a number"):
        mission.with_settings(adjust={"point_sigma": "5 mm"})
    with pytest.raises(ConfigError, match="no settings section 'adjustment'"):
        mission.with_settings(adjustment={"attitude": True})


def test_two_files_of_one_name_are_not_corrected_into_one_folder(mission, tmp_path):
    from mmsqa.apply.stage import apply_corrections
    from mmsqa.errors import OutputError

    (_, a), _ = mission.all_files()[:2]
    out = tmp_path / "corrected"
    with pytest.raises(OutputError, match="two input files share a name; give them distinct names"):
        apply_corrections(mission, None, out, [("S1", a), ("S2", tmp_path / a.name)])
    assert not out.exists()  # refused before any work


def test_a_stage_that_needs_the_trajectory_says_so_when_there_is_none(mission):
    """A mission may come without a trajectory (strips delivered alone); what needs one names
    itself."""
    import dataclasses

    from mmsqa.segmentation.stage import segment

    bare = dataclasses.replace(mission, trajectory=None)
    with pytest.raises(
        InputError, match="the segmentation needs a trajectory, and the project names none"
    ):
        segment(bare)
    with pytest.raises(
        InputError, match=r"georeferencing needs a trajectory.*Add a \[trajectory\] table"
    ):
        bare.local_trajectory  # noqa: B018


def test_an_accuracy_file_that_does_not_cover_the_laser_on_times_is_refused(copy):
    """Held at its ends, a short accuracy file would be taken for the trajectory's accuracy
    over the rest: refused before any work, with both time ranges."""
    from mmsqa.core.trajectory import TrajectoryAccuracy
    from mmsqa.io.smrmsg import read_smrmsg, write_smrmsg
    from mmsqa.segmentation.stage import segment

    acc = read_smrmsg(copy / "trajectory.smrmsg")
    keep = slice(0, len(acc.time) // 10)
    short = TrajectoryAccuracy(
        acc.time[keep],
        acc.position_rms[keep],
        None if acc.velocity_rms is None else acc.velocity_rms[keep],
        None if acc.attitude_rms is None else acc.attitude_rms[keep],
    )
    write_smrmsg(copy / "trajectory.smrmsg", short)
    with pytest.raises(
        InputError,
        match=r"trajectory.smrmsg: the accuracy file covers .* but the lasers are on from",
    ):
        segment(load_mission(copy))


def test_the_inputs_notes_name_unused_sensors_and_far_control(copy):
    import csv

    from mmsqa.project.checks import input_notes

    text = (copy / "project.toml").read_text()
    (copy / "project.toml").write_text(
        text.replace('[[sensors]]\nname = "S2"\nfiles = ["lidar/*_S2.laz"]\n', "")
    )
    rows = list(csv.DictReader((copy / "control.csv").open()))
    rows.append(dict(rows[0], id="FAR1", x=f"{float(rows[0]['x']) + 5000:.4f}"))
    with (copy / "control.csv").open("w") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    notes = " | ".join(input_notes(load_mission(copy)))
    assert "the calibration names sensors with no point-cloud files: S2" in notes
    assert "1 control points lie further than 100 m from every pass: FAR1 (" in notes
    assert (
        "likely causes: a wrong CRS ([control] crs), easting and northing swapped, or a typing"
        in notes
    )


def test_control_with_easting_and_northing_swapped_is_said_to_be_so(copy):
    import csv

    from mmsqa.project.checks import far_control

    rows = list(csv.DictReader((copy / "control.csv").open()))
    rows[0]["x"], rows[0]["y"] = rows[0]["y"], rows[0]["x"]
    with (copy / "control.csv").open("w") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    said = far_control(load_mission(copy))
    assert said.startswith(
        f"1 control points lie further than 100 m from every pass: {rows[0]['id']} ("
    )
    assert said.endswith("their easting and northing look swapped: swapped, they lie on the track")


def test_a_point_cloud_with_no_points_is_refused(copy):
    import laspy

    path = copy / "lidar" / "pass01_S2.laz"
    header = laspy.read(path).header
    with laspy.open(path, mode="w", header=header) as w:
        w.write_points(laspy.ScaleAwarePointRecord.zeros(0, header=header))
    with pytest.raises(
        InputError, match=r"pass01_S2.laz: the point cloud holds no points. Export it again"
    ):
        load_mission(copy)


def test_a_file_in_two_sensors_is_refused_and_named(copy):
    text = (
        (copy / "project.toml")
        .read_text()
        .replace('files = ["lidar/*_S2.laz"]', 'files = ["lidar/*.laz"]')
    )
    (copy / "project.toml").write_text(text)
    with pytest.raises(
        InputError,
        match=r"the file .*pass01_S1.laz is matched by the files of two sensors, S1 and S2",
    ):
        load_mission(copy)


def test_a_disk_too_small_for_the_corrected_files_is_refused_before_writing(
    mission, tmp_path, monkeypatch
):
    import shutil as sh

    import mmsqa.apply.stage as stages
    from mmsqa.errors import OutputError

    monkeypatch.setattr(
        stages.shutil, "disk_usage", lambda p: sh._ntuple_diskusage(10**9, 10**9 - 10**6, 10**6)
    )
    out = tmp_path / "corrected"
    with pytest.raises(
        OutputError, match=r"the corrected files need about [\d,]+ MB and the disk has 1 MB free"
    ):
        stages.apply_corrections(mission, None, out)
    assert not (out / "lidar").exists()


def _control_variant(plain, name: str, xyz, setting: str, digits: int = 4) -> str:
    """The control of the mission ``plain`` written to ``name`` beside it with the coordinates
    ``xyz`` (three columns), and its project file pointed there with ``setting`` added to
    [control]; returns the project file's text."""
    c, folder = plain.control, plain.root
    rows = [
        f"{i},{x:.{digits}f},{y:.{digits}f},{z:.4f},{k},{r}"
        for i, x, y, z, k, r in zip(c.ids, *xyz, c.kind, c.role, strict=True)
    ]
    (folder / name).write_text("id,x,y,z,kind,role\n" + "\n".join(rows) + "\n")
    text = (
        (folder / "project.toml")
        .read_text()
        .replace('file = "control.csv"', f'file = "{name}"\n{setting}')
    )
    (folder / "project.toml").write_text(text)
    return text


def test_control_in_another_crs_is_taken_into_the_projects(small_mission, tmp_path):
    """The small mission's control given in ETRS89 geographic coordinates (lon, lat, ellipsoidal
    height; [control] crs = "EPSG:4937"): loaded, it is where the UTM file puts it."""

    import pyproj

    folder = tmp_path / "m"
    shutil.copytree(small_mission, folder, ignore=shutil.ignore_patterns("qa", "truth"))
    plain = load_mission(folder)
    to_geo = pyproj.Transformer.from_crs(plain.point_crs.crs, "EPSG:4937", always_xy=True)
    lon, lat, h = to_geo.transform(*plain.control.xyz.T)
    text = _control_variant(plain, "control-geo.csv", (lon, lat, h), 'crs = "EPSG:4937"', digits=9)
    moved = load_mission(folder)
    np.testing.assert_allclose(moved.control.xyz, plain.control.xyz, atol=2e-4)
    (folder / "project.toml").write_text(text.replace("EPSG:4937", "EPSG:999999"))
    with pytest.raises(CrsError, match="cannot understand the CRS 'EPSG:999999'"):
        load_mission(folder)


def _geoid_grid(path, lon, lat, n=47.0, slope=0.5):
    """A geoid model as PROJ reads it (GeoTIFF, EPSG:4979 lon/lat, float32 metres): ``n`` at
    the centre of ``lon``/``lat`` rising ``slope`` metres per degree east."""
    import rasterio
    from rasterio.transform import Affine

    west, north, step = np.floor(lon.min()) - 1, np.ceil(lat.max()) + 1, 0.05
    cols, rows = (
        int((np.ceil(lon.max()) + 1 - west) / step) + 1,
        int((north - np.floor(lat.min()) + 1) / step) + 1,
    )
    centre = 0.5 * (lon.min() + lon.max())
    grid_lon = west + step * np.arange(cols)
    data = np.tile(n + slope * (grid_lon - centre), (rows, 1)).astype(np.float32)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=rows,
        width=cols,
        count=1,
        dtype="float32",
        crs="EPSG:4979",
        transform=Affine(step, 0, west - step / 2, 0, -step, north + step / 2),
    ) as d:
        d.write(data, 1)
    return lambda x: n + slope * (x - centre)


def test_orthometric_control_heights_are_made_ellipsoidal_with_a_geoid_grid(
    small_mission, tmp_path
):
    """The control given with orthometric heights ([control] geoid = a GeoTIFF geoid model, N
    about 47 m): loaded, each height is the orthometric one plus the grid's N at the point, as
    PROJ interpolates it; a missing grid and one that does not cover the control are errors."""

    import pyproj

    folder = tmp_path / "m"
    shutil.copytree(small_mission, folder, ignore=shutil.ignore_patterns("qa", "truth"))
    plain = load_mission(folder)
    lon, lat = pyproj.Transformer.from_crs(
        plain.point_crs.crs, "EPSG:4326", always_xy=True
    ).transform(*plain.control.xyz[:, :2].T)
    n_at = _geoid_grid(folder / "geoid.tif", np.asarray(lon), np.asarray(lat))
    xyz = plain.control.xyz
    orthometric = xyz[:, 2] - n_at(np.asarray(lon))
    text = _control_variant(
        plain, "control-ortho.csv", (xyz[:, 0], xyz[:, 1], orthometric), 'geoid = "geoid.tif"'
    )
    moved = load_mission(folder)
    np.testing.assert_allclose(
        moved.control.xyz, plain.control.xyz, atol=2e-3
    )  # bilinear, 0.05 deg
    (folder / "project.toml").write_text(text.replace("geoid.tif", "missing.tif"))
    with pytest.raises(
        InputError, match=r"missing.tif: the geoid grid of \[control\] geoid does not exist"
    ):
        load_mission(folder)
    _geoid_grid(folder / "far.tif", np.asarray(lon) + 30.0, np.asarray(lat))
    (folder / "project.toml").write_text(text.replace("geoid.tif", "far.tif"))
    with pytest.raises(InputError, match=r"far.tif: does not cover control points"):
        load_mission(folder)
