"""The segmentation stage (section 3.2): the trajectory cut into segments by its position
accuracy, or a hand-edited segments file taken instead."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..io.segments import read_segments
from ..project.checks import check_accuracy_covers
from ..project.mission import Mission
from ..segmentation.segments import (
    Segmentation,
    availability,
    control_in_reach,
    describe_segments,
    segment_mission,
)
from .bins import laser_on_intervals
from .settings import SegmentConfig

if TYPE_CHECKING:
    pass

__all__ = ["SegmentResult", "segment"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SegmentResult:
    """The trajectory cut into segments by position accuracy (section 3.2)."""

    segmentation: Segmentation
    rows: tuple[dict[str, Any], ...]  #: one per segment: times, RMS, control in reach, flag
    config: SegmentConfig  #: the settings it was made with
    edited: Path | None = None  #: the hand-edited segments file it was read from


def segment(
    mission: Mission,
    config: SegmentConfig | None = None,
    edited: str | Path | None = None,
    intervals: Sequence[tuple[float, float]] | None = None,
) -> SegmentResult:
    """Segment the trajectory (section 3.2), or take a hand-edited segments file. The
    laser-on ``intervals`` where they are known (a run finds them in the planes stage's read:
    :func:`extract_tie_planes`); else the files' point times are read for them."""

    cfg = config or mission.config.segment
    if intervals is None:
        intervals = laser_on_intervals(mission, cfg.laser_gap)
    intervals = list(intervals)
    check_accuracy_covers(mission, intervals)
    ctrl = control_in_reach(mission, cfg.control_radius)
    if edited is not None:
        seg = read_segments(edited, intervals, cfg.shortest)
        seg = Segmentation(seg.intervals, seg.segments, availability(ctrl))
    else:
        seg = segment_mission(mission, cfg, intervals, ctrl)
    rows = describe_segments(seg, mission.accuracy, ctrl, None, cfg.min_ties)
    return SegmentResult(seg, tuple(rows), cfg, None if edited is None else Path(edited))
