"""A LAZ file's points decoded once and kept for a run's later reads (mmsqa.io.decoded): the copy
gives the very records the LAZ does, is taken only when whole and of the file as it is, and the
stages that read it (the planes stage's scan, apply) give the same results from it."""

from __future__ import annotations

import logging
import os
import shutil

import laspy
import numpy as np
import pytest

from mmsqa.errors import InputError
from mmsqa.io.decoded import copy_of
from mmsqa.io.las import LasSource


@pytest.fixture
def laz(tmp_path):
    """A LAZ file of format 6 with an extra dimension, 2,500 points of varied values."""
    rng = np.random.default_rng(3)
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.add_extra_dim(laspy.ExtraBytesParams("quality", np.float32))
    header.scales, header.offsets = np.array([0.001] * 3), np.array([500_000.0, 4_000_000.0, 0.0])
    las = laspy.LasData(header)
    n = 2500
    las.x, las.y, las.z = (
        500_000 + rng.uniform(0, 100, n),
        4_000_000 + rng.uniform(0, 100, n),
        rng.uniform(0, 30, n),
    )
    las.gps_time = np.sort(rng.uniform(1000, 1010, n))
    las.intensity = rng.integers(0, 65535, n)
    las.classification = rng.integers(0, 20, n)
    las.point_source_id = rng.integers(1, 4, n)
    las.quality = rng.random(n).astype(np.float32)
    path = tmp_path / "in.laz"
    las.write(path)
    return path


def _records(src: LasSource, size: int) -> np.ndarray:
    return np.concatenate([c.array for c in src.chunks(size)])


def test_a_file_read_through_leaves_a_copy_that_gives_the_same_records(laz, tmp_path):
    copy = copy_of(tmp_path / "decoded", 0, laz)
    with LasSource.open(laz, only=("gps_time",), decoded=copy, keep=True) as src:
        assert not src.from_copy
        first = _records(src, 700)  # every dimension decoded: the copy needs them all
    assert copy.stat().st_size == 2500 * laspy.read(laz).header.point_format.size
    with LasSource.open(laz, only=("gps_time",), decoded=copy) as src:
        assert src.from_copy
        chunks = [c for c in src.chunks(700)]
        assert [len(c) for c in chunks] == [700, 700, 700, 400]  # the LAZ's chunks
        assert np.array_equal(src.window(1234, 10).array, first[1234:1244])
        assert np.array_equal(src.read(5).array, first[1244:1249])  # read goes on from there
    whole = laspy.read(laz)
    assert np.array_equal(np.concatenate([c.array for c in chunks]), whole.points.array)
    assert np.array_equal(first, whole.points.array)
    assert np.array_equal(chunks[1].quality, whole.quality[700:1400])  # extra bytes too
    assert sorted(p.name for p in copy.parent.iterdir()) == [copy.name]  # no temporary file


def test_a_read_cut_short_leaves_no_copy(laz, tmp_path):
    copy = copy_of(tmp_path / "decoded", 0, laz)
    with LasSource.open(laz, decoded=copy, keep=True) as src:
        for _ in src.chunks(1000):
            break
    with LasSource.open(laz, decoded=copy, keep=True) as src:
        with pytest.raises(RuntimeError):
            for _ in src.chunks(1000):
                raise RuntimeError("a stage fails midway")
    assert list(copy.parent.iterdir()) == []


def test_a_copy_that_is_not_the_files_is_not_taken(laz, tmp_path):
    folder = tmp_path / "decoded"
    copy = copy_of(folder, 0, laz)
    with LasSource.open(laz, decoded=copy, keep=True) as src:
        _records(src, 1000)
    # cut short (a crash, a full disk): decoded again
    with open(copy, "r+b") as fh:
        fh.truncate(copy.stat().st_size - 30)
    with LasSource.open(laz, decoded=copy) as src:
        assert not src.from_copy
        assert np.array_equal(_records(src, 1000), laspy.read(laz).points.array)
    # the input changed since: its copy has another name
    st = laz.stat()
    os.utime(laz, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert copy_of(folder, 0, laz) != copy


def test_an_uncompressed_file_gets_no_copy(laz, tmp_path):
    las = tmp_path / "in.las"
    laspy.read(laz).write(las)
    copy = copy_of(tmp_path / "decoded", 0, las)
    with LasSource.open(las, decoded=copy, keep=True) as src:
        _records(src, 1000)
    assert not copy.exists()


def test_a_copy_lost_while_it_is_read_is_a_clear_error(laz, tmp_path):
    copy = copy_of(tmp_path / "decoded", 0, laz)
    with LasSource.open(laz, decoded=copy, keep=True) as src:
        _records(src, 1000)
    with LasSource.open(laz, decoded=copy) as src:
        assert src.from_copy
        with open(copy, "r+b") as fh:
            fh.truncate(1000)  # a copy removed or cut under a run
        with pytest.raises(
            InputError,
            match=r"in.laz: its decoded copy cannot be read .*"
            r"\[execution\] decoded_copy = false",
        ):
            _records(src, 1000)


def test_the_copies_folder_is_off_when_asked_on_a_small_disk_and_never_an_old_one(
    mission, tmp_path, monkeypatch, caplog
):
    from mmsqa.io.decoded import DECODED_FOLDER
    from mmsqa.runtime.executing import decoded_folder
    from mmsqa.runtime.executors import LocalExecutor

    stale = tmp_path / DECODED_FOLDER
    stale.mkdir()
    (stale / "00000-1-2.points").write_bytes(b"an earlier run's")
    ex = LocalExecutor(1)
    folder = decoded_folder(mission, tmp_path, ex)
    assert folder == stale and not stale.exists()  # made by the first read, never taken stale
    off = mission.with_settings(execution={"decoded_copy": False})
    assert decoded_folder(off, tmp_path, ex) is None
    assert decoded_folder(mission, tmp_path, object()) is None  # a cluster's executor
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage._replace(free=50 * 2**20))
    with caplog.at_level(logging.INFO, logger="mmsqa.runtime.executing"):
        assert decoded_folder(mission, tmp_path, ex) is None
    assert "every read decodes the LAZ files: their decoded copies would take" in caplog.text


def test_a_folder_held_in_memory_is_told_by_its_mount():
    from mmsqa.io.decoded import in_memory

    mounts = (
        "/dev/vda / ext4 rw,relatime 0 0\n"
        "tmpfs /dev/shm tmpfs rw,relatime 0 0\n"
        "tmpfs /mnt/my\\040ram tmpfs rw 0 0\n"
        "/dev/vdb /dev/shm/disk ext4 rw 0 0\n"
    )
    assert in_memory("/dev/shm/run", mounts)
    assert in_memory("/mnt/my ram/out", mounts)  # a space, as the table writes it
    assert not in_memory("/work/out", mounts)
    assert not in_memory("/dev/shmother/out", mounts)  # a name that only begins like it
    assert not in_memory("/dev/shm/disk/out", mounts)  # a disk mounted below it


def test_no_copies_on_a_file_system_held_in_memory(mission, tmp_path, monkeypatch, caplog):
    import mmsqa.runtime.executing
    from mmsqa.runtime.executing import decoded_folder
    from mmsqa.runtime.executors import LocalExecutor

    monkeypatch.setattr(mmsqa.runtime.executing, "in_memory", lambda folder, mounts=None: True)
    with caplog.at_level(logging.INFO, logger="mmsqa.runtime.executing"):
        assert decoded_folder(mission, tmp_path, LocalExecutor(1)) is None
    assert "is held in memory, and their decoded copies would take" in caplog.text


@pytest.mark.slow
def test_the_scan_gives_the_same_from_the_copy_it_writes(mission, tmp_path):
    """The planes stage's scan writes the file's copy as it reads it, and gives the same
    patches and looks at the control as without, and as from the copy."""
    from mmsqa.planes.scan import ScanJob, scan_file
    from mmsqa.project.mission import share_mission

    folder = tmp_path / "decoded"
    _, path = mission.all_files()[0]
    with share_mission(mission):
        plain = scan_file(ScanJob(str(mission.path), 0))
        kept = scan_file(ScanJob(str(mission.path), 0, decoded=str(folder)))
        assert mission.decoded_copy(folder, path).is_file()
        again = scan_file(ScanJob(str(mission.path), 0, decoded=str(folder)))
    assert len(plain.patches) > 20 and any(o.seen for o in plain.control)

    def sums(scan):  # each patch's point count and sums: what its plane is fitted to
        return [(p.n, p.s.tolist(), p.ss.tolist(), p.sample_t.tolist()) for p in scan.patches]

    for s in (kept, again):
        assert sums(s) == sums(plain)
        assert [(repr(o.centroid), o.seen) for o in s.control] == [
            (repr(o.centroid), o.seen) for o in plain.control
        ]
