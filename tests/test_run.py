"""The one-command run on the small simulated mission (seed 7): corrected LAZ and SBET against the
simulator's truth, the QA report in a real headless browser, `mmsqa init`, strips without a
trajectory. Runs that stop or fail: test_run_stops.py."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import tomllib
from pathlib import Path

import laspy
import numpy as np
import pyproj
import pytest

from mmsqa.pipeline import run as run_mission
from mmsqa.project.mission import load_mission

#: every test here runs a stage or more on the simulated mission
pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def run(mission, tmp_path_factory):
    # one local worker, the tasks in this process: the whole run on the single-process path,
    # and the adjustment must follow it rather than take every core
    from mmsqa.runtime.executors import LocalExecutor

    return run_mission(mission, tmp_path_factory.mktemp("run"), executor=LocalExecutor(1))


def _local(mission, las):
    return mission.point_crs.to_local(mission.frame, las.x, las.y, las.z)


def test_outputs_of_a_run(run):
    f = run.folder
    for rel in (
        "report/report.html",
        "report/summary.json",
        "report/check-accuracy.csv",
        "report/pass-pairs.csv",
        "report/run.toml",
        "corrected/trajectory.sbet",
        "corrected/apply-run.toml",
        "adjust/adjustment.toml",
        "planes/tie-planes.csv",
        "segments/segments.csv",
    ):
        assert (f / rel).stat().st_size > 0, rel
    assert len(list((f / "corrected" / "lidar").glob("*.laz"))) == 8
    summary = json.loads((f / "report" / "summary.json").read_text())
    assert summary["adjustment"]["converged"] is True
    assert summary["provenance"]["versions"]["laspy"]
    record = tomllib.loads((f / "report" / "run.toml").read_text())
    assert "worker process" in record["executor"]  # where it ran, next to the effective config
    assert "execution" in record["config"]
    # the adjustment forms its normal equations on as many processes as the executor fits
    assert record["executor"].startswith("local, 1 worker")
    assert record["decoded_once"] is True  # each file decoded once, its copy read by apply
    assert tomllib.loads((f / "adjust" / "adjust-run.toml").read_text())["workers"] == 1
    # how long each stage took, with the throughput of the whole
    took = record["seconds"]
    stages = ("segment", "planes", "adjust", "apply", "separation", "report")
    assert list(took)[: len(stages)] == list(stages) and all(took[k] > 0 for k in stages)
    assert abs(took["total"] - sum(took[k] for k in stages)) < 0.01
    assert took["points"] == run.tie_planes.points and took["points_per_second"] > 0
    assert not list(f.rglob("*.part"))
    # the calibration's precision says what it assumes, and where that is written down
    from mmsqa.report.html import PRECISION_CAVEAT

    assert PRECISION_CAVEAT in (f / "report" / "report.html").read_text()
    docs = Path(__file__).resolve().parents[1] / "docs"
    assert (docs / "precision.md").is_file() and "docs/precision.md" in PRECISION_CAVEAT


def test_the_swath_separation_of_a_run_shows_the_outage_and_its_correction(run, mission):
    """The run measures the separation between passes on smooth ground and facades, before and
    after: pass 2 (the GNSS outage) lies about 10 cm from the others before, every pass pair
    within 3 mm RMS after (1.3-2.0 mm at seed 7); the GeoTIFFs are in the project CRS and the
    report shows them in their bands."""
    import rasterio

    summary = json.loads((run.folder / "report" / "summary.json").read_text())
    swath = summary["swath_separation"]
    rows = {(r["pair"], r["surface"]): r for r in swath["pairs"]}
    assert rows[("1-2", "ground")]["rms_before_m"] > 0.05
    assert rows[("1-3", "ground")]["rms_before_m"] < 0.02
    for r in swath["pairs"]:
        assert r["cells_after"] > 100 and r["rms_after_m"] < 0.003, r
    for name in swath["images"]:
        with rasterio.open(run.folder / "report" / name) as src:
            assert pyproj.CRS.from_wkt(src.crs.to_wkt()).equals(mission.point_crs.crs)
            data = src.read(1)
            assert (data != src.nodata).sum() > 100
            if "ground-after" in name:  # 99 % of the pixels within the first band
                assert np.quantile(data[data != src.nodata], 0.99) < 0.01
    html_text = (run.folder / "report" / "report.html").read_text()
    assert "Swath separation on smooth surfaces" in html_text and "0–1 cm" in html_text
    assert (run.folder / "report" / "separation.csv").read_text().startswith("group,pair,surface")


def test_the_swath_separation_gathered_on_the_side_is_the_one_read_from_the_files(run, mission):
    """The run gathers the separation's cells where the planes stage and apply read the points;
    reading every input and every corrected file again for it gives the same numbers, to the
    last bit, and the same images."""
    from mmsqa.qa.swath import swath_separation

    read = swath_separation(
        mission, run.tie_planes.files, run.applied.folder, segmentation=run.segment.segmentation
    )
    assert [s.when for s in run.swath] == [s.when for s in read] == ["before", "after"]
    for a, b in zip(run.swath, read, strict=True):
        assert a.pairs == b.pairs and len(a.pairs) == 14
        assert (a.files, a.points, a.passes, a.density) == (b.files, b.points, b.passes, b.density)
        assert set(a.images.images) == set(b.images.images) == {"ground", "facade"}
        for name, image in a.images.images.items():
            np.testing.assert_array_equal(image, b.images.images[name])
    # the cells themselves are let go once measured: hundreds of MB on a city mission
    assert run.tie_planes.cells == () and all(f.cells == () for f in run.applied.files)


def test_the_run_states_its_verdict_inputs_and_corrected_calibration(run, mission, small_mission):
    """The small mission is healthy, has 38 check points (34 located) and states a contract in
    its [qa]: green, with nothing to look at; the inputs are listed with their checksums; the
    corrected calibration is written and brings the nominal calibration to the true one."""

    from mmsqa.io.calibration import read_calibration

    summary = json.loads((run.folder / "report" / "summary.json").read_text())
    v = summary["verdict"]
    assert v["status"] == "green" and v["reasons"] == [] and not v["untrustworthy"], v
    assert run.summary.verdict.status == "green"
    assert summary["accuracy"]["after"]["points"] >= 30
    assert summary["accuracy"]["after"]["rmse_v"] < mission.config.qa.vertical_rmse
    inputs = {r["what"]: r for r in summary["inputs"]}
    sbet = small_mission / "trajectory.sbet"
    assert inputs["trajectory"]["sha256"] == hashlib.sha256(sbet.read_bytes()).hexdigest()
    assert sum(r["what"].startswith("point cloud") for r in summary["inputs"]) == 8
    fixed = read_calibration(run.folder / "corrected" / "calibration.toml")
    true = read_calibration(small_mission / "truth" / "calibration.toml")
    for name in ("S1", "S2"):
        before = np.degrees(
            np.abs(mission.calibration[name].boresight - true[name].boresight)
        ).max()
        after = np.degrees(np.abs(fixed[name].boresight - true[name].boresight)).max()
        assert before > 0.04 and after < 0.01
        assert np.abs(fixed[name].lever_arm - true[name].lever_arm)[:2].max() < 0.005


def test_a_run_is_judged_again_with_other_tolerances(run, tmp_path, capsys):
    """`mmsqa report` judges the run's summary again: a 1 mm vertical class fails it (red, exit 3
    under --strict), and the report's verdict block says so; a generous class passes it."""
    import shutil

    from mmsqa.cli import main

    copy = tmp_path / "run"
    shutil.copytree(run.folder / "report", copy / "report")
    assert main(["report", str(copy), "--vertical-rmse", "0.001", "--strict"]) == 3
    out = capsys.readouterr().out
    assert (
        out.startswith("QA verdict: RED: fails the tolerances")
        and "exceeds the 0.1 cm class" in out
    )
    html_text = (copy / "report" / "report.html").read_text()
    assert "verdict red" in html_text and html_text.count("id='verdict'") == 1
    assert (
        json.loads((copy / "report" / "summary.json").read_text())["verdict"]["qa"]["vertical_rmse"]
        == 0.001
    )
    code = main(
        [
            "report",
            str(copy),
            "--vertical-rmse",
            "0.05",
            "--horizontal-rmse",
            "0.05",
            "--relative-rmse",
            "0.02",
            "--strict",
        ]
    )
    assert code == 0
    assert "QA verdict: GREEN" in capsys.readouterr().out
    assert "verdict green" in (copy / "report" / "report.html").read_text()


def test_outputs_are_those_recorded(run):
    """The corrected LAZ, the corrections and every number of the summary, as recorded by
    ``tests/fingerprint.py``: bit for bit on the machine that recorded them (checked by hand:
    ``python tests/fingerprint.py RUN --against tests/data/reference-small-seed7.json``), within
    a tight tolerance here (BLAS kernels differ between machines). Recorded before the stages
    became verbs with frozen results (the refactor left every number as it was), and again when
    the check statistics became ASPRS Edition 2's (the 2014 figures left the summary; every other
    number, the coordinates and the corrections unchanged), and again when the adjustment came
    to stop at the parameters whose step is below the tolerance (one corrected point of 1.5
    million moved by one unit of its grid, the corrections by 4.5e-10 m at most) and the swath
    separation's cell planes came from compiled Jacobi rotations (its statistics in the last
    bits; the separation was not recorded before), and again when the held common vertical
    lever arm lost its standard deviation (NaN in the corrections and the summary; nothing
    else changed). A change that means to alter the results
    records a new reference: ``python tests/fingerprint.py RUN > tests/data/...``."""
    from fingerprint import differences, fingerprint

    ref = json.loads((Path(__file__).parent / "data" / "reference-small-seed7.json").read_text())
    assert differences(fingerprint(run.folder), ref) == []


def test_corrected_laz_differs_only_in_coordinates_and_matches_the_truth(
    run, mission, small_mission
):
    before, after = [], []
    for _, path in mission.all_files():
        src = laspy.read(path)
        out = laspy.read(run.folder / "corrected" / "lidar" / path.name)
        truth = laspy.read(small_mission / "truth" / "lidar" / path.name)
        assert out.header.point_format.id == src.header.point_format.id
        assert len(out.points) == len(src.points)
        for dim in src.point_format.dimension_names:
            if dim not in ("X", "Y", "Z"):
                assert np.array_equal(np.asarray(src[dim]), np.asarray(out[dim])), dim
        assert [v.record_id for v in out.header.vlrs] == [v.record_id for v in src.header.vlrs]
        assert out.header.parse_crs() == src.header.parse_crs()
        t = _local(mission, truth)
        before.append(_local(mission, src) - t)
        after.append(_local(mission, out) - t)
    rms = lambda d: float(np.sqrt((np.concatenate(d) ** 2).sum(axis=1).mean()))  # noqa: E731
    # every point, the 5 mm range noise included
    assert rms(before) > 0.05 and rms(after) < 0.015


def test_corrected_trajectory_matches_the_truth(run, mission, small_mission):
    from mmsqa.io.calibration import read_calibration
    from mmsqa.io.sbet import read_sbet

    frame, geo = mission.frame, mission.point_crs.geodetic
    truth = read_sbet(small_mission / "truth" / "trajectory.sbet").in_frame(frame, geo)
    fixed = read_sbet(run.folder / "corrected" / "trajectory.sbet").in_frame(frame, geo)
    seg = run.segment.segmentation
    t = np.concatenate([np.arange(a, b, 0.1) for a, b in seg.intervals])
    want = truth.pose_at(t).position
    true_cal = read_calibration(small_mission / "truth" / "calibration.toml")
    common = np.mean(
        [true_cal[s].lever_arm[2] - mission.calibration[s].lever_arm[2] for s in true_cal]
    )
    want[:, 2] -= common  # the vertical lever arm common to the sensors: in the height
    err = fixed.pose_at(t).position - want
    assert np.sqrt((err**2).sum(axis=1).mean()) < 0.015


def test_separation_to_control_goes_from_centimetres_to_about_one(run):
    s = run.summary.separations["control"]
    # the control's own survey error (1 cm) and the targets' location (2 cm a look) included
    assert s["rms_before"] > 0.03 and s["rms_after"] < 0.02
    c = run.summary.accuracy["after"]
    assert c["points"] >= 3 and c["rmse_v_measured"] < 0.02
    # Edition 2: the checkpoints' own survey accuracy (1 cm here) is counted in quadrature
    assert c["rmse_v"] == pytest.approx(np.hypot(c["rmse_v_measured"], c["rmse_v_survey"]))
    assert c["rmse_v_survey"] == pytest.approx(0.01)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium)")
def test_report_renders_in_a_headless_browser_with_every_figure(run, tmp_path):
    page = run.folder / "report" / "report.html"
    text = page.read_text()
    assert "http://" not in text and "https://" not in text  # nothing to fetch
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--virtual-time-budget=10000",
        "--dump-dom",
        page.as_uri(),
    ]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    n = text.count("<img ")
    assert n >= 6  # segments, corrections, separation over time and histograms, pass pairs, map
    assert f"figures visible: {n} of {n}; at the top: verdict" in dom  # the verdict comes first
    assert text.index("id='verdict'") < text.index("<h1>")


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (apt-get install chromium)")
def test_the_printed_report_ends_no_page_with_a_heading(run, tmp_path):
    """Printed to PDF by headless Chromium, read back page by page (pypdf): no page ends with a
    heading (one in the bottom band of its page with no text below it there); each stays with
    what it heads (without its print styling the report strands two)."""
    import html
    import re

    from pypdf import PdfReader

    page = run.folder / "report" / "report.html"
    pdf = tmp_path / "report.pdf"
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--no-pdf-header-footer",
        f"--print-to-pdf={pdf}",
        page.as_uri(),
    ]
    subprocess.run(cmd, capture_output=True, timeout=120, check=True)
    headings = {
        html.unescape(h).strip() for h in re.findall(r"<h[23][^>]*>(.*?)</h[23]>", page.read_text())
    }
    pages = PdfReader(pdf).pages
    assert len(pages) >= 4
    # where every heading and every other text sits on its page, from the bottom (0) to the top (1)
    placed: list[tuple[int, str, float]] = []
    lowest_text: dict[int, float] = {}  # per page, the lowest text that is not a heading
    for k, p in enumerate(pages):
        height = float(p.mediabox.height)

        def visit(text, cm, tm, font, size, k=k, height=height):
            y = (tm[5] * cm[3] + cm[5]) / height
            if text.strip() in headings:
                placed.append((k, text.strip(), y))
            elif text.strip():
                lowest_text[k] = min(lowest_text.get(k, 1.0), y)

        p.extract_text(visitor_text=visit)
    assert len({t for _, t, _ in placed}) == len(headings) >= 10
    # a heading in the page's bottom band with no text below it ends the page (higher up, what
    # follows it may be a figure, which has no text)
    stranded = [
        (k, t, round(y, 2))
        for k, t, y in placed
        if y < 0.15 and lowest_text.get(k, 1.0) > y - 0.005
    ]
    assert not stranded, stranded


def test_the_geopackage_opens_in_the_project_crs(run, mission):
    """report/qa.gpkg, read as SQLite (the GeoPackage tables) and with pyogrio (GDAL): four
    layers in the project's CRS, the control at its surveyed position with its separations."""
    import sqlite3

    import pyogrio
    import shapely
    from pyogrio.raw import read

    path = run.folder / "report" / "qa.gpkg"
    with sqlite3.connect(path) as con:
        layers = dict(con.execute("select table_name, srs_id from gpkg_contents").fetchall())
        srs = dict(
            con.execute(
                "select srs_id, organization_coordsys_id from gpkg_spatial_ref_sys"
            ).fetchall()
        )
    assert set(layers) == {"trajectory", "segments", "tie_planes", "control"}
    epsg = mission.point_crs.crs.to_epsg()
    assert epsg == 25832 and all(srs[s] == epsg for s in layers.values())
    info = {t: pyogrio.read_info(path, layer=t) for t in layers}
    assert info["control"]["features"] == len(mission.control)
    assert info["tie_planes"]["features"] == len(run.adjustment.tie_planes)
    assert info["segments"]["features"] == len(run.segment.segmentation.segments)
    assert (
        info["trajectory"]["geometry_type"] == "LineString Z"
        and info["trajectory"]["features"] > 50
    )
    meta, _, geometry, values = read(path, layer="control")
    field = dict(zip(meta["fields"], values, strict=True))
    points = shapely.get_coordinates(shapely.from_wkb(geometry), include_z=True)
    np.testing.assert_allclose(points, mission.control.xyz, atol=1e-6)
    assert list(field["id"]) == list(mission.control.ids)
    after = np.asarray(field["separation_after_mm"], float)[np.asarray(field["role"]) == "check"]
    assert np.nanmax(after) < 60 and np.isfinite(after).sum() >= 30  # mm, every located check point


def test_apply_refuses_to_overwrite_an_input(mission, run):
    from mmsqa.apply.correct import apply_file
    from mmsqa.errors import OutputError

    _, path = mission.all_files()[0]
    with pytest.raises(OutputError, match="refusing to overwrite an input file"):
        apply_file(mission, run.adjustment.corrections, path, path)


def test_the_cells_apply_gathers_are_those_of_the_corrected_file_read_back(mission, run, tmp_path):
    """Apply gathers the corrected points' cells from the integers it writes, scaled as laspy
    scales them: the same cells, to the bit, as the corrected file streamed again."""
    from mmsqa.apply.correct import apply_file
    from mmsqa.qa.gather import file_cells
    from mmsqa.qa.swath import cells_plan

    plan = cells_plan(mission)
    assert plan is not None and not plan.split
    sensor, path = mission.all_files()[0]
    done = apply_file(
        mission,
        run.adjustment.corrections,
        path,
        tmp_path / path.name,
        sensors=[sensor],
        cells=plan,
    )
    again = file_cells(tmp_path / path.name, 0, sensor, 1, plan.frame, plan.config)
    assert done.rms_shift > 0.01  # centimetres moved
    assert len(done.cells) == len(again) == 1 and done.cells[0].keys.size > 100
    for name in ("keys", "count", "centroid", "normal", "rms", "owned"):
        assert np.array_equal(getattr(done.cells[0], name), getattr(again[0], name)), name


def test_apply_reads_a_files_decoded_copy_to_the_same_bytes(mission, run, tmp_path):
    """Apply read from a file's decoded copy writes the bytes it writes from the LAZ, and what
    it reads is the copy's: a copy whose X is one unit more gives X one unit more, the rest the
    same (but for a unit where the millimetre moved rounds the shift the other way). The run's
    own copies are gone when it ends."""
    from mmsqa.apply.correct import apply_file
    from mmsqa.io.decoded import DECODED_FOLDER, read_records
    from mmsqa.io.las import LasSource

    assert not (run.folder / DECODED_FOLDER).exists()
    sensor, path = mission.all_files()[0]
    copy = mission.decoded_copy(tmp_path / "decoded", path)
    with LasSource.open(path, decoded=copy, keep=True) as src:
        for _ in src.chunks():
            pass
    corr = run.adjustment.corrections
    from_copy, from_laz = tmp_path / "copy" / path.name, tmp_path / "laz" / path.name
    apply_file(mission, corr, path, from_copy, sensors=[sensor], decoded=copy)
    apply_file(mission, corr, path, from_laz, sensors=[sensor])
    assert from_copy.read_bytes() == from_laz.read_bytes()
    with LasSource.open(path) as src, open(copy, "rb") as fh:
        records = read_records(fh, src.header, 0, src.point_count)
    records.X = np.asarray(records.X) + 1
    copy.write_bytes(records.array.tobytes())
    apply_file(mission, corr, path, from_copy, sensors=[sensor], decoded=copy)
    a, b = laspy.read(from_copy), laspy.read(from_laz)
    moved = [np.asarray(a[d], np.int64) - np.asarray(b[d], np.int64) for d in "XYZ"]
    assert (moved[0] == 1).mean() > 0.99 and all(np.abs(m).max() <= 1 for m in moved[1:])
    assert np.abs(moved[0] - 1).max() <= 1 and (moved[1] == 0).mean() > 0.99
    assert np.array_equal(a.gps_time, b.gps_time) and np.array_equal(a.intensity, b.intensity)


def test_cli_apply_checks_its_file_arguments(small_mission, run, capsys):
    from mmsqa.cli import main

    code = main(
        [
            "apply",
            str(small_mission),
            "--corrections",
            str(run.folder / "adjust" / "corrections.npz"),
            "--file",
            "nonsense.laz",
        ]
    )
    assert code == 2
    assert "must be SENSOR=PATH" in capsys.readouterr().err


def test_init_writes_a_project_that_loads(small_mission, tmp_path):
    from mmsqa.errors import OutputError
    from mmsqa.project.init import write_project_template
    from mmsqa.project.loader import load_project

    data = tmp_path / "survey"
    shutil.copytree(
        small_mission, data, ignore=shutil.ignore_patterns("project.toml", "truth", "qa")
    )
    path = write_project_template(data)
    cfg = load_project(path)
    assert {s.name for s in cfg.sensors} == {"S1", "S2"}
    assert all(len(s.files) == 4 for s in cfg.sensors)
    assert "# rms_jump = 0.005" in path.read_text()  # every setting documented
    m = load_mission(path)
    assert len(m.all_files()) == 8
    with pytest.raises(OutputError, match="a project file is there already"):
        write_project_template(data)


def test_corrected_trajectory_keeps_the_imu_fields(run, mission, tmp_path):
    """The corrected SBET keeps the recorded body accelerations and angular rates (the
    simulator writes zeros there, so the test gives the recorded trajectory some)."""
    import dataclasses
    import shutil

    from mmsqa.apply.correct import apply_trajectory
    from mmsqa.io.sbet import read_sbet, write_sbet
    from mmsqa.project.mission import load_mission

    copy = tmp_path / "m"
    shutil.copytree(mission.root, copy, ignore=shutil.ignore_patterns("mmsqa-out", "truth"))
    traj = read_sbet(copy / "trajectory.sbet")
    rng = np.random.default_rng(2)
    traj = dataclasses.replace(
        traj,
        acceleration=rng.normal(0, 1, (len(traj), 3)),
        angular_rate=rng.normal(0, 0.1, (len(traj), 3)),
    )
    write_sbet(copy / "trajectory.sbet", traj)
    out = apply_trajectory(load_mission(copy), run.adjustment.corrections, tmp_path / "fixed.sbet")
    back = read_sbet(out)
    np.testing.assert_array_equal(back.acceleration, traj.acceleration)
    np.testing.assert_array_equal(back.angular_rate, traj.angular_rate)


def _without_trajectory(small_mission, folder):
    """The small mission's project file with no [trajectory] and no [calibration]: strips as
    delivered (the simulator numbers each pass in point_source_id)."""
    import re

    text = (small_mission / "project.toml").read_text()
    text = re.sub(r"\[trajectory\][^\[]*", "", text)
    text = re.sub(r"\[calibration\][^\[]*", "", text)
    assert "[trajectory]" not in text and "lidar/" in text
    folder.mkdir()
    for name in ("control.csv", "lidar"):
        (folder / name).symlink_to(small_mission / name)
    (folder / "project.toml").write_text(text)
    return folder


def test_strips_without_a_trajectory_are_checked_as_delivered(run, small_mission, tmp_path, capsys):
    """The same mission with no trajectory: nothing is calibrated (the report says so), the
    swath separation finds pass 2 (the GNSS outage) 10 cm off the others, which fails the
    project's 1 cm relative tolerance (red, but not untrustworthy), and the check points as
    delivered are what the full run measured before its adjustment."""
    from mmsqa.cli import main
    from mmsqa.report.strips import NOT_CHECKED

    folder = _without_trajectory(small_mission, tmp_path / "strips")
    assert main(["run", str(folder), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "swath separation on smooth ground" in out and "check points as delivered" in out
    s = json.loads((folder / "qa" / "report" / "summary.json").read_text())
    assert s["trajectory"] is False and s["verdict"]["status"] == "red"
    assert not s["verdict"]["untrustworthy"]
    texts = [r["text"] for r in s["verdict"]["reasons"]]
    assert NOT_CHECKED in texts
    assert any(t.startswith("pass pair 1-2: the swath separation on smooth ground") for t in texts)
    rows = {(r["pair"], r["surface"]): r for r in s["swath_separation"]["pairs"]}
    full = {(r["pair"], r["surface"]): r for r in run.summary.swath_separation["pairs"]}
    assert rows[("1-2", "ground")]["rms_before_m"] == pytest.approx(
        full[("1-2", "ground")]["rms_before_m"], rel=1e-6
    )
    # the full run sets aside one point whose looks disagree after its adjustment (34 and 33
    # points): as delivered looks disagree because the passes do, and none is set aside
    mine, before = s["accuracy"]["delivered"], run.summary.accuracy["before"]
    assert before["points"] <= mine["points"] <= before["points"] + 2 and before["points"] >= 30
    for comp in ("h", "v"):  # 3.75 / 5.75 cm against 3.79 / 5.73
        assert mine[f"rmse_{comp}_measured"] == pytest.approx(
            before[f"rmse_{comp}_measured"], rel=0.05
        )
    html_text = (folder / "qa" / "report" / "report.html").read_text()
    assert "strips without a trajectory" in html_text and "What was checked" in html_text
    assert not (folder / "qa" / "corrected").exists()


def test_airborne_strips_in_one_file_say_what_could_not_be_checked(tmp_path, capsys):
    """autzen-thin.las (../shared/data): nine flight lines in one file, no trajectory, a few
    points per 100 m2: told apart by point_source_id, too sparse for a swath separation; the
    report says so with the density measured and what to change, and the verdict is amber."""
    from conftest import shared_file

    from mmsqa.cli import main

    las = shared_file("pdal", "autzen-thin.las")
    (tmp_path / "project.toml").write_text(
        f'[project]\nname = "autzen"\ncrs = "EPSG:2992"\n\n[[sensors]]\nname = "ALS"\nfiles = ["{las}"]\n'
    )
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "qa")]) == 0
    s = json.loads((tmp_path / "qa" / "report" / "summary.json").read_text())
    assert s["verdict"]["status"] == "amber"
    said = " | ".join(r["text"] for r in s["verdict"]["reasons"])
    assert "no smooth surface is seen by two passes (9 passes: 7326 (ALS)" in said
    assert "points per square metre of its footprint" in said and "set [separation] cell" in said
    assert "no control or check points are given" in said
    assert (tmp_path / "qa" / "report" / "report.html").stat().st_size > 0
    # judged again with a stated contract, by its own rules: still amber, no longer "no tolerance"
    assert main(["report", str(tmp_path / "qa"), "--vertical-rmse", "0.1"]) == 0
    again = json.loads((tmp_path / "qa" / "report" / "summary.json").read_text())["verdict"]
    assert again["status"] == "amber" and not any(
        "no tolerance" in r["text"] for r in again["reasons"]
    )


def test_the_residual_map_is_on_the_projects_map_with_the_trajectory_ids_and_a_scale(run, mission):
    from matplotlib.offsetbox import AnchoredOffsetbox

    from mmsqa.report.qa_figures import residual_figure

    fig = residual_figure(run.adjustment, mission)
    ax = fig.axes[0]
    labels = {t.get_text() for t in ax.texts}
    seen = {s.id for s in run.adjustment.separations}
    assert seen and seen <= labels  # every located control and check point named
    assert mission.point_crs.crs.name in ax.get_xlabel()
    assert {"trajectory", "tie planes", "control points", "check points"} <= {
        t.get_text() for t in ax.get_legend().get_texts()
    }
    assert any(isinstance(a, AnchoredOffsetbox) for a in ax.artists)  # the scale bar
    # on the map: the trajectory's line lies in the CRS's coordinates less a round origin
    line = ax.get_lines()[0].get_xydata()
    assert 0 <= line[:, 0].min() < 100 and 0 <= line[:, 1].min() < 100


def test_a_single_airborne_strip_says_it_holds_one_pass(tmp_path):
    """leeward's points.las (../shared/data), one strip (point_source_id 36), given without its
    trajectory: the report says the relative accuracy needs two passes, and nothing else fails."""
    from conftest import shared_file

    from mmsqa.cli import main

    las = shared_file("leeward", "points.las")
    (tmp_path / "project.toml").write_text(
        f'[project]\nname = "leeward"\n\n[[sensors]]\nname = "ALS"\nfiles = ["{las}"]\n'
    )
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "qa")]) == 0
    s = json.loads((tmp_path / "qa" / "report" / "summary.json").read_text())
    said = " | ".join(r["text"] for r in s["verdict"]["reasons"])
    assert s["verdict"]["status"] == "amber"
    assert "the relative accuracy is not checked: the points hold one pass (36 (ALS))" in said


def test_the_held_common_vertical_lever_arm_has_no_standard_deviation_anywhere(run):
    """The sensors' common vertical lever arm is a datum (lever_arm_vertical = "relative"): no
    ± for it in the tables, the summary, the report or the corrected calibration, which say
    it is held; the difference the data determine between the two sensors has its own."""
    import csv
    import tomllib

    f = run.folder
    rows = {r["parameter"]: r for r in csv.DictReader(open(f / "adjust" / "parameters.csv"))}
    for s in ("S1", "S2"):
        z = rows[f"lever arm z {s}"]
        assert z["std"] == "" and z["determined"].startswith("relative: common part held")
        assert rows[f"lever arm x {s}"]["determined"] == "estimated"
        assert float(rows[f"lever arm x {s}"]["std"]) > 0
    diff = rows["lever arm z S2 - S1"]
    assert diff["group"] == "lever arm differences" and diff["determined"].startswith("estimated")
    doc = tomllib.loads((f / "adjust" / "adjustment.toml").read_text())
    assert "held at the installation value" in doc["sensors"]["S1"]["held"]["lever arm z"]
    std = doc["lever_arm_differences"]["lever arm z S2 - S1"]["std_m"]
    assert 0 < std < 0.01 and abs(std - float(diff["std"])) <= 5e-5  # the CSV: 4 decimals
    estimates = run.adjustment.sensor_estimates()
    assert all(e.held == ("lever arm z",) for e in estimates.values())
    assert [d["parameter"] for d in run.adjustment.datum_differences()] == ["lever arm z S2 - S1"]
    report = (f / "report" / "report.html").read_text()
    assert report.count("common part held *") == 2 and "lever arm z S2 - S1" in report
    assert "held at the installation value" in report
    calibration = (f / "corrected" / "calibration.toml").read_text()
    assert "common vertical lever arm is held at the installation" in calibration
    summary = json.loads((f / "report" / "summary.json").read_text())
    held = [p for p in summary["calibration"] if p["parameter"].startswith("lever arm z")]
    assert len(held) == 2 and all(p["std"] is None for p in held)
