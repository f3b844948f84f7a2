"""Control CSV, calibration TOML and ASCII trajectories: values and every error message."""

import numpy as np
import pytest

from mmsqa.core.georeference import SensorCalibration
from mmsqa.errors import ConfigError, InputError
from mmsqa.io.ascii_trajectory import read_ascii_trajectory
from mmsqa.io.calibration import read_calibration, write_calibration
from mmsqa.io.control import read_control, write_control
from mmsqa.project.settings import AsciiTrajectoryFormat

GOOD = "id,x,y,z,kind,role\nP1,691834.2,5336170.8,566.85,plane,control\nT1,691900,5336180,567,target,check\n"


def _write(tmp_path, text, name="control.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_control_reads_and_round_trips(tmp_path):
    c = read_control(_write(tmp_path, GOOD))
    assert c.ids == ("P1", "T1")
    assert c.counts() == {"plane/control": 1, "target/check": 1}
    np.testing.assert_allclose(c.sigma_h, 0.01)
    write_control(tmp_path / "b.csv", c)
    d = read_control(tmp_path / "b.csv")
    np.testing.assert_allclose(d.xyz, c.xyz)
    assert list(d.role) == ["control", "check"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "the control file is empty"),
        ("id,x,y,kind,role\n", "lacks the column"),
        ("id,x,y,z,kind,role\nP1,1,2\n", "line 2 has 3 columns"),
        ("id,x,y,z\nP1,1,2,3\n", "neither kind and role columns nor a description"),
        (
            "id,x,y,z,kind,role\nP1,1,two,3,plane,control\n",
            r"line 2 \(id P1\): a coordinate or sigma is not a number",
        ),
        ("id,x,y,z,kind,role\nP1,1,nan,3,plane,control\n", "NaN or infinite"),
        ("id,x,y,z,kind,role\nP1,1,2,3,pole,control\n", "kind 'pole' is not one of"),
        ("id,x,y,z,kind,role\nP1,1,2,3,plane,maybe\n", "role 'maybe' is not one of"),
        (
            "id,x,y,z,kind,role\nP1,1,2,3,plane,control\nP1,1,2,3,plane,check\n",
            "id 'P1' appears twice",
        ),
        (
            "id,x,y,z,kind,role,sigma_h,sigma_v\nP1,1,2,3,plane,control,0,0.01\n",
            "sigmas must be positive",
        ),
        (
            "id,x,y,z,kind,role,shape\nT1,1,2,3,target,check,triangle\n",
            r"shape 'triangle' is not one of \('disc', 'square'\)",
        ),
        ("id,x,y,z,kind,role,size\nT1,1,2,3,target,check,big\n", "size 'big' is not a number"),
        (
            "id,x,y,z,kind,role,size\nT1,1,2,3,target,check,-0.5\n",
            r"size must be a positive length \[m\], not -0.5",
        ),
    ],
)
def test_control_errors(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        read_control(_write(tmp_path, text))


def test_pnezd_with_or_without_a_header_and_kinds_and_roles_from_the_description(tmp_path):
    """Point, northing, easting, height, description: the usual survey export, usually with no
    header; the description tells targets and check points."""
    rows = "101,5336170.8,691834.2,566.85,CHK paint\n102,5336180.0,691900.0,567.0,target T2\n103,5336190,691910,567.2,kerb\n"
    for text in (
        rows,
        "P,N,E,Z,D\n" + rows,
        "Point\tNorthing\tEasting\tElevation\tDescription\n" + rows.replace(",", "\t"),
    ):
        c = read_control(_write(tmp_path, text))
        assert c.ids == ("101", "102", "103")
        np.testing.assert_allclose(c.xyz[0], [691834.2, 5336170.8, 566.85])  # x east, y north
        assert list(c.kind) == ["plane", "target", "plane"]
        assert list(c.role) == ["check", "control", "control"]


def test_the_documented_columns_without_a_header_are_told_by_their_words(tmp_path, caplog):
    """``id,x,y,z,kind,role`` with its header line left out was read as PNEZD: easting and
    northing swapped and the check point made a control point, without a word."""
    rows = "P1,691000,5334000,565,plane,check,0.005,0.008\nT2,691010,5334010,566,target,control,0.01,0.01\n"
    with caplog.at_level("WARNING", logger="mmsqa.io.control"):
        c = read_control(_write(tmp_path, rows))
    np.testing.assert_allclose(c.xyz[0], [691000.0, 5334000.0, 565.0])
    assert list(c.kind) == ["plane", "target"] and list(c.role) == ["check", "control"]
    assert c.sigma_h[0] == 0.005 and c.sigma_v[0] == 0.008
    assert "no header line; read as id,x,y,z,kind,role,sigma_h,sigma_v" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="mmsqa.io.control"):
        read_control(_write(tmp_path, "101,5336170.8,691834.2,566.85,CHK paint\n", "p.csv"))
    assert "read as point, northing, easting, height, description (PNEZD)" in caplog.text


def test_a_headerless_file_whose_lines_disagree_on_the_layout_is_refused(tmp_path):
    text = "P1,691000,5334000,565,plane,check\n102,5336180.0,691900.0,567.0,target T2\n"
    with pytest.raises(
        InputError,
        match=r"control.csv: the file has no header line, and its 5th and 6th columns "
        r"hold a kind and a role .* not on line 2, so its layout cannot be told. Add a header line",
    ):
        read_control(_write(tmp_path, text))


def test_a_control_file_with_a_header_and_no_points_is_refused(tmp_path):
    with pytest.raises(
        InputError,
        match=r"control.csv: the control file has a header line and no points. Add "
        r"the surveyed points below the header, or remove \[control\] file",
    ):
        read_control(_write(tmp_path, "id,x,y,z,kind,role,sigma_h,sigma_v\n"))


def test_any_column_order_the_project_names(tmp_path):
    text = (
        "# exported 2026-06-17\nsome header,that,is,not,ours\n5336170.8;691834.2;566.85;A1;check\n"
    )
    text = text.replace(";", ",")
    c = read_control(
        _write(tmp_path, text),
        columns=("northing", "easting", "height", "id", "description"),
        target_words="never",
    )
    assert c.ids == ("A1",) and list(c.role) == ["check"] and list(c.kind) == ["plane"]
    np.testing.assert_allclose(c.xyz[0], [691834.2, 5336170.8, 566.85])


def test_control_missing(tmp_path):
    with pytest.raises(InputError, match="the control file does not exist"):
        read_control(tmp_path / "none.csv")


def test_calibration_round_trip(tmp_path):
    cal = {"S1": SensorCalibration("S1", [0.9, -0.55, -0.45], np.radians([0.01, -10.0, 45.0]))}
    write_calibration(tmp_path / "c.toml", cal)
    back = read_calibration(tmp_path / "c.toml")
    np.testing.assert_allclose(back["S1"].lever_arm, cal["S1"].lever_arm, atol=1e-6)
    np.testing.assert_allclose(back["S1"].boresight, cal["S1"].boresight, atol=1e-10)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[sensors.S1]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0]\n",
            "boresight_deg must be a list of three",
        ),
        (
            "[sensors.S1]\nlever_arm_m = [0, 0, 0]\nboresight_deg = [0, 0, 0]\nrange = 1\n",
            "unknown key 'range' in",
        ),
        ("units = 'm'\n", "unknown key 'units' at the top level"),
        ("# nothing\n", r"no \[sensors.NAME\] tables"),
        ("[sensors.S1\n", "is not valid TOML"),
        (
            "[sensors.S1]\nlever_arm_m = [0, nan, 0]\nboresight_deg = [0, 0, 0]\n",
            "lever_arm_m must be a list of three finite",
        ),
    ],
)
def test_calibration_errors(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        read_calibration(_write(tmp_path, text, "c.toml"))


def test_ascii_trajectory_geodetic_degrees(tmp_path):
    rows = "\n".join(
        f"{288000 + 0.005 * i:.3f} 48.15 {11.58 + 1e-6 * i:.7f} 567.0 0.1 -0.2 {90 + 0.01 * i:.3f} 0.02 0.02 0.03"
        for i in range(10)
    )
    p = _write(tmp_path, "# time lat lon h r p h rms\n" + rows + "\n", "traj.txt")
    fmt = AsciiTrajectoryFormat(
        columns=(
            "time",
            "lat",
            "lon",
            "height",
            "roll",
            "pitch",
            "heading",
            "rms_north",
            "rms_east",
            "rms_down",
        )
    )
    traj, acc = read_ascii_trajectory(p, fmt)
    assert len(traj) == 10
    assert np.degrees(traj.heading[0]) == pytest.approx(90.0)
    assert np.degrees(traj.roll[0]) == pytest.approx(0.1)
    assert acc is not None and acc.total_position_rms[0] == pytest.approx(
        np.sqrt(0.02**2 * 2 + 0.03**2)
    )


def test_ascii_trajectory_projected_adjusted_time(tmp_path):
    import pyproj

    rows = "\n".join(
        f"{2423 * 604800 + 288000 + 0.005 * i - 1e9:.4f},691850.0,{5336170.0 + 0.05 * i},567.0,0,0,45"
        for i in range(5)
    )
    p = _write(tmp_path, "t,x,y,z,r,p,h\n" + rows + "\n", "traj.csv")
    fmt = AsciiTrajectoryFormat(
        columns=("time", "x", "y", "z", "roll", "pitch", "heading"),
        delimiter=",",
        skip_rows=1,
        time="adjusted-standard",
    )
    traj, acc = read_ascii_trajectory(p, fmt, pyproj.CRS("EPSG:25832"))
    assert acc is None
    assert traj.time[0] == pytest.approx(288000.0, abs=1e-4)
    assert np.degrees(traj.lat[0]) == pytest.approx(48.15, abs=1e-3)


@pytest.mark.parametrize(
    ("columns", "text", "message"),
    [
        (
            ("time", "lat", "lon", "height", "roll", "pitch"),
            "1 2 3 4 5 6\n",
            "names no 'heading' column",
        ),
        (("time", "roll", "pitch", "heading"), "1 2 3 4\n", "neither lat/lon/height nor x/y/z"),
        (
            ("time", "lat", "lon", "height", "roll", "pitch", "heading"),
            "1 2 x 4 5 6 7\n",
            "cannot read the columns",
        ),
        (
            ("time", "lat", "lon", "height", "roll", "pitch", "heading", "skip"),
            "1 2 3 4 5 6 7\n2 2 3 4 5 6 7\n",
            "the file has 7 columns, the layout names 8",
        ),
        (
            ("time", "lat", "lon", "height", "roll", "pitch", "heading"),
            "1 2 3 4 5 6 7\n2 2 nan 4 5 6 7\n",
            "line 2 holds NaN",
        ),
        (
            ("time", "x", "y", "z", "roll", "pitch", "heading"),
            "1 2 3 4 5 6 7\n2 2 3 4 5 6 7\n",
            "x/y/z columns need a CRS",
        ),
    ],
)
def test_ascii_trajectory_errors(tmp_path, columns, text, message):
    with pytest.raises(InputError, match=message):
        read_ascii_trajectory(
            _write(tmp_path, text, "t.txt"), AsciiTrajectoryFormat(columns=columns)
        )


def test_ascii_trajectory_missing(tmp_path):
    with pytest.raises(InputError, match="the trajectory file does not exist"):
        read_ascii_trajectory(tmp_path / "x.txt", AsciiTrajectoryFormat())


def test_one_serializer_for_csv_toml_and_json(tmp_path):
    import json
    import tomllib

    from mmsqa.io.serialize import plain, write_csv, write_json, write_toml

    doc = {
        "a": np.float64(1.5),
        "b": np.int64(3),
        "c": None,
        "d": [np.nan, 2.0],
        "e": np.array([1, 2]),
        "f": {"g": np.bool_(True), "h": tmp_path},
    }
    assert plain(doc)["c"] is None and plain(doc)["d"][0] is None  # JSON has no NaN
    assert "c" not in plain(doc, toml=True)  # TOML has no null
    write_toml(tmp_path / "x.toml", doc, "# a header")
    text = (tmp_path / "x.toml").read_text()
    assert text.startswith("# a header")
    back = tomllib.loads(text)
    assert back["a"] == 1.5 and back["b"] == 3 and np.isnan(back["d"][0]) and back["f"]["g"] is True
    write_json(tmp_path / "x.json", doc)
    assert json.loads((tmp_path / "x.json").read_text())["e"] == [1, 2]
    write_csv(tmp_path / "x.csv", [{"k": 0.123456, "v": None}, {"k": 2, "v": "s"}])
    assert (tmp_path / "x.csv").read_text() == "k,v\n0.1235,\n2,s\n"
    assert not list(tmp_path.glob("*.part"))


def test_target_shapes_and_sizes_round_trip(tmp_path):
    p = tmp_path / "c.csv"
    p.write_text(
        "id,x,y,z,kind,role,shape,size\nT1,1,2,3,target,check,square,0.45\nT2,1,2,3,target,check,,\n"
        "P1,4,5,6,plane,control,,\n"
    )
    c = read_control(p)
    assert c.target_shape(0, "disc") == "square" and c.target_size(0, 0.6) == 0.45
    assert (
        c.target_shape(1, "disc") == "disc" and c.target_size(1, 0.6) == 0.6
    )  # the project default
    write_control(tmp_path / "back.csv", c)
    back = read_control(tmp_path / "back.csv")
    assert (
        list(back.shape) == ["square", "", ""] and back.size[0] == 0.45 and np.isnan(back.size[1])
    )
