"""The laser-on intervals found in the planes stage's read (one read of the files before the
adjustment): the point times binned as the points stream by, each file split at its own gaps,
and the scans numbered as the intervals say, or read again where another file fills a gap."""

from __future__ import annotations

import logging
import shutil

import laspy
import numpy as np
import pytest

from mmsqa.project.mission import load_mission
from mmsqa.runtime.executing import executing
from mmsqa.segmentation.bins import StreamPasses, TimeBins
from mmsqa.segmentation.segments import segment_mission


def test_a_stream_is_split_where_its_times_jump_by_more_than_the_gap_forward_or_back():
    stream = StreamPasses(2.0)
    t1 = np.array([10.0, 10.5, 11.0, 14.0, 14.1, 13.9])  # a gap of 3 s; a step back within it
    t2 = np.array([14.2, 30.0, 30.5, 5.0, 5.5])  # a gap across the chunks' seam; a jump back
    assert stream.of(t1).tolist() == [1, 1, 1, 2, 2, 2]
    assert stream.of(t2).tolist() == [2, 3, 3, 4, 4]
    assert stream.starts == [10.0, 13.9, 30.0, 5.0]  # the earliest time of each
    assert stream.of(np.zeros(0)).size == 0


def test_time_bins_merge_to_the_same_numbers_in_any_order_and_give_the_intervals():
    rng = np.random.default_rng(1)
    times = [
        np.sort(rng.uniform(a, b, 2000))
        for a, b in ((100.0, 150.0), (149.0, 190.0), (300.0, 350.0))
    ]
    parts = []
    for t in times:
        bins = TimeBins(0.0, 2.0, 800)
        bins.add(t)
        parts.append(bins)
    ab = parts[0].merged(parts[1]).merged(parts[2])
    ba = parts[2].merged(parts[0]).merged(parts[1])
    assert np.array_equal(ab.lo, ba.lo) and np.array_equal(ab.hi, ba.hi)
    got = ab.intervals("x")
    assert got == [(times[0][0], times[1][-1]), (times[2][0], times[2][-1])]
    assert ab.span == (times[0][0], times[2][-1]) and TimeBins(0.0, 2.0, 4).span is None


def _same_tie_planes(a, b):
    assert (a.patches, a.candidates, a.ambiguous, len(a.ties)) == (
        b.patches,
        b.candidates,
        b.ambiguous,
        len(b.ties),
    )
    assert a.files == b.files
    for x, y in zip(a.ties, b.ties, strict=True):
        assert [(p.file, p.n) for p in x.patches] == [(p.file, p.n) for p in y.patches]
        for p, q in zip(x.patches, y.patches, strict=True):
            assert np.array_equal(p.s, q.s) and np.array_equal(p.sample_xyz, q.sample_xyz)
    assert [(o.control, o.file, o.seen) for o in a.control] == [
        (o.control, o.file, o.seen) for o in b.control
    ]
    for o, q in zip(a.control, b.control, strict=True):
        assert np.array_equal(o.separation, q.separation, equal_nan=True)
    assert [(c.file, c.pass_number, c.keys.size) for c in a.cells] == [
        (c.file, c.pass_number, c.keys.size) for c in b.cells
    ]


def _found(mission, **kw):
    """The tie planes of a read that finds the laser-on intervals itself, and those
    intervals' segmentation."""
    from mmsqa.planes.stage import scan_mission, tie_planes_of

    scanned = scan_mission(mission, None, **kw)
    seg = segment_mission(mission, intervals=list(scanned.intervals))
    return tie_planes_of(mission, scanned, seg), list(scanned.intervals)


def test_the_planes_read_finds_the_intervals_and_the_tie_planes_of_a_read_that_knew_them(
    mission, planes
):
    from mmsqa.planes.stage import extract_tie_planes
    from mmsqa.qa.swath import cells_plan

    with executing(mission, 2) as ex:
        got, made = _found(mission, executor=ex, cells=cells_plan(mission))
    seg = segment_mission(mission)
    assert made == list(seg.intervals) and got.segmentation.intervals == seg.intervals
    want = extract_tie_planes(mission, seg, workers=2, cells=cells_plan(mission))
    _same_tie_planes(got, want)


@pytest.mark.slow
def test_a_file_whose_gap_another_file_fills_is_read_again(small_mission, tmp_path, caplog):
    """A stretch of seconds cut out of one scanner's file while the other scanner's goes on:
    the file has a gap of its own, the mission none; the file is read again with the intervals,
    and the tie planes are those of a read that knew them."""
    from mmsqa.planes.stage import extract_tie_planes

    folder = tmp_path / "m"
    shutil.copytree(small_mission, folder, ignore=shutil.ignore_patterns("truth"))
    path = folder / "lidar" / "pass02_S1.laz"
    las = laspy.read(path)
    mid = 0.5 * (las.gps_time.min() + las.gps_time.max())
    las.points = las.points[np.abs(las.gps_time - mid) > 2.0]
    las.write(path)
    mission = load_mission(folder)
    with caplog.at_level(logging.INFO, logger="mmsqa.planes.stage"), executing(mission, 2) as ex:
        got, made = _found(mission, executor=ex)
    assert "1 file(s) have gaps that other files fill" in caplog.text
    seg = segment_mission(mission)
    assert made == list(seg.intervals)
    _same_tie_planes(got, extract_tie_planes(mission, seg, workers=2))


def test_an_accuracy_file_short_of_the_points_is_refused_at_the_first_chunk_it_misses(copy):
    """Without a read of the times first, the planes stage's read checks every chunk: the
    same error as the segment stage's, naming the file whose points it does not cover."""
    from mmsqa.core.trajectory import TrajectoryAccuracy
    from mmsqa.errors import InputError
    from mmsqa.io.smrmsg import read_smrmsg, write_smrmsg

    acc = read_smrmsg(copy / "trajectory.smrmsg")
    keep = slice(0, len(acc.time) // 10)
    write_smrmsg(
        copy / "trajectory.smrmsg", TrajectoryAccuracy(acc.time[keep], acc.position_rms[keep])
    )
    mission = load_mission(copy)
    with pytest.raises(
        InputError,
        match=r"trajectory.smrmsg: the accuracy file covers .* but "
        r"the lasers are on from .* \(in pass\d\d_S\d.laz\)",
    ):
        with executing(mission, 1) as ex:
            _found(mission, executor=ex)
