"""Trajectory segmentation by position accuracy, the editable segments file and the figure."""

import numpy as np
import pytest
from helpers import segmented

from mmsqa.core.trajectory import TrajectoryAccuracy
from mmsqa.errors import ConfigError, InputError
from mmsqa.io.segments import format_segments, read_segments, write_segments
from mmsqa.report.figures import figure_pages, segmentation_figure, segmentation_pngs
from mmsqa.segmentation.bins import laser_on_intervals
from mmsqa.segmentation.segments import Segment, Segmentation, split_interval
from mmsqa.segmentation.settings import SegmentConfig

CFG = SegmentConfig()


@pytest.fixture(scope="module")
def stage(mission, tmp_path_factory):
    return segmented(mission, tmp_path_factory.mktemp("seg"))


def test_laser_on_intervals_are_the_passes(mission, truth):
    got = laser_on_intervals(mission, CFG.laser_gap)
    want = [(p["start"], p["end"]) for p in truth["passes"]]
    assert len(got) == len(want)
    np.testing.assert_allclose(np.array(got), np.array(want), atol=0.05)


def test_outage_boundaries_lie_within_2_s_of_the_rms_rise_and_fall(stage, truth):
    seg = stage.segmentation
    outage = next(e for e in truth["episodes"] if e["kind"] == "outage")
    inner = np.array([s.start for s in seg.segments if s.start > seg.intervals[s.interval - 1][0]])
    assert np.abs(inner - outage["start"]).min() < 2.0
    assert np.abs(inner - outage["end"]).min() < 2.0
    # and the outage itself is split from the good GNSS around it
    k = [
        s for s in seg.segments if s.start <= outage["start"] + 2 and s.end >= outage["start"] + 2
    ][0]
    assert k.start > outage["start"] - 2.0


def test_intervals_with_constant_rms_are_split_only_where_they_are_too_long(stage, truth):
    seg = stage.segmentation
    quiet = [p["number"] for p in truth["passes"] if p["number"] not in (2, 3)]  # outage, multipath
    for k in quiet:
        a, b = seg.intervals[k - 1]
        mine = [s for s in seg.segments if s.interval == k]
        assert len(mine) == int(np.ceil((b - a) / CFG.max_duration)) >= 2  # 20-23 s passes
        # split evenly, or shifted by up to a third of a part to keep control in each
        part = (b - a) / len(mine)
        assert all(2 / 3 * part - 1e-6 <= s.duration <= 4 / 3 * part + 1e-6 for s in mine)


def test_segments_tile_each_interval_and_respect_the_durations(stage):
    seg = stage.segmentation
    for k, (a, b) in enumerate(seg.intervals, start=1):
        mine = [s for s in seg.segments if s.interval == k]
        assert mine[0].start == a and mine[-1].end == b
        for s, t in zip(mine, mine[1:], strict=False):
            assert s.end == t.start
        assert all(CFG.shortest - 1e-6 <= s.duration <= CFG.max_duration for s in mine)


def test_max_duration_splits_evenly_and_prefers_control():
    acc = TrajectoryAccuracy(np.arange(0.0, 201.0), np.full((201, 3), 0.015))
    edges = split_interval(0.0, 200.0, acc, CFG)
    assert len(edges) == 11  # 200 s with at most 20 s: ten parts
    np.testing.assert_allclose(np.diff(edges), 20.0, atol=1e-9)
    cfg = SegmentConfig(max_duration=60.0)
    edges = split_interval(0.0, 200.0, acc, cfg)
    assert len(edges) == 5  # 200 s with at most 60 s: four parts
    np.testing.assert_allclose(np.diff(edges), 50.0, atol=1e-9)
    # control only at 10-12 s, 95-97 s, 140-142 s and 190-195 s: shift the splits to keep some in each part
    ctrl = [
        np.arange(10, 12, 0.1),
        np.arange(95, 97, 0.1),
        np.arange(140, 142, 0.1),
        np.arange(190, 195, 0.1),
    ]
    edges = split_interval(0.0, 200.0, acc, cfg, ctrl)
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        assert any(((t >= a) & (t <= b)).any() for t in ctrl), (a, b)
        assert cfg.min_duration <= b - a <= cfg.max_duration


def test_a_single_jump_gives_one_boundary_at_the_jump_and_shoulders_beside_it():
    t = np.arange(0.0, 41.0)
    rms = np.where(t < 17.0, 0.02, 0.04)  # both levels below poor_rms
    acc = TrajectoryAccuracy(t, np.column_stack([rms, rms, rms]) / np.sqrt(3))
    edges = split_interval(0.0, 40.0, acc, CFG)
    assert abs(edges[2] - 16.5) < 0.6
    np.testing.assert_allclose(np.diff(edges)[1:3], CFG.poor_max_duration)  # the shoulders
    # the 22 s after the shoulder is longer than max_duration: split in two
    assert len(edges) == 6 and np.diff(edges)[3:] == pytest.approx([11.0, 11.0], abs=0.1)


def test_poor_gnss_is_cut_into_short_segments():
    t = np.arange(0.0, 41.0)
    rms = np.where((t >= 17.0) & (t < 29.0), 0.20, 0.02)
    acc = TrajectoryAccuracy(t, np.column_stack([rms, rms, rms]) / np.sqrt(3))
    edges = np.array(split_interval(0.0, 40.0, acc, CFG))
    inside = np.diff(edges)[(edges[:-1] >= 16.0) & (edges[1:] <= 30.0)]
    assert inside.size >= 4 and inside.max() <= CFG.poor_max_duration + 1e-9
    assert np.diff(edges).min() >= CFG.shortest


def test_multipath_that_doubles_the_rms_is_poor_gnss_against_the_missions_good_level():
    """A 6 s episode from 2.6 to 4.8 cm total RMS, below poor_rms: poor against the mission's
    good level (poor_ratio times its median), so cut into pieces of at most poor_max_duration;
    without the good level (or against a level it does not exceed poor_ratio times) it is not."""
    from mmsqa.segmentation.segments import good_level

    t = np.arange(0.0, 61.0)
    rms = np.where((t >= 27.0) & (t < 33.0), 0.048, 0.026)
    assert rms.max() < CFG.poor_rms
    acc = TrajectoryAccuracy(t, np.column_stack([rms, rms, rms]) / np.sqrt(3))
    good = good_level(acc, [(0.0, 60.0)])
    assert good == pytest.approx(0.026)

    def pieces(level: float) -> np.ndarray:
        edges = np.array(split_interval(0.0, 60.0, acc, CFG, good=level))
        return np.diff(edges)[(edges[:-1] >= 26.0) & (edges[1:] <= 34.0)]

    inside = pieces(good)
    assert inside.size >= 4 and inside.max() <= CFG.poor_max_duration + 1e-9
    # the shoulders beside the jumps, and a longer piece between them
    assert pieces(np.inf).max() > 2 * CFG.poor_max_duration
    assert pieces(0.04).max() > 2 * CFG.poor_max_duration  # 0.048 < 1.5 x 0.04


def test_segment_table_and_flags(stage):
    rows = stage.rows
    assert [r["segment"] for r in rows] == list(range(1, len(rows) + 1))
    assert {"start", "end", "duration", "rms_mean", "rms_max", "control", "ties", "flag"} <= set(
        rows[0]
    )
    assert all(
        r["control"] > 0 and r["flag"] == "" for r in rows
    )  # the small mission has control everywhere
    text = (stage.folder / "segments-table.csv").read_text().splitlines()
    assert text[0].startswith("segment,interval,start,end,duration")
    assert len(text) == len(rows) + 1
    assert (stage.folder / "segment-run.toml").exists()


def test_segments_without_control_are_flagged(stage, mission):
    from mmsqa.segmentation.segments import describe_segments

    rows = describe_segments(stage.segmentation, mission.accuracy, [], None, 10)
    assert all(r["flag"] == "no control" for r in rows)
    rows = describe_segments(stage.segmentation, mission.accuracy, [], [np.array([1e9])] * 3, 10)
    assert all(r["flag"] == "no control, few ties" for r in rows)


def test_written_file_round_trips_unchanged(stage, tmp_path):
    seg = stage.segmentation
    path = stage.folder / "segments.csv"
    back = read_segments(path, list(seg.intervals), CFG.shortest)
    assert back.segments == seg.segments
    write_segments(tmp_path / "again.csv", back)
    assert (tmp_path / "again.csv").read_bytes() == path.read_bytes()


def _edited(stage, tmp_path, change):
    lines = (stage.folder / "segments.csv").read_text().splitlines()
    lines = change(lines)
    p = tmp_path / "edited.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


def _data_lines(lines):
    return [i for i, line in enumerate(lines) if line and not line.startswith("#")][1:]


def test_hand_edited_file_round_trips_unchanged(stage, mission, tmp_path):
    def move_and_join(lines):
        rows = _data_lines(lines)
        # join the first two segments of interval 2, and move the next boundary by 0.5 s
        two = [i for i in rows if lines[i].startswith("2,")]
        a = lines[two[0]].split(",")
        b = lines[two[1]].split(",")
        lines[two[0]] = f"2,{a[1]},{b[2]}"
        del lines[two[1]]
        two = [i for i, line in enumerate(lines) if line.startswith("2,")]
        c, d = lines[two[0]].split(","), lines[two[1]].split(",")
        moved = repr(round(float(c[2]) + 0.5, 3))
        lines[two[0]] = f"2,{c[1]},{moved}"
        lines[two[1]] = f"2,{moved},{d[2]}"
        return lines

    edited = _edited(stage, tmp_path, move_and_join)
    out = tmp_path / "out"
    result = segmented(mission, out, edited)
    assert (out / "segments.csv").read_bytes() == edited.read_bytes()
    assert len(result.segmentation.segments) == len(stage.segmentation.segments) - 1


def test_the_edited_input_itself_is_never_rewritten(stage, mission, tmp_path):
    import shutil

    out = tmp_path / "o"
    out.mkdir()
    target = out / "segments.csv"
    shutil.copy(stage.folder / "segments.csv", target)
    target.write_text(
        target.read_text().replace("# mmsqa segments", "# my notes\n# mmsqa segments")
    )
    before = target.read_bytes()
    segmented(mission, out, target)
    assert target.read_bytes() == before


def _replace_row(index, text):
    def change(lines):
        rows = _data_lines(lines)
        lines[rows[index]] = text(lines[rows[index]])
        return lines

    return change


def _replace_last_of_interval_1(text):
    def change(lines):
        row = [i for i in _data_lines(lines) if lines[i].startswith("1,")][-1]
        lines[row] = text(lines[row])
        return lines

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda ls: [x for x in ls if not x.startswith("interval")],
            r"line \d+ must be the header 'interval,start,end'",
        ),
        (_replace_row(0, lambda r: r + ",5"), r"line \d+ has 4 values, not 3"),
        (
            _replace_row(0, lambda r: "1,abc,3"),
            r"line \d+: '1,abc,3' is not an interval number and two times",
        ),
        (_replace_row(0, lambda r: "1,nan," + r.split(",")[2]), r"line \d+: times must be finite"),
        (
            _replace_row(0, lambda r: "9," + ",".join(r.split(",")[1:])),
            r"line \d+: interval 9 does not exist",
        ),
        (
            _replace_row(0, lambda r: f"1,{r.split(',')[2]},{r.split(',')[1]}"),
            r"line \d+: the segment ends .* before it starts",
        ),
        (
            _replace_row(0, lambda r: f"1,{float(r.split(',')[1]) - 5},{r.split(',')[2]}"),
            r"line \d+: segment .* is not inside laser-on interval 1",
        ),
        (
            lambda ls: [x for x in ls if not x.startswith("1,")],
            r"laser-on interval 1 .* has no segment",
        ),
        (
            _replace_row(0, lambda r: f"1,{float(r.split(',')[1]) + 1},{r.split(',')[2]}"),
            r"line \d+: interval 1 starts at .* its first segment at",
        ),
        (
            _replace_last_of_interval_1(
                lambda r: f"1,{r.split(',')[1]},{float(r.split(',')[2]) - 1}"
            ),
            r"line \d+: interval 1 ends at .* its last segment at",
        ),
    ],
)
def test_each_bad_edit_has_its_own_message(stage, tmp_path, change, message):
    seg = stage.segmentation
    path = _edited(stage, tmp_path, change)
    with pytest.raises(InputError, match=message):
        read_segments(path, list(seg.intervals), CFG.shortest)


def _interval2(stage, tmp_path, fix):
    def change(lines):
        rows = [i for i in _data_lines(lines) if lines[i].startswith("2,")]
        return fix(lines, rows)

    return _edited(stage, tmp_path, change)


def test_bad_edits_inside_an_interval(stage, tmp_path):
    seg = stage.segmentation
    intervals = list(seg.intervals)

    def gap(lines, rows):
        c = lines[rows[2]].split(",")  # the longest segment of interval 2
        lines[rows[2]] = f"2,{float(c[1]) + 0.5},{c[2]}"
        return lines

    with pytest.raises(InputError, match=r"line \d+: a gap between .* after the segment on line"):
        read_segments(_interval2(stage, tmp_path, gap), intervals, CFG.shortest)

    def overlap(lines, rows):
        c = lines[rows[2]].split(",")
        lines[rows[2]] = f"2,{float(c[1]) - 0.5},{c[2]}"
        return lines

    with pytest.raises(InputError, match=r"line \d+: an overlap between"):
        read_segments(_interval2(stage, tmp_path, overlap), intervals, CFG.shortest)

    def unsorted(lines, rows):
        lines[rows[0]], lines[rows[1]] = lines[rows[1]], lines[rows[0]]
        return lines

    with pytest.raises(InputError, match=r"line \d+: the rows are not sorted"):
        read_segments(_interval2(stage, tmp_path, unsorted), intervals, CFG.shortest)

    def short(lines, rows):
        a, b = lines[rows[0]].split(","), lines[rows[1]].split(",")
        cut = repr(round(float(a[1]) + 0.5, 3))
        lines[rows[0]] = f"2,{a[1]},{cut}"
        lines[rows[1]] = f"2,{cut},{b[2]}"
        return lines

    with pytest.raises(
        InputError, match=r"line \d+: the segment lasts 0.500 s, less than the minimum 0.75 s"
    ):
        read_segments(_interval2(stage, tmp_path, short), intervals, CFG.shortest)


def test_missing_segments_file(tmp_path):
    with pytest.raises(InputError, match="the segments file does not exist"):
        read_segments(tmp_path / "none.csv", [(0.0, 10.0)], 3.0)


def test_figure_is_readable(stage, mission):
    fig = segmentation_figure(
        stage.segmentation, mission.accuracy, stage.rows, range(len(stage.segmentation.intervals))
    )
    axes = fig.axes
    assert len(axes) == len(stage.segmentation.intervals)
    assert all(ax.get_ylabel() == "RMS [m]" for ax in axes)
    assert axes[-1].get_xlabel() == "time since interval start [s]"
    n_boundaries = sum(
        len([line for line in ax.get_lines() if line.get_linestyle() == "--"]) for ax in axes
    )
    assert n_boundaries == len(stage.segmentation.segments) - len(stage.segmentation.intervals)
    assert all(
        any(
            type(c).__name__ == "PolyCollection" or "BrokenBarH" in type(c).__name__
            for c in ax.collections
        )
        for ax in axes
    )
    png = stage.figures[0].read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_many_intervals_make_several_pages(tmp_path):
    seg = Segmentation(
        tuple((100.0 * k, 100.0 * k + 50) for k in range(10)),
        tuple(Segment(k + 1, 100.0 * k, 100.0 * k + 50) for k in range(10)),
    )
    rows = [{"flag": ""} for _ in range(10)]
    pages = segmentation_pngs(seg, None, rows)
    assert len(pages) == 2 and all(p[:4] == b"\x89PNG" for p in pages)
    assert [p.name for p in figure_pages(tmp_path / "s.png", 2)] == ["s.png", "s-2.png"]


def test_format_lists_the_intervals(stage):
    text = format_segments(stage.segmentation)
    assert text.count("# laser-on interval") == len(stage.segmentation.intervals)


@pytest.mark.parametrize(
    ("section", "message"),
    [
        ("[segment]\nmin_duration = -1.0\n", "segment.min_duration must be positive"),
        (
            "[segment]\nmin_duration = 40.0\n",
            r"segment.max_duration \(20.0 s\) must be at least twice",
        ),
        ("[segment]\nthreshold = 0.1\n", r"unknown key 'threshold' in \[segment\]"),
    ],
)
def test_segment_config_errors(small_mission, tmp_path, section, message):
    p = tmp_path / "project.toml"
    p.write_text((small_mission / "project.toml").read_text() + "\n" + section)
    from mmsqa.project.loader import load_project

    with pytest.raises(ConfigError, match=message):
        load_project(p)


def test_cli_segment(small_mission, tmp_path, capsys):
    from mmsqa.cli import main

    assert main(["segment", str(small_mission), "--out", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    assert "laser-on interval(s)" in out and "segments.csv" in out
    bad = tmp_path / "bad.csv"
    bad.write_text("interval,start,end\n1,0,1\n")
    assert (
        main(["segment", str(small_mission), "--out", str(tmp_path / "s2"), "--segments", str(bad)])
        == 2
    )
    assert "bad.csv: line 2" in capsys.readouterr().err
