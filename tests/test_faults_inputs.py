"""Bad inputs as a new user brings them, run as the user runs them (`python -m mmsqa run` in a
process of its own) on one worker, on two, and on a Dask cluster: each ends with the same
one-line message naming the file, the problem and the fix, the documented exit code, its
inputs byte-identical, nothing half-written, no process of the run left 2 s after it ends, and
within twice the undisturbed run's time. Four of these once broke the pool of worker processes
(an input error raised in a worker did not unpickle): two hung for ever, two were said to be a
worker killed for memory. Built from pass 1 of the small simulated mission (the `copy`
fixture), one thing changed."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import laspy
import numpy as np
import pytest
from conftest import pass_one
from helpers import digest, running_in_group

from mmsqa.core.gpstime import ADJUSTED_OFFSET, SECONDS_PER_WEEK
from mmsqa.io.sbet import SBET_DTYPE
from mmsqa.io.smrmsg import SMRMSG_DTYPE

pytestmark = pytest.mark.slow


def _lidar(folder: Path) -> list[Path]:
    return sorted((folder / "lidar").glob("*.laz"))


def _middle(folder: Path) -> float:
    """The middle of pass 1's point times, in GPS seconds of week."""
    t = laspy.read(_lidar(folder)[0]).gps_time
    return float(np.mod((t.min() + t.max()) / 2 + ADJUSTED_OFFSET, SECONDS_PER_WEEK))


def sbet_half(folder: Path) -> None:
    rec = np.fromfile(folder / "trajectory.sbet", SBET_DTYPE)
    rec[rec["time"] <= _middle(folder)].tofile(folder / "trajectory.sbet")


def smrmsg_half(folder: Path) -> None:
    rec = np.fromfile(folder / "trajectory.smrmsg", SMRMSG_DTYPE)
    rec[rec["time"] <= _middle(folder)].tofile(folder / "trajectory.smrmsg")


def week_off(folder: Path) -> None:
    t = laspy.read(_lidar(folder)[0]).gps_time
    week = int((float(t.min()) + ADJUSTED_OFFSET) // SECONDS_PER_WEEK)
    for p in _lidar(folder):
        las = laspy.read(p)
        las.gps_time = las.gps_time + SECONDS_PER_WEEK
        las.write(p)
    text = (folder / "project.toml").read_text()
    assert "[time]" not in text
    (folder / "project.toml").write_text(f"{text}\n[time]\ngps_week = {week}\n")


def time_bit(folder: Path) -> None:
    for p in _lidar(folder):
        las = laspy.read(p)
        las.header.global_encoding.gps_time_type = laspy.header.GpsTimeType.WEEK_TIME
        las.write(p)


def format_0(folder: Path) -> None:
    p = _lidar(folder)[1]
    laspy.convert(laspy.read(p), point_format_id=0).write(p)


def control_header_only(folder: Path) -> None:
    first = (folder / "control.csv").read_text().splitlines()[0]
    (folder / "control.csv").write_text(first + "\n")


def control_ambiguous(folder: Path) -> None:
    """No header line, and one line in PNEZD among lines in the documented columns."""
    lines = (folder / "control.csv").read_text().splitlines()[1:]
    f = lines[2].split(",")
    lines[2] = ",".join([f[0], f[2], f[1], f[3], "paint mark"])
    (folder / "control.csv").write_text("\n".join(lines) + "\n")


CASES = {
    "sbet_half": (
        sbet_half,
        r"lidar/pass01_S1.laz: \d+ of \d+ point times .* fall outside the trajectory "
        r".*trajectory.sbet .*Check that trajectory and point cloud belong to the same mission",
    ),
    "smrmsg_half": (
        smrmsg_half,
        r"trajectory.smrmsg: the accuracy file covers .* but the lasers are on from "
        r".* \(in pass01_S1.laz\). Give the accuracy file \(SMRMSG\)",
    ),
    "week_off": (
        week_off,
        r"lidar/pass01_S1.laz: \d+ of \d+ point times \(89\d+.* fall outside the "
        r"trajectory .*set \[time\] gps_week",
    ),
    "time_bit": (
        time_bit,
        r"lidar/pass01_S1.laz: the header's global encoding says the point times are GPS "
        r"seconds of the week, but they reach \d+ s.*Set bit 0 \(GPS time type\)",
    ),
    "format_0": (
        format_0,
        r"lidar/pass01_S2.laz: point format 0 has no GPS time. mmsqa needs per-point GPS "
        r"time: export with point format 1, 3, 5 or 6-10",
    ),
    "control_header_only": (
        control_header_only,
        r"control.csv: the control file has a header line and no "
        r"points. Add the surveyed points",
    ),
    "control_ambiguous": (
        control_ambiguous,
        r"control.csv: the file has no header line, and its 5th and 6th "
        r"columns hold a kind and a role .* on line 3",
    ),
}


def _inputs(folder: Path) -> list[Path]:
    return sorted(
        p for p in folder.rglob("*") if p.is_file() and "out" not in p.relative_to(folder).parts
    )


def _run(folder: Path, *execution: str) -> tuple[int, str, float]:
    """`mmsqa run` in a process (and process group) of its own: its exit code, its stderr and
    its time [s]; it and every process it started are gone 2 s after it ended."""
    start = time.monotonic()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mmsqa",
            "run",
            str(folder),
            "--out",
            str(folder / "out"),
            *execution,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        _, err = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("the run hangs") from None
    took = time.monotonic() - start
    deadline = time.monotonic() + 2.0
    while running_in_group(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = running_in_group(proc.pid)
    if left:
        os.killpg(proc.pid, signal.SIGKILL)
    assert not left, f"processes of the run left 2 s after it ended: {left}"
    return proc.returncode, err, took


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c


@pytest.fixture(scope="module")
def undisturbed(small_mission, tmp_path_factory) -> float:
    """The time of the run that nothing disturbs, on two workers, of the folder the cases copy."""
    folder = pass_one(small_mission, tmp_path_factory.mktemp("undisturbed") / "m")
    code, err, took = _run(folder, "--workers", "2")
    assert code == 0, err
    return took


@pytest.mark.parametrize("execution", ["1", "2", "dask"])
@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_input_is_one_clear_message_on_every_executor(
    copy, case, execution, undisturbed, request
):
    damage, said = CASES[case]
    damage(copy)
    before = digest(_inputs(copy))
    if execution == "dask":
        args = ["--scheduler", request.getfixturevalue("cluster").scheduler_address]
    else:
        args = ["--workers", execution]
    code, err, took = _run(copy, *args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mmsqa: error: "), err
    assert re.search(said, lines[0]), lines[0]
    assert digest(_inputs(copy)) == before, "an input changed"
    out = copy / "out"
    assert not list(out.rglob("*.part")) and not (out / "corrected").exists()
    assert took < 2 * undisturbed, f"{took:.1f} s against {undisturbed:.1f} s undisturbed"


def test_control_far_from_the_mission_is_a_warning_on_stderr(copy):
    """Two control points 7 km east and one with easting and northing swapped: the run goes on,
    and stderr names them with their distances and the likely causes (the verdict notes them
    too; one whose axes alone are swapped is said to be so: test_mission)."""
    lines = (copy / "control.csv").read_text().splitlines()
    for k in (1, 4):
        f = lines[k].split(",")
        f[1] = f"{float(f[1]) + 7000.0:.4f}"
        lines[k] = ",".join(f)
    f = lines[6].split(",")
    lines[6] = ",".join([f[0], f[2], f[1], *f[3:]])
    (copy / "control.csv").write_text("\n".join(lines) + "\n")
    ids = [lines[k].split(",")[0] for k in (1, 4, 6)]
    code, err, _ = _run(copy, "--workers", "2")
    assert code == 0, err
    warned = [
        line for line in err.splitlines() if line.startswith("WARNING") and "control points" in line
    ]
    assert len(warned) == 1, err
    assert re.search(
        rf"control.csv: 3 control points lie further than 100 m from every pass: {ids[0]} "
        rf"\(\d+ m\), {ids[1]} \(\d+ m\), {ids[2]} \(\d+ m\); likely causes: a wrong CRS",
        warned[0],
    )
