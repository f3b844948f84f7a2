"""The segmentation stage (section 3.2): the trajectory cut into segments by its position
accuracy, or a hand-edited segments file taken instead."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..io.segments import read_segments
from ..project.checks import check_accuracy_covers, check_accuracy_covers_times
from ..project.mission import Mission
from .bins import TimeBins, laser_on_intervals
from .segments import (
    Segmentation,
    availability,
    control_in_reach,
    describe_segments,
    segment_mission,
)
from .settings import SegmentConfig

if TYPE_CHECKING:
    from ..runtime.reading import Chunk

__all__ = ["SegmentResult", "segment", "BinTimes"]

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
    :func:`mmsqa.planes.stage.scan_mission`); else the files' point times are read for them."""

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


class BinTimes:
    """The read engine's consumer (:mod:`mmsqa.runtime.reading`) that bins a file's point times
    for the laser-on intervals, where they are not known yet: ``bins`` when the read is done.
    The accuracy file must cover the lasers' times: an error at the first chunk it does not."""

    def __init__(self, mission: Mission, laser_gap: float, name: str) -> None:
        self.mission, self.name = mission, name
        self.bins = TimeBins.of(mission, laser_gap)

    def take(self, chunk: Chunk) -> None:
        t = chunk.batch.time
        if t.size:
            check_accuracy_covers_times(self.mission, float(t.min()), float(t.max()), self.name)
        self.bins.add(t)
