"""The segments file: a plain CSV a person can edit and hand back (``mmsqa segment --segments``).

::

    # comment lines start with '#'
    interval,start,end
    1,288027.203,288031.85
    1,288031.85,288048.77

One row per segment, times in trajectory seconds (GPS seconds of week). The segments of one
laser-on interval follow each other without gaps and cover it from its start to its end. To move
a boundary, edit the end of one row and the start of the next; to remove one, join two rows.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ..errors import InputError
from ..segmentation.segments import Segment, Segmentation
from .atomic import atomic_write_text

__all__ = ["read_segments", "write_segments", "format_segments", "EDGE_TOLERANCE"]

COLUMNS = ("interval", "start", "end")
#: how far [s] the first start and the last end of an interval may be from the interval's ends
EDGE_TOLERANCE = 0.01

HEADER = """\
# mmsqa segments: one row per segment, times in GPS seconds of week.
# The segments of a laser-on interval must follow each other without gaps and cover it.
# Edit and hand back with: mmsqa segment PROJECT --segments THIS_FILE
"""


def _fmt(t: float) -> str:
    return repr(round(float(t), 3))


def format_segments(seg: Segmentation) -> str:
    out = io.StringIO()
    out.write(HEADER)
    for k, (a, b) in enumerate(seg.intervals, start=1):
        out.write(f"# laser-on interval {k}: {_fmt(a)} to {_fmt(b)} s\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    for s in seg.segments:
        w.writerow([s.interval, _fmt(s.start), _fmt(s.end)])
    return out.getvalue()


def write_segments(path: str | Path, seg: Segmentation) -> None:
    atomic_write_text(path, format_segments(seg))


def read_segments(
    path: str | Path, intervals: list[tuple[float, float]], shortest: float
) -> Segmentation:
    """Read and validate an edited segments file against the mission's laser-on intervals."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the segments file does not exist")
    lines = path.read_text(encoding="utf-8-sig").splitlines()
    rows = [
        (n, line)
        for n, line in enumerate(lines, start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows or [c.strip() for c in rows[0][1].split(",")] != list(COLUMNS):
        where = f"line {rows[0][0]}" if rows else "the file"
        raise InputError(
            path, f"{where} must be the header 'interval,start,end'", "Keep the header line"
        )
    segments: list[tuple[int, Segment]] = []
    for n, line in rows[1:]:
        cells = next(csv.reader([line]))
        if len(cells) != 3:
            raise InputError(path, f"line {n} has {len(cells)} values, not 3 (interval,start,end)")
        try:
            k, a, b = int(cells[0]), float(cells[1]), float(cells[2])
        except ValueError:
            raise InputError(
                path, f"line {n}: {line!r} is not an interval number and two times"
            ) from None
        if (
            not (a == a and b == b)
            or a in (float("inf"), float("-inf"))
            or b in (float("inf"), float("-inf"))
        ):
            raise InputError(path, f"line {n}: times must be finite numbers")
        if not 1 <= k <= len(intervals):
            raise InputError(
                path,
                f"line {n}: interval {k} does not exist",
                f"The mission has laser-on intervals 1 to {len(intervals)}",
            )
        if b <= a:
            raise InputError(path, f"line {n}: the segment ends ({b}) before it starts ({a})")
        lo, hi = intervals[k - 1]
        if a < lo - EDGE_TOLERANCE or b > hi + EDGE_TOLERANCE:
            raise InputError(
                path,
                f"line {n}: segment {a}-{b} s is not inside laser-on interval {k} "
                f"({_fmt(lo)} to {_fmt(hi)} s)",
            )
        if b - a < shortest - 1e-3:  # the file holds milliseconds
            raise InputError(
                path,
                f"line {n}: the segment lasts {b - a:.3f} s, less than the minimum {shortest} s",
                "Join it with a neighbour, or lower segment.shortest",
            )
        if segments:
            pn, prev = segments[-1]
            if k < prev.interval or (k == prev.interval and a < prev.start):
                raise InputError(
                    path,
                    f"line {n}: the rows are not sorted (this segment starts before the one on line {pn})",
                )
            if k == prev.interval and abs(a - prev.end) > 1e-6:
                kind = "a gap" if a > prev.end else "an overlap"
                raise InputError(
                    path,
                    f"line {n}: {kind} between {prev.end} and {a} s after the segment on line {pn}",
                    "A segment must start where the one before it ends",
                )
        segments.append((n, Segment(k, a, b)))
    for k, (lo, hi) in enumerate(intervals, start=1):
        mine = [(n, s) for n, s in segments if s.interval == k]
        if not mine:
            raise InputError(
                path,
                f"laser-on interval {k} ({_fmt(lo)} to {_fmt(hi)} s) has no segment",
                "Add at least one row covering it",
            )
        if abs(mine[0][1].start - lo) > EDGE_TOLERANCE:
            raise InputError(
                path,
                f"line {mine[0][0]}: interval {k} starts at {_fmt(lo)} s, its first segment at "
                f"{mine[0][1].start} s",
                "The first segment of an interval starts where the interval does",
            )
        if abs(mine[-1][1].end - hi) > EDGE_TOLERANCE:
            raise InputError(
                path,
                f"line {mine[-1][0]}: interval {k} ends at {_fmt(hi)} s, its last segment at "
                f"{mine[-1][1].end} s",
                "The last segment of an interval ends where the interval does",
            )
    # the file holds times to the millisecond: the interval ends themselves are exact
    snapped = []
    for _, seg in segments:
        lo, hi = intervals[seg.interval - 1]
        a = lo if abs(seg.start - lo) <= EDGE_TOLERANCE else seg.start
        b = hi if abs(seg.end - hi) <= EDGE_TOLERANCE else seg.end
        snapped.append(Segment(seg.interval, a, b))
    return Segmentation(tuple(intervals), tuple(snapped))
