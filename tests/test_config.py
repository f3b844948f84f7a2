"""Strict project files: every kind of mistake is named with the file and the key."""

import pytest

from mmsqa.errors import ConfigError
from mmsqa.project.loader import from_mapping, load_project
from mmsqa.project.settings import ProjectConfig

MINIMAL = """
[project]
crs = "EPSG:25832"
[trajectory]
file = "t.sbet"
[[sensors]]
name = "S1"
files = ["*.laz"]
"""


def _load(tmp_path, text):
    p = tmp_path / "project.toml"
    p.write_text(text)
    return load_project(p)


def test_minimal_project_with_defaults(tmp_path):
    cfg = _load(tmp_path, MINIMAL)
    assert cfg.project.crs == "EPSG:25832"
    assert cfg.trajectory.format == "sbet" and cfg.trajectory.ascii.angles == "deg"
    assert cfg.sensors[0].files == ("*.laz",)
    assert cfg.time.gps_week == 0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            MINIMAL + "[project2]\n",
            r"unknown key 'project2' in the top level. Valid keys there: adjust, calibration",
        ),
        (
            MINIMAL.replace('crs = "EPSG:25832"', 'crs = "EPSG:25832"\ncolour = 1'),
            r"unknown key 'colour' in \[project\]",
        ),
        (
            MINIMAL.replace(
                'file = "t.sbet"', 'file = "t.sbet"\n[trajectory.ascii]\nangle = "deg"'
            ),
            r"unknown key 'angle' in \[trajectory.ascii\]",
        ),
        (
            MINIMAL.replace('file = "t.sbet"', 'file = "t.sbet"\nformat = "csv"'),
            "trajectory.format = 'csv' is not allowed",
        ),
        (MINIMAL.replace('file = "t.sbet"', "file = 3"), "trajectory.file must be a string"),
        (MINIMAL + "[time]\ngps_week = 2423.5\n", "time.gps_week must be a whole number"),
        (MINIMAL + "[project.x]\n", r"unknown key 'x' in \[project\]"),
        (MINIMAL.replace('name = "S1"\n', ""), r"missing required key 'sensors\[0\].name'"),
        (
            MINIMAL.replace('files = ["*.laz"]', 'files = "*.laz"'),
            r"sensors\[0\].files must be a list",
        ),
        (MINIMAL.split("[[sensors]]")[0], r"no \[\[sensors\]\] are given"),
        (MINIMAL + '[[sensors]]\nname = "S1"\nfiles = ["b.laz"]\n', "sensor names repeat"),
        (MINIMAL + "[project\n", "is not valid TOML"),
        (MINIMAL + "[project.vertical_unit]\n", "project.vertical_unit must be a number"),
        (
            MINIMAL + '[adjust]\nattitude = "sometimes"\n',
            r"adjust.attitude = 'sometimes' is not allowed.*Use bool \| 'auto'",
        ),
    ],
)
def test_project_errors(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        _load(tmp_path, text)


def test_a_project_without_a_trajectory_is_strips_as_delivered(tmp_path):
    """No [trajectory] (and no [calibration]) is no error: mmsqa run checks such strips as
    delivered (mmsqa.qa.strips); the adjustment asks for a trajectory with a message that says so."""
    cfg = _load(tmp_path, MINIMAL.replace('[trajectory]\nfile = "t.sbet"\n', ""))
    assert cfg.trajectory is None and cfg.separation.passes == "auto"


def test_the_adjustment_of_strips_without_a_trajectory_is_a_clear_error(small_mission, tmp_path):
    import dataclasses

    from mmsqa.errors import InputError
    from mmsqa.pipeline import run
    from mmsqa.project.mission import load_mission

    strips = dataclasses.replace(load_mission(small_mission), trajectory=None)
    with pytest.raises(
        InputError,
        match=r"the adjustment \(mmsqa run does the QA of strips without one\) needs a trajectory",
    ):
        run(strips, tmp_path / "out")


@pytest.mark.parametrize(("value", "want"), [('"auto"', "auto"), ("true", True), ("false", False)])
def test_attitude_is_auto_or_a_switch(tmp_path, value, want):
    assert _load(tmp_path, MINIMAL).adjust.attitude == "auto"  # the default
    got = _load(tmp_path, MINIMAL + f"[adjust]\nattitude = {value}\n").adjust.attitude
    assert got == want and type(got) is type(want)


def test_nan_is_refused():
    with pytest.raises(ConfigError, match="project.vertical_unit is NaN"):
        from_mapping(ProjectConfig, {"project": {"vertical_unit": float("nan")}}, "x.toml")


def test_bool_is_not_a_number():
    with pytest.raises(ConfigError, match="must be a number"):
        from_mapping(ProjectConfig, {"project": {"vertical_unit": True}}, "x.toml")


def test_missing_project_file(tmp_path):
    with pytest.raises(ConfigError, match="the file does not exist"):
        load_project(tmp_path / "nope.toml")
