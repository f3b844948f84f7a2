"""The swath separation stage: how far the passes lie apart on smooth surfaces, from cells
gathered where the planes stage and apply read the points, or from a read of its own."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..apply.stage import corrected_path
from ..io.las import extent
from ..planes.stage import SourceFile
from ..project.mission import Mission, task_mission
from ..qa.separation import SeparationResult, separations
from ..runtime.executing import executing
from ..runtime.executors import Executor
from ..segmentation.bins import pass_of
from ..segmentation.segments import Segmentation
from .cells import CellsPlan, FileCells, GridFrame, grid_frame
from .gather import file_cells, pass_groups
from .settings import SeparationConfig

if TYPE_CHECKING:
    pass

__all__ = ["cells_plan", "separation_of", "swath_separation"]

log = logging.getLogger(__name__)


def cells_plan(mission: Mission, config: SeparationConfig | None = None) -> CellsPlan | None:
    """The swath separation's grid over the mission's files and how passes are told apart;
    None where separation is off or the point CRS is not projected (a separation is a length;
    logged)."""

    cfg = config or mission.config.separation
    if not cfg.enabled:
        return None
    try:
        frame = grid_frame(
            *extent(mission.paths()), cfg, mission.point_crs.crs, mission.point_crs.z_to_metre
        )
    except ValueError as exc:
        log.warning("no swath separation: %s", exc)
        return None
    return CellsPlan(frame, cfg, _split(mission, cfg))


def separation_of(
    plan: CellsPlan, cells: Sequence[FileCells], when: str, threads: int = 1
) -> SeparationResult:
    """The swath separation of one state ("before", "after") from the files' smooth cells, its
    pairs of files on ``threads`` threads."""

    cells = sorted(cells, key=lambda c: (c.file, c.pass_number))
    if plan.split and all(c.pass_number == 0 for c in cells):  # the files do not set it
        log.info("no file sets %s: one pass per file", plan.split)
        cells = [dataclasses.replace(c, pass_number=c.file + 1) for c in cells]
    return separations(cells, plan.frame, plan.config, when, threads)


def swath_separation(
    mission: Mission,
    files: Sequence[SourceFile],
    corrected: Path | None = None,
    executor: Executor | None = None,
    config: SeparationConfig | None = None,
    segmentation: Segmentation | None = None,
) -> tuple[SeparationResult, ...]:
    """How far the passes and sensors lie apart on smooth surfaces (:mod:`mmsqa.qa.separation`),
    every file read for it: the input ``files`` ("before") and, with ``corrected`` (the folder
    apply_corrections wrote), the same files corrected ("after"). A file that is several of
    ``files`` (passes) is split by ``segmentation``'s laser-on intervals. Empty where
    :func:`cells_plan` is None. (The full run gathers the cells where the planes stage and apply
    read the points: :func:`separation_of`.)"""
    plan = cells_plan(mission, config)
    if plan is None or not files:
        return ()
    frame, cfg, split = plan
    # one job per file and sensor; a file of several passes (laser-on intervals) is split by
    # time, a file of several scanners by their channels
    by_source: dict[tuple[str, str], list[SourceFile]] = {}
    for f in files:
        by_source.setdefault((f.path, f.sensor), []).append(f)
    jobs = []
    for k, ((path, sensor), fs) in enumerate(by_source.items()):
        by_time = not split and len(fs) > 1 and segmentation is not None
        channel = mission.channel(sensor)
        jobs.append(
            _CellsJob(
                path,
                k,
                sensor,
                fs[0].pass_number or k + 1,
                frame,
                cfg,
                split,
                str(mission.path) if by_time or channel is not None else "",
                tuple(segmentation.intervals) if by_time and segmentation else (),
                -1 if channel is None else channel,
            )
        )
    states = [jobs]
    if corrected is not None:
        states.append([j._replace(path=str(corrected_path(corrected, j.path))) for j in jobs])
    out = []
    with executing(mission, None, executor) as ex:
        for when, state in zip(("before", "after"), states, strict=False):
            parts = ex.map(_cells_job, state, progress=f"separation {when}")
            out.append(separation_of(plan, [c for part in parts for c in part], when))
    return tuple(out)


def _split(mission: Mission, cfg: SeparationConfig) -> str:
    """The LAS dimension that tells passes apart within a file ("": the files' own passes):
    ``[separation] passes``; "auto" is the laser-on intervals with a trajectory and the
    point_source_id (the flight line's) without one."""
    if cfg.passes == "auto":
        return "" if mission.trajectory is not None else "point_source_id"
    return "" if cfg.passes == "file" else cfg.passes


class _CellsJob(NamedTuple):
    """One file of the swath separation (what goes to a worker)."""

    path: str
    file: int
    sensor: str
    pass_number: int
    frame: GridFrame
    config: SeparationConfig
    split: str  #: a LAS dimension that tells passes apart, or ""
    #: the project, when its time base splits the file (by ``intervals``, the laser-on
    #: intervals) or its sensors (by ``channel``, the LAS scanner_channel; -1: all points)
    project: str = ""
    intervals: tuple[tuple[float, float], ...] = ()
    channel: int = -1


def _cells_job(job: _CellsJob) -> list[FileCells]:

    group = None
    if job.project:
        mission = task_mission(job.project)

        def group(src: Any, chunk: Any) -> Any:
            by_time = None
            if job.intervals:
                by_time = pass_of(
                    job.intervals, mission.point_times(src, np.asarray(chunk.gps_time))
                )
            passes = pass_groups(chunk, job.split, by_time, job.pass_number)
            if job.channel >= 0:  # the points of other scanners are left out (-1)
                passes = np.where(np.asarray(chunk.scanner_channel) == job.channel, passes, -1)
            return passes

    return file_cells(
        Path(job.path),
        job.file,
        job.sensor,
        job.pass_number,
        job.frame,
        job.config,
        job.split,
        group,
    )
