"""Deliveries as they come: one file holding every pass of both scanners, the scanners told
apart by their LAS scanner_channel and the passes by time, run as the files of one pass and
scanner each are."""

from __future__ import annotations

import shutil
from pathlib import Path

import laspy
import numpy as np
import pytest

from mmsqa.errors import ConfigError, InputError
from mmsqa.project.mission import load_mission

CHANNELS = {"S1": 0, "S2": 1}  #: the simulator writes each scanner's index as its channel


def _merge(sources: list[Path], target: Path, in_time_order: bool = True) -> None:
    """The points of ``sources`` in one file, every dimension kept: in time order (as a system
    that writes one file per mission would), or one file's after the other."""
    parts = [laspy.read(p) for p in sources]
    header = parts[0].header
    points = np.concatenate([p.points.array for p in parts])
    if in_time_order:
        points = points[np.argsort(points["gps_time"], kind="stable")]
    merged = laspy.LasData(header)
    merged.points = laspy.ScaleAwarePointRecord(
        points, header.point_format, header.scales, header.offsets
    )
    merged.update_header()
    merged.write(target)


def one_file_mission(small_mission: Path, folder: Path) -> Path:
    """The small mission with its eight files (4 passes x 2 scanners) merged into one, its truth
    alike; the sensors take their points by channel."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("calibration.toml", "trajectory.sbet", "trajectory.smrmsg", "control.csv"):
        shutil.copy(small_mission / name, folder / name)
    for sub in ("lidar", "truth/lidar"):
        (folder / sub).mkdir(parents=True)
        _merge(sorted((small_mission / sub).glob("*.laz")), folder / sub / "mission.laz")
    text = (small_mission / "project.toml").read_text()
    for sensor, channel in CHANNELS.items():
        text = text.replace(
            f'files = ["lidar/*_{sensor}.laz"]',
            f'files = ["lidar/mission.laz"]\nchannel = {channel}',
        )
    (folder / "project.toml").write_text(text)
    return folder


@pytest.mark.slow
def test_one_file_of_every_pass_and_both_scanners_is_run_as_eight_files(
    small_mission, planes, tmp_path
):
    """Eight sources (sensor and pass) found in the one file; about the tie planes of the eight
    files; every point corrected to within 8 mm RMS of the truth (6.2 mm from the eight files);
    one corrected file, every dimension but the coordinates as delivered; the swath separation
    per pass pair and sensor pair."""
    from mmsqa.pipeline import run
    from mmsqa.simulate.evaluate import point_errors

    mission = load_mission(one_file_mission(small_mission, tmp_path / "m"))
    assert mission.paths() == [tmp_path / "m" / "lidar" / "mission.laz"]
    result = run(mission, tmp_path / "qa", workers=2)
    files = result.tie_planes.files
    assert sorted((f.sensor, f.pass_number) for f in files) == [
        (s, k) for s in ("S1", "S2") for k in (1, 2, 3, 4)
    ]
    assert abs(len(result.tie_planes.ties) - len(planes.ties)) < 0.1 * len(planes.ties)
    assert result.summary.verdict.status == "green", [
        r.text for r in result.summary.verdict.reasons
    ]
    err = point_errors(mission, tmp_path / "qa" / "corrected" / "lidar")
    assert err.before > 0.05 and err.after < 0.008, err.text()
    (corrected,) = (tmp_path / "qa" / "corrected" / "lidar").glob("*.laz")
    a, b = laspy.read(mission.paths()[0]), laspy.read(corrected)
    for dim in a.point_format.dimension_names:
        if dim not in ("X", "Y", "Z"):
            np.testing.assert_array_equal(a[dim], b[dim], err_msg=dim)
    swath = result.summary.swath_separation["pairs"]
    groups = {(r["group"], r["pair"]) for r in swath if r["surface"] == "ground"}
    assert {("pass pair", "1-2"), ("pass pair", "3-4"), ("sensor pair", "S1-S2")} <= groups, groups
    outage = next(r for r in swath if r["surface"] == "ground" and r["pair"] == "1-2")
    assert outage["rms_before_m"] > 0.05 and outage["rms_after_m"] < 0.004


def _two_sensors_in(copy: Path, channels: tuple[int | None, int | None]) -> Path:
    text = (copy / "project.toml").read_text()
    for sensor, channel in zip(("S1", "S2"), channels, strict=True):
        line = "" if channel is None else f"\nchannel = {channel}"
        text = text.replace(
            f'files = ["lidar/*_{sensor}.laz"]', f'files = ["lidar/pass01_S1.laz"]{line}'
        )
    (copy / "project.toml").write_text(text)
    return copy


def test_a_file_of_two_sensors_each_with_its_channel_loads(copy):
    m = load_mission(_two_sensors_in(copy, (0, 1)))
    assert m.paths() == [copy / "lidar" / "pass01_S1.laz"]
    assert m.sensors_of(m.paths()[0]) == ["S1", "S2"] and m.channel("S2") == 1


def test_two_sensors_of_one_channel_in_one_file_are_refused(copy):
    with pytest.raises(
        InputError, match=r"the sensors S1 and S2 both take channel 0 of .*pass01_S1.laz"
    ):
        load_mission(_two_sensors_in(copy, (0, 0)))


def test_a_file_of_two_sensors_without_channels_is_refused(copy):
    with pytest.raises(
        InputError,
        match=r"matched by the files of two sensors, S1 and S2.*give each sensor its channel",
    ):
        load_mission(_two_sensors_in(copy, (0, None)))


def test_a_channel_that_is_no_las_scanner_channel_is_refused(copy):
    with pytest.raises(ConfigError, match=r"sensor S1: channel 4 is no LAS scanner channel"):
        load_mission(_two_sensors_in(copy, (4, 1)))


def test_a_channel_on_a_point_format_without_one_is_refused(copy):
    path = copy / "lidar" / "pass01_S1.laz"
    las = laspy.read(path)
    old = laspy.convert(las, point_format_id=3, file_version="1.2")
    old.write(path)
    with pytest.raises(
        InputError,
        match=r"pass01_S1.laz: sensor S1 takes its points by scanner channel, and point "
        r"format 3 has none",
    ):
        load_mission(_two_sensors_in(copy, (0, 1)))


def test_the_pass_of_a_time_is_its_laser_on_interval():
    from mmsqa.segmentation.bins import pass_of

    intervals = [(10.0, 20.0), (30.0, 40.0)]
    t = np.array([9.9, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 40.1])
    assert pass_of(intervals, t).tolist() == [0, 1, 1, 1, 0, 2, 2, 0]
    assert pass_of([], t).tolist() == [0] * 8


def test_each_sensor_streams_its_own_points_of_a_file_of_two(copy):
    """Pass 1 of both scanners in one file, one after the other (not interleaved in time):
    each sensor's stream holds its points and only those, in chunks that are never empty."""
    from mmsqa.runtime.pointstream import stream_points

    sources = [copy / "lidar" / f"pass01_{s}.laz" for s in ("S1", "S2")]
    _merge(sources, copy / "lidar" / "pass01_both.laz", in_time_order=False)
    text = (copy / "project.toml").read_text()
    for sensor, channel in CHANNELS.items():
        text = text.replace(
            f'files = ["lidar/*_{sensor}.laz"]',
            f'files = ["lidar/pass01_both.laz"]\nchannel = {channel}',
        )
    (copy / "project.toml").write_text(text)
    m = load_mission(copy)
    for sensor, source in zip(("S1", "S2"), sources, strict=True):
        batches = list(stream_points(m, sensor, m.paths()[0], chunk_size=60_000, workers=1))
        assert all(len(b.time) > 0 for b in batches)
        assert sum(len(b.time) for b in batches) == laspy.read(source).header.point_count
        assert all(
            (np.asarray(b.points.scanner_channel) == CHANNELS[sensor]).all() for b in batches
        )
