"""The adjustment stage (sections 2-3): the self-calibration block adjustment on the tie
planes and the control."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from ..adjustment.data import AdjustmentData
from ..adjustment.estimate import adjust_block
from ..adjustment.result import AdjustmentResult
from ..planes.stage import TiePlanesResult
from ..project.mission import Mission
from ..runtime.parallel import default_workers, process_map, while_workers_run
from ..segmentation.segments import Segmentation
from .settings import AdjustConfig

if TYPE_CHECKING:
    pass

__all__ = ["adjust"]

log = logging.getLogger(__name__)


def adjust(
    mission: Mission,
    tie_planes: TiePlanesResult | AdjustmentData,
    segmentation: Segmentation,
    config: AdjustConfig | None = None,
    workers: int | None = None,
) -> AdjustmentResult:
    """The self-calibration block adjustment (sections 2-3): estimate the corrections from the
    tie planes and the control, and measure control and check points before and after.
    ``workers``: local processes that form the normal equations of a large problem (all cores
    by default); the result does not depend on their number."""

    data = tie_planes.samples if isinstance(tie_planes, TiePlanesResult) else tie_planes
    n = workers or default_workers()
    return adjust_block(
        data,
        segmentation,
        mission.local_trajectory,
        mission.accuracy,
        mission.calibration,
        config or mission.config.adjust,
        process_map(n),
        n,
        lambda fn: while_workers_run(fn).result,
    )
