"""The segmentation figures (matplotlib, Agg backend) as PNG bytes."""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core.trajectory import TrajectoryAccuracy
from ..segmentation.segments import Segmentation

if TYPE_CHECKING:
    from ..project.mission import Mission

__all__ = [
    "segmentation_pngs",
    "segmentation_png",
    "segmentation_pages",
    "drawn_segmentation_pngs",
    "keep_segmentation_pngs",
    "segment_title",
    "figure_pages",
    "INTERVALS_PER_FIGURE",
]

INTERVALS_PER_FIGURE = 8


def _runs(t: np.ndarray, step: float) -> list[tuple[float, float]]:
    """Runs of sorted times with gaps of at most 1.5 ``step``: (start, length) for broken_barh."""
    if t.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(t) > 1.5 * step)
    starts = np.concatenate([[t[0]], t[breaks + 1]])
    ends = np.concatenate([t[breaks], [t[-1]]])
    return [(float(a), float(max(b - a, step))) for a, b in zip(starts, ends, strict=True)]


def segment_title(mission: Mission) -> str:
    return f"{mission.config.project.name}: segmentation by position accuracy"


def segmentation_pngs(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    rows: Sequence[Mapping[str, Any]],
    title: str = "",
) -> list[bytes]:
    """The paper's Figures 2 and 3: total position RMS over each laser-on interval, the segment
    boundaries, and a strip where control is available; one PNG per ``INTERVALS_PER_FIGURE``
    intervals. The same segmentation and accuracy, with equal rows, give the same figures: the
    last ones are kept (the segments folder and the report show them both, and drawing them
    takes seconds)."""
    kept = drawn_segmentation_pngs(seg, accuracy, rows, title)
    if kept is not None:
        return kept
    pages = [segmentation_png(seg, accuracy, rows, page, title) for page in segmentation_pages(seg)]
    keep_segmentation_pngs(seg, accuracy, rows, title, pages)
    return pages


def keep_segmentation_pngs(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    rows: Sequence[Mapping[str, Any]],
    title: str,
    pages: Sequence[bytes],
) -> None:
    """Remember ``pages`` as the figures of these (drawn elsewhere: the files another process
    wrote), for :func:`segmentation_pngs` and :func:`drawn_segmentation_pngs` to hand out."""
    _LAST[:] = [(seg, accuracy, [dict(r) for r in rows], title, tuple(pages))]


def drawn_segmentation_pngs(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    rows: Sequence[Mapping[str, Any]],
    title: str = "",
) -> list[bytes] | None:
    """The figures :func:`segmentation_pngs` drew last, if they were of these; else None."""
    for last_seg, last_accuracy, last_rows, last_title, last_pages in _LAST:
        if (
            last_seg is seg
            and last_accuracy is accuracy
            and (last_rows, last_title) == (list(rows), title)
        ):
            return list(last_pages)
    return None


def segmentation_pages(seg: Segmentation) -> list[range]:
    """The laser-on intervals (0-based indices) of each page of the segmentation figures."""
    n = len(seg.intervals)
    return [
        range(first, min(first + INTERVALS_PER_FIGURE, n))
        for first in range(0, n, INTERVALS_PER_FIGURE)
    ]


def segmentation_png(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    rows: Sequence[Mapping[str, Any]],
    page: range,
    title: str = "",
) -> bytes:
    """One page of the segmentation figures (:func:`segmentation_figure`) as PNG bytes."""
    import matplotlib.pyplot as plt

    fig = segmentation_figure(seg, accuracy, rows, page, title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


#: the last figures drawn and what they were drawn from (one entry)
_LAST: list[tuple[Any, Any, list[dict[str, Any]], str, tuple[bytes, ...]]] = []


def figure_pages(path: Path, count: int) -> list[Path]:
    """``path`` for the first page of a figure, ``path`` with -2, -3, ... for further ones."""
    return [
        path if p == 1 else path.with_name(f"{path.stem}-{p}{path.suffix}")
        for p in range(1, count + 1)
    ]


def segmentation_figure(
    seg: Segmentation,
    accuracy: TrajectoryAccuracy | None,
    rows: Sequence[Mapping[str, Any]],
    page: range,
    title: str = "",
) -> Any:  # a matplotlib Figure
    """The figure for the laser-on intervals of ``page`` (0-based indices), not yet saved."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    rows_of_page = list(page)
    fig, axes = plt.subplots(
        len(rows_of_page), 1, figsize=(12, 2.4 * len(rows_of_page) + 0.8), squeeze=False
    )
    for ax, k in zip(axes[:, 0], rows_of_page, strict=True):
        a, b = seg.intervals[k]
        top = 0.05
        if accuracy is not None:
            t, rms = accuracy.total_rms_over(a, b)
            ax.plot(t - a, rms, color="black", lw=1.2)
            top = max(top, float(rms.max()) * 1.15)
        mine = [(i, s) for i, s in enumerate(seg.segments) if s.interval == k + 1]
        for j, (i, s) in enumerate(mine):
            flagged = bool(rows[i].get("flag"))
            colour = "#f4cccc" if flagged else ("#dde8f5" if j % 2 == 0 else "#eef3fa")
            ax.axvspan(s.start - a, s.end - a, color=colour, lw=0, zorder=0)
            label_colour = "firebrick" if flagged else "dimgray"
            mid = 0.5 * (s.start + s.end) - a
            ax.text(
                mid, top * 0.93, str(i + 1), ha="center", va="top", fontsize=8, color=label_colour
            )
            if j:
                ax.axvline(s.start - a, color="tab:red", lw=1.0, ls="--")
        ctrl = seg.control_available
        ctrl = ctrl[(ctrl >= a) & (ctrl <= b)]
        strip = (-0.12 * top, 0.07 * top)
        ax.broken_barh([(s - a, w) for s, w in _runs(ctrl, 0.1)], strip, color="tab:blue")
        ax.set_ylim(-0.14 * top, top)
        ax.set_xlim(0, b - a)
        ax.set_ylabel("RMS [m]")
        ax.set_title(
            f"laser-on interval {k + 1}: {a:.1f} to {b:.1f} s (GPS seconds of week)",
            fontsize=10,
            loc="left",
        )
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time since interval start [s]")
    handles = [
        Line2D([], [], color="black", label="total position RMS"),
        Line2D([], [], color="tab:red", ls="--", label="segment boundary"),
        Patch(color="tab:blue", label="control available"),
        Patch(color="#f4cccc", label="segment without control"),
    ]
    fig.legend(handles=handles, loc="upper right", ncol=4, fontsize=8, frameon=False)
    fig.suptitle(
        title or "Trajectory segmentation by position accuracy", x=0.01, ha="left", fontsize=11
    )
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return fig
