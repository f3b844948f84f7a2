"""Runs that do not go to plan, on the small simulated mission (seed 7): one that finds no tie
plane, one interrupted, one killed while its workers write, a second run into a folder in use;
and the demo command, which simulates a mission of its own."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import laspy
import pytest
from helpers import digest, running_in_group

from mmsqa.pipeline import run as run_mission

#: every test here runs a stage or more on a simulated mission
pytestmark = pytest.mark.slow


def test_a_run_that_finds_no_tie_plane_is_red_and_corrects_nothing(mission, tmp_path, capsys):
    """Settings no data can meet (cells thinner than 0.5 mm against 5 mm range noise, taken as
    given, not raised to the measured noise): no tie plane, a red verdict that says what was
    measured against which threshold, and no corrected files unless forced."""
    from mmsqa.apply.stage import corrected_paths

    strict = mission.with_settings(planes={"cell_thickness": 0.0005, "from_data": False})
    # an earlier (forced) run's corrected files in the folder: they do not stay beside a red verdict
    earlier = corrected_paths(strict, tmp_path / "out" / "corrected")
    for p in earlier:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"an earlier run's corrected points")
    result = run_mission(strict, tmp_path / "out", workers=2)
    assert len(earlier) == 11 and not any(p.exists() for p in earlier)
    v = result.summary.verdict
    assert v.status == "red" and v.untrustworthy
    why = " ".join(r.text for r in v.reasons)
    assert (
        "no tie plane was found" in why
        and "cell_thickness 0.5 mm" in why
        and "thinnest tenth" in why
        and "from_data is off" in why
    )
    assert result.applied is None and not list((tmp_path / "out" / "corrected").rglob("*.*"))
    page = (tmp_path / "out" / "report" / "report.html").read_text()
    assert "verdict red" in page and "untrustworthy" in page
    forced = run_mission(strict, tmp_path / "forced", workers=2, force=True)
    assert forced.applied is not None and len(forced.applied.files) == 8
    assert all(p.is_file() for p in corrected_paths(strict, tmp_path / "forced" / "corrected"))


def test_an_interrupted_run_leaves_inputs_untouched_and_no_partial_output(
    small_mission, mission, tmp_path
):
    inputs = [str(p) for _, p in mission.all_files()] + [str(small_mission / "trajectory.sbet")]
    before = digest(inputs)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mmsqa", "run", str(small_mission), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if (out / "corrected").exists():  # the apply stage has begun: files are being written
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err.decode()
    assert b"interrupted" in err
    assert digest(inputs) == before
    assert not list(out.rglob("*.part"))
    for laz in (out / "corrected").rglob("*.laz"):  # whatever was finished is whole
        src = next(p for _, p in mission.all_files() if p.name == laz.name)
        assert len(laspy.read(laz).points) == len(laspy.read(src).points)
    assert not (out / "report" / "report.html").exists()


def test_demo_command(tmp_path, capsys):
    # pyogrio sets GDAL's and PROJ's certificate bundle in the environment when it is first
    # imported: its doing, once, not the run's (which must leave the environment as it was)
    import pyogrio  # noqa: F401
    import rasterio  # noqa: F401

    from mmsqa.cli import main

    env_before = dict(os.environ)
    assert main(["demo", str(tmp_path / "demo"), "--seed", "3", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert (
        "report:" in out
        and "check points" in out
        and "  time: " in out
        and "points per second" in out
    )
    assert "swath separation on smooth ground: largest RMS" in out
    assert (tmp_path / "demo" / "qa" / "report" / "report.html").exists()
    assert dict(os.environ) == env_before


def test_a_killed_run_leaves_no_worker_and_the_next_run_succeeds(small_mission, tmp_path):
    """SIGKILL of the main process while its workers apply the corrections: the workers die with
    it (their parent-death signal) within 2 s, the lock it held is free, and a run into the same
    folder sweeps what it left and gives the undisturbed run's result."""
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mmsqa",
            "run",
            str(small_mission),
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if list((out / "corrected" / "lidar").glob(".*.part")):  # workers are writing
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be killed"
    proc.kill()
    proc.wait(timeout=30)
    gone = False
    for _ in range(40):  # 2 s
        if not running_in_group(proc.pid):  # anyone left running in the run's process group?
            gone = True
            break
        time.sleep(0.05)
    assert gone, "worker processes outlived the killed run"
    again = subprocess.run(
        [sys.executable, "-m", "mmsqa", "run", str(small_mission), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert again.returncode == 0, again.stderr
    assert not list(out.rglob("*.part"))
    assert len(list((out / "corrected" / "lidar").glob("*.laz"))) == 8
    # and its result is an undisturbed run's (the recorded reference, on two workers)
    from fingerprint import differences, fingerprint

    ref = json.loads((Path(__file__).parent / "data" / "reference-small-seed7.json").read_text())
    assert differences(fingerprint(out), ref) == []


def test_a_second_run_into_a_folder_in_use_refuses_at_once(mission, tmp_path):
    """The output folder is locked while a run writes into it; a second run names the holder and
    writes nothing. The run that takes the lock sweeps a killed run's leftovers."""
    from mmsqa.errors import OutputError
    from mmsqa.io.lock import output_lock

    out = tmp_path / "out"
    (out / "corrected").mkdir(parents=True)
    leftover = out / "corrected" / ".pass01_S1.laz.abc123.part"
    leftover.write_bytes(b"half")
    (out / "planes" / ".patch-samples").mkdir(parents=True)
    (out / ".decoded-points").mkdir()
    (out / ".decoded-points" / "00000-1-2.points").write_bytes(b"a killed run's copy")
    with output_lock(out):
        assert not leftover.exists() and not (out / "planes" / ".patch-samples").exists()
        assert not (out / ".decoded-points").exists()
        started = time.time()
        with pytest.raises(
            OutputError, match=r"another mmsqa run is writing into this folder \(pid \d+, started"
        ):
            run_mission(mission, out)
        assert time.time() - started < 5
    assert not (out / "report").exists()
