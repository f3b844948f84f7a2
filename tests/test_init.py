"""`mmsqa init` on folders as surveys deliver them: names in any case, sensors named by the
calibration or by the words of the file names, and no guess where a file fits no sensor or
several."""

from __future__ import annotations

from mmsqa.project.init import write_project_template
from mmsqa.project.loader import load_project


def _touch(folder, *names):
    for n in names:
        (folder / n).parent.mkdir(parents=True, exist_ok=True)
        (folder / n).write_bytes(b"")


def test_files_are_found_in_any_case_and_grouped_by_the_calibrations_sensors(tmp_path):
    _touch(
        tmp_path,
        "lidar/Run1_Left.laz",
        "lidar/Run1_Right.laz",
        "lidar/RUN2_LEFT.LAZ",
        "GCP.csv",
        "Trajectory.SBET",
        "SMRMSG_trajectory.out",
    )
    (tmp_path / "Calibration.toml").write_text(
        "[sensors.Left]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0, 0]\n"
        "[sensors.Right]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0, 0]\n"
    )
    cfg = load_project(write_project_template(tmp_path))
    files = {s.name: sorted(s.files) for s in cfg.sensors}
    assert files == {
        "Left": ["lidar/RUN2_LEFT.LAZ", "lidar/Run1_Left.laz"],
        "Right": ["lidar/Run1_Right.laz"],
    }
    assert cfg.control.file == "GCP.csv" and cfg.calibration.file == "Calibration.toml"
    assert cfg.trajectory is not None and cfg.trajectory.file == "Trajectory.SBET"
    assert cfg.trajectory.accuracy == "SMRMSG_trajectory.out"


def test_without_a_calibration_the_file_names_tell_the_scanners_apart(tmp_path):
    _touch(tmp_path, "scanner1_run1.laz", "scanner2_run1.laz", "scanner1_run2.laz")
    cfg = load_project(write_project_template(tmp_path))
    assert {s.name: len(s.files) for s in cfg.sensors} == {"scanner1": 2, "scanner2": 1}


def test_a_file_that_fits_several_sensors_is_not_guessed(tmp_path):
    _touch(tmp_path, "left_run1.las", "right_run1.las", "left_right_merged.las")
    path = write_project_template(tmp_path)
    cfg = load_project(path)
    assert {s.name: list(s.files) for s in cfg.sensors} == {
        "left": ["left_run1.las"],
        "right": ["right_run1.las"],
    }
    text = path.read_text()
    assert "# UNSURE" in text and "#   left_right_merged.las" in text
    assert "# [coarse]" in text  # every section's settings documented


def test_every_commented_default_uncommented_reads_back_as_the_default(tmp_path):
    """A user uncomments a setting to change it: the line must be TOML that reads back as the
    default (tuples as arrays, regular expressions with their backslashes)."""
    import dataclasses
    import tomllib

    from mmsqa.project.settings import ProjectConfig

    text = write_project_template(tmp_path).read_text()
    defaults = {}
    for f in dataclasses.fields(ProjectConfig):
        cls = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(cls):
            for g in dataclasses.fields(cls):
                if g.default is not dataclasses.MISSING:
                    defaults[(f.name, g.name)] = g.default
    section, checked = "", 0
    for line in text.splitlines():
        if line.startswith("# [") and "]" in line:
            section = line[3 : line.index("]")]
        elif (
            line.startswith("# ")
            and " = " in line
            and (section, line[2:].split(" = ")[0]) in defaults
        ):
            key = line[2:].split(" = ")[0]
            value = line[2:].split("  # ", 1)[0]
            want = defaults[(section, key)]
            got = tomllib.loads(value)[key]
            assert got == (list(want) if isinstance(want, tuple) else want), line
            checked += 1
    assert checked > 80


def test_a_file_of_several_scanners_is_said_to_hold_their_channels(tmp_path):
    """One file for the whole mission, both scanners in it: not placed, and the note says which
    scanner channels it holds and what to write."""
    import laspy
    import numpy as np

    las = laspy.LasData(laspy.LasHeader(point_format=6, version="1.4"))
    las.x, las.y, las.z = np.zeros(10), np.zeros(10), np.zeros(10)
    las.scanner_channel = np.repeat([0, 1], 5).astype(np.uint8)
    las.write(tmp_path / "mission.laz")
    (tmp_path / "calibration.toml").write_text(
        "[sensors.Left]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0, 0]\n"
        "[sensors.Right]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0, 0]\n"
    )
    text = write_project_template(tmp_path).read_text()
    assert (
        "#   mission.laz  (holds scanner channels 0, 1: name it in the files of each of its sensors, with "
        "that sensor's channel = N)" in text
    )
