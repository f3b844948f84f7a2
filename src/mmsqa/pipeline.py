"""The procedure, stage by stage, as the paper's method section reads. Each stage takes the mission
and its own section of the config, writes its outputs into a folder and returns what the next
stage needs."""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .io.segments import read_segments, write_segments
from .mission import Mission, share_mission
from .parallel import Executor, closing, make_executor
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

__all__ = ["SegmentStage", "segment_stage", "PlanesStage", "planes_stage", "AdjustStage", "adjust_stage",
           "ApplyStage", "apply_stage", "RunResult", "run", "output_folder"]  # fmt: skip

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
        seg = read_segments(edited, intervals, cfg.shortest)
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


@dataclass(frozen=True)
class PlanesStage:
    ties: list  #: the selected tie planes (mmsqa.planes.match.TiePlane)
    candidates: int  #: tie planes found before selection
    ambiguous: int  #: groups of patches dropped because they did not agree on one plane
    patches: int  #: patches extracted in all files
    control: list  #: mmsqa.control.ControlObservation of every control point in every file
    unseen: list[str]  #: ids of control points that no file sees well
    files: list[tuple[str, str, int]]  #: (sensor, path, pass) of every file
    folder: Path
    points: int = 0  #: points read in all files
    samples: object = None  #: mmsqa.adjust.data.AdjustmentData, the adjustment's input


def executor_for(mission: Mission, workers: int | None = None, scheduler: str | None = None,
                 memory: str | None = None) -> Executor:  # fmt: skip
    """The executor of a run: the command line's choices over the project file's [execution]."""
    ex = mission.config.execution
    budget = memory or ex.memory
    where = "--memory" if memory else f"{mission.path}: [execution] memory"
    return make_executor(workers or ex.workers, ex.scheduler if scheduler is None else scheduler,
                         budget, where)  # fmt: skip


@contextmanager
def _executing(
    mission: Mission, workers: int | None, executor: Executor | None
) -> Iterator[Executor]:
    """``executor``, or one made for this call (and closed after it)."""
    if executor is not None:
        yield executor
        return
    with closing(executor_for(mission, workers)) as made:
        yield made


def planes_stage(mission: Mission, out: str | Path | None = None, segmentation: Segmentation | None = None,
                 workers: int | None = None, executor: Executor | None = None) -> PlanesStage:  # fmt: skip
    """Extract planes per sensor and pass, match them into tie planes, select, locate control
    (section 3.1); write the tie planes, counts, control table, samples and a map."""
    from .adjust.data import AdjustmentData
    from .planes.extract import load_samples, scan_file
    from .planes.match import match_patches
    from .planes.select import select_tie_planes
    from .report.planes import write_planes_outputs

    cfg = mission.config.planes
    folder = output_folder(mission, "planes", out)
    if segmentation is None:
        segmentation = segment_mission(mission)
    # the workers leave the patches' samples in a store beside the outputs; the selected tie
    # planes' samples are read back, the others never enter the main process
    store = folder / ".patch-samples"
    jobs = [(str(mission.path), k, str(store)) for k in range(len(mission.all_files()))]
    try:
        with share_mission(mission), _executing(mission, workers, executor) as ex:
            scans = ex.map(scan_file, jobs, progress="planes")
        patches = [p for s in scans for p in s.patches]
        ties, ambiguous = match_patches(patches, cfg)
        selected = select_tie_planes(ties, cfg, segmentation)
        load_samples([p for t in selected for p in t.patches], store)
    finally:
        shutil.rmtree(store, ignore_errors=True)
    # by control point, then file, each file's looks in their order
    observations = sorted((o for s in scans for o in s.control), key=lambda o: (o.control, o.file))
    seen = {o.control for o in observations if o.seen}
    ids = [] if mission.control is None else list(mission.control.ids)
    unseen = [ids[c] for c in range(len(ids)) if c not in seen]
    files = []
    for s in scans:
        times = np.concatenate([p.sample_t for p in s.patches]) if s.patches else np.zeros(0)
        mid = float(np.median(times)) if times.size else np.nan
        k = next((i + 1 for i, (a, b) in enumerate(segmentation.intervals) if a <= mid <= b), 0)
        files.append((s.sensor, s.path, k))
    stage = PlanesStage(selected, len(ties), ambiguous, len(patches), observations, unseen, files,
                        folder, sum(s.points for s in scans))  # fmt: skip
    stage = dataclasses.replace(stage, samples=AdjustmentData.from_stage(mission, stage))
    write_planes_outputs(mission, stage, segmentation)
    write_record(folder / "planes-run.toml", cfg, project=str(mission.path), patches=len(patches),
                 tie_planes_found=len(ties), tie_planes_selected=len(selected), ambiguous=ambiguous,
                 control_unseen=unseen)  # fmt: skip
    return stage


@dataclass(frozen=True)
class AdjustStage:
    samples: object  #: mmsqa.adjust.data.AdjustmentData, the input
    result: object  #: mmsqa.adjust.adjustment.AdjustmentResult
    corrections: object  #: mmsqa.adjust.corrections.Corrections
    separations: list  #: mmsqa.adjust.check.Separation of every look at every control point
    summary: dict
    folder: Path
    before: object = None  #: mmsqa.adjust.solve.Normals with no corrections: the residuals before


def adjust_stage(mission: Mission, samples, segmentation: Segmentation,
                 out: str | Path | None = None, workers: int | None = None) -> AdjustStage:  # noqa: ANN001 # fmt: skip
    """The self-calibration block adjustment (sections 2-3): estimate the corrections from the
    tie planes and the control of ``samples`` (a :class:`mmsqa.adjust.data.AdjustmentData`),
    measure control and check points before and after, and write the results. ``workers``:
    local processes that form the normal equations (all cores by default)."""
    from .adjust.adjustment import adjust
    from .adjust.check import control_separations
    from .adjust.corrections import Corrections
    from .adjust.solve import evaluate
    from .report.adjustment import write_adjust_outputs

    cfg = mission.config.adjust
    folder = output_folder(mission, "adjust", out)
    result = adjust(mission, samples, segmentation, cfg, workers)
    before = evaluate(result.problem, np.zeros(result.layout.size))
    removed = {g.control for g in result.problem.planes if g.removed and g.control >= 0}
    removed |= {t.control for t in result.problem.targets if t.removed}
    seps = control_separations(samples, result.layout, result.theta, result.problem.calibration,
                               mission.local_trajectory, removed)  # fmt: skip
    corrections = Corrections.from_result(result.layout, result.theta, result.covariance)
    summary = write_adjust_outputs(folder, result, before, seps, corrections, segmentation)
    write_record(folder / "adjust-run.toml", cfg, project=str(mission.path),
                 workers=result.problem.workers, sigma0=result.sigma0, iterations=len(result.iterations),
                 converged=result.converged,
                 removed=len(result.removed), warnings=len(result.warnings))  # fmt: skip
    for w in result.warnings:
        log.warning("%s", w)
    return AdjustStage(samples, result, corrections, seps, summary, folder, before)


@dataclass(frozen=True)
class ApplyStage:
    files: list  #: mmsqa.apply.AppliedFile of every file written
    trajectory: Path | None
    folder: Path


def apply_stage(mission: Mission, corrections, out: str | Path | None = None,
                files: list[tuple[str, Path]] | None = None, workers: int | None = None,
                executor: Executor | None = None) -> ApplyStage:  # noqa: ANN001 # fmt: skip
    """Write the corrected point clouds (one per input file, same name, into ``out``/lidar) and
    the corrected trajectory (``out``/trajectory.sbet). ``files``: (sensor, path) pairs, all of
    the mission's by default."""
    from .apply import apply_trajectory

    folder = output_folder(mission, "corrected", out)
    files = files if files is not None else mission.all_files()
    names = [Path(p).name for _, p in files]
    if len(set(names)) != len(names):
        from .errors import OutputError

        raise OutputError(f"{folder}: two input files share a name; give them distinct names")
    jobs = [
        (str(mission.path), corrections, s, str(p), str(folder / "lidar" / Path(p).name))
        for s, p in files
    ]
    with share_mission(mission), _executing(mission, workers, executor) as ex:
        done = ex.map(_apply_job, jobs, progress="apply")
    traj = apply_trajectory(mission, corrections, folder / "trajectory.sbet")
    write_record(folder / "apply-run.toml", mission.config.adjust, project=str(mission.path),
                 files=[str(d.target) for d in done], points=sum(d.points for d in done),
                 trajectory=str(traj))  # fmt: skip
    return ApplyStage(done, traj, folder)


def _apply_job(job):  # noqa: ANN001, ANN202
    from .apply import apply_file
    from .mission import task_mission

    project, corrections, sensor, path, target = job
    return apply_file(task_mission(project), corrections, sensor, Path(path), Path(target))


@dataclass(frozen=True)
class RunResult:
    segment: SegmentStage
    planes: PlanesStage
    adjust: AdjustStage
    applied: ApplyStage
    summary: dict
    folder: Path  #: the output folder; the report is folder / "report" / "report.html"


def run(mission: Mission, out: str | Path | None = None, workers: int | None = None,
        executor: Executor | None = None) -> RunResult:  # fmt: skip
    """The whole procedure: segment, tie planes and control, adjust, apply, report. The per-file
    stages run on ``executor`` (by default as the project's [execution] says, ``workers``
    overriding its number of local workers)."""
    from .parallel import check_stop
    from .report.qa import write_report

    root = Path(out) if out is not None else mission.root / mission.config.project.output
    with _executing(mission, workers, executor) as ex:
        where = ex.describe()
        log.info("running on %s", where)
        log.info("segmenting the trajectory")
        seg = segment_stage(mission, root / "segments")
        log.info("extracting and matching tie planes, locating control")
        planes = planes_stage(mission, root / "planes", seg.segmentation, executor=ex)
        check_stop()
        log.info("adjusting")
        # as many local processes as the budget holds now (all cores beside a cluster)
        fitting = getattr(ex, "fitting_workers", None)
        adj = adjust_stage(mission, planes.samples, seg.segmentation, root / "adjust",
                           fitting() if fitting else None)  # fmt: skip
        check_stop()
        log.info("applying the corrections")
        applied = apply_stage(mission, adj.corrections, root / "corrected", executor=ex)
        check_stop()
    log.info("writing the report")
    summary = write_report(root / "report", mission, seg, adj, applied)
    write_record(root / "report" / "run.toml", mission.config, project=str(mission.path),
                 executor=where)  # fmt: skip
    return RunResult(seg, planes, adj, applied, summary, root)
