"""Faults made real, as an operator meets them: an output folder nobody may write (an immutable
folder: CI runs as root, so permissions alone would not stop it), a disk too small (a real tmpfs),
each a one-line message with the documented exit code, inputs untouched, nothing half-written
under a final name. Once the fault is gone, the same command gives the undisturbed result. Skipped where the machine
cannot make the fault (no chattr, no mount).

Elsewhere, the other faults of the catalogue: a write that fails mid-file (a file-size limit,
``test_io_las``), an output path that is a file, a truncated corrections file, a worker killed for
memory (``test_cli``), a file with no points or in two sensors, a disk too small for the files
(``test_mission``), two runs at once and a SIGKILL of a running run (``test_run``)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import laspy
import numpy as np
import pytest
from helpers import digest

from mmsqa.cli import main

pytestmark = pytest.mark.slow


def _inputs(folder: Path) -> list[Path]:
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file() and "truth" not in p.parts and "qa" not in p.parts
    )


@pytest.fixture
def immutable(tmp_path):
    """A folder that nobody, root included, may write into (chattr +i), undone after the test."""
    folder = tmp_path / "locked"
    folder.mkdir()
    if subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not possible on this file system")
    yield folder
    subprocess.run(["chattr", "-i", str(folder)], check=True)


def _reference() -> dict:
    return json.loads((Path(__file__).parent / "data" / "reference-small-seed7.json").read_text())


def test_an_output_folder_nobody_may_write_is_a_message(small_mission, immutable, capsys):
    """... before any work, leaving nothing behind (that a run into a folder after a failed one
    gives the undisturbed result is the killed run's test, test_run.py)."""
    before = digest(_inputs(small_mission))
    code = main(["run", str(small_mission), "--out", str(immutable / "out"), "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("mmsqa: error: ") and "locked" in err and "Operation not permitted" in err
    assert digest(_inputs(small_mission)) == before
    assert not list(immutable.iterdir())


@pytest.fixture
def small_disk(tmp_path):
    """A real 4 MB file system (tmpfs), unmounted after the test."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"no tmpfs can be mounted here ({done.stderr.decode().strip()})")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


def test_a_disk_too_small_for_the_corrected_files_refuses_with_the_numbers(
    small_mission, mission, planes, tmp_path, small_disk, capsys
):
    """`mmsqa apply` onto a 4 MB disk for 15 MB of corrected files: refused before writing."""
    from mmsqa.adjustment.stage import adjust
    from mmsqa.segmentation.segments import segment_mission

    corrections = adjust(mission, planes.samples, segment_mission(mission)).corrections
    saved = tmp_path / "corrections.npz"
    corrections.save(saved)
    before = digest(_inputs(small_mission))
    code = main(
        [
            "apply",
            str(small_mission),
            "--corrections",
            str(saved),
            "--out",
            str(small_disk / "corrected"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "the corrected files need about" in err and "MB free; free some space" in err
    assert not list((small_disk / "corrected").rglob("*.laz")) and not list(
        small_disk.rglob("*.part")
    )
    assert digest(_inputs(small_mission)) == before
    # onto a disk with room, the same command writes the undisturbed run's corrected files
    from fingerprint import _hash

    room = tmp_path / "room"
    assert main(["apply", str(small_mission), "--corrections", str(saved), "--out", str(room)]) == 0
    for name, want in _reference()["files"].items():
        las = laspy.read(room / "lidar" / name)
        xyz = np.column_stack([np.asarray(las.X), np.asarray(las.Y), np.asarray(las.Z)])
        assert _hash(xyz) == want["hash"], name
