"""The procedure, stage by stage, as the paper's method section reads. Each stage takes the mission
and its own section of the config, writes its outputs into a folder and returns what the next
stage needs."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from .io.segments import read_segments, write_segments
from .mission import Mission
from .provenance import write_record
from .report.figures import plot_segmentation
from .report.tables import write_table
from .segmentation import (
    Segmentation,
    availability,
    control_in_reach,
    describe_segments,
    laser_on_intervals,
    segment_mission,
)

__all__ = ["SegmentStage", "segment_stage", "output_folder"]

log = logging.getLogger(__name__)


def output_folder(mission: Mission, stage: str, out: str | Path | None = None) -> Path:
    """``out``, or the project's output folder / ``stage``."""
    folder = Path(out) if out is not None else mission.root / mission.config.project.output / stage
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@dataclass(frozen=True)
class SegmentStage:
    segmentation: Segmentation
    rows: list[dict]  #: the segment table
    folder: Path
    figures: list[Path]


def segment_stage(
    mission: Mission, out: str | Path | None = None, edited: str | Path | None = None
) -> SegmentStage:
    """Segment the trajectory (section 3.2), or take a hand-edited segments file; write
    ``segments.csv`` (editable), ``segments-table.csv``, ``segments.png`` and ``segment-run.toml``."""
    cfg = mission.config.segment
    folder = output_folder(mission, "segments", out)
    intervals = laser_on_intervals(mission, cfg.laser_gap)
    ctrl = control_in_reach(mission, cfg.control_radius)
    if edited is not None:
        seg = read_segments(edited, intervals, cfg.min_duration)
        seg = Segmentation(seg.intervals, seg.segments, availability(ctrl))
    else:
        seg = segment_mission(mission, cfg, intervals, ctrl)
    rows = describe_segments(seg, mission.accuracy, ctrl, None, cfg.min_ties)
    target = folder / "segments.csv"
    if edited is not None and target.exists() and os.path.samefile(edited, target):
        log.info("%s is the edited input: left as it is", target)
    else:
        write_segments(target, seg)
    write_table(folder / "segments-table.csv", rows)
    figures = plot_segmentation(seg, mission.accuracy, rows, folder / "segments.png",
                                f"{mission.config.project.name}: segmentation by position accuracy")  # fmt: skip
    write_record(folder / "segment-run.toml", cfg, project=str(mission.path),
                 edited=str(edited) if edited else "", intervals=len(seg.intervals),
                 segments=len(seg.segments))  # fmt: skip
    return SegmentStage(seg, rows, folder, figures)
