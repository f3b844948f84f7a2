"""Outputs of the segmentation.

* ``segments.csv``: one row per segment, editable and handed back with ``--segments``;
* ``segments-table.csv``: times, RMS statistics, control in reach, a flag per segment;
* ``segments.png`` (``segments-2.png``, ... for many intervals): the paper's Figures 2-3;
* ``segment-run.toml``: the effective settings and the software versions.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

from ..io.atomic import atomic_write_bytes
from ..io.segments import write_segments
from ..io.serialize import write_csv
from ..project.mission import Mission
from ..project.provenance import write_record
from .figures import figure_pages, segment_title, segmentation_pngs

if TYPE_CHECKING:
    from ..segmentation.stage import SegmentResult

__all__ = ["write_segment_outputs"]

log = logging.getLogger(__name__)


def write_segment_outputs(result: SegmentResult, mission: Mission, folder: Path) -> list[Path]:
    """Write the segmentation's outputs into ``folder``; return the figure files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    seg, edited = result.segmentation, result.edited
    target = folder / "segments.csv"
    if edited is not None and target.exists() and os.path.samefile(edited, target):
        log.info("%s is the edited input: left as it is", target)
    else:
        write_segments(target, seg)
    write_csv(folder / "segments-table.csv", list(result.rows))
    pngs = segmentation_pngs(seg, mission.accuracy, result.rows, segment_title(mission))
    figures = figure_pages(folder / "segments.png", len(pngs))
    for path, png in zip(figures, pngs, strict=True):
        atomic_write_bytes(path, png)
    write_record(
        folder / "segment-run.toml",
        result.config,
        project=str(mission.path),
        edited=str(edited) if edited else "",
        intervals=len(seg.intervals),
        segments=len(seg.segments),
    )
    return figures
