"""The procedure, as the paper's method section reads: one read of the files as delivered
(:func:`mmsqa.planes.stage.scan_mission`), the segmentation of the laser-on intervals it found,
tie planes and the adjustment coarse to fine, the verdict, the corrections applied, the swath
separation before and after, the report. Each stage computes (its package's ``stage`` module)
and its writer puts the result into its folder of the run (:mod:`mmsqa.report`); the executor,
the clocks, the side outputs and the release of memory and disk are the run's context
(:class:`mmsqa.runtime.context.RunContext`)."""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path

from .adjustment.result import AdjustmentResult
from .adjustment.rounds import Round, first_coarse, tie_and_adjust
from .apply.stage import ApplyResult, apply_corrections, corrected_paths
from .io.lock import output_lock
from .planes.stage import SourceFile, TiePlanesResult, scan_mission
from .project.checks import far_control, unused_sensors
from .project.mission import Mission
from .project.provenance import write_record
from .qa.cells import CellsPlan
from .qa.separation import SeparationResult
from .qa.strips import StripsResult, delivered_control, delivered_separations
from .qa.swath import cells_plan, separation_of, swath_separation
from .report.adjustment import write_adjust_outputs
from .report.figures import keep_segmentation_pngs, segment_title
from .report.planes import write_planes_outputs
from .report.qa import write_report
from .report.segments import write_segment_outputs
from .report.strips import write_strips_report
from .report.summary import QaSummary, input_checksums, summarize
from .runtime.context import RunContext
from .runtime.executing import executing
from .runtime.executors import Executor
from .runtime.signals import check_stop
from .segmentation.segments import Segmentation
from .segmentation.stage import SegmentResult, segment

__all__ = [
    "RunResult",
    "run",
    "run_without_trajectory",
    "output_folder",
    "write_adjustment",
    "log_adjustment_warnings",
]

log = logging.getLogger(__name__)


def output_folder(mission: Mission, stage: str, out: str | Path | None = None) -> Path:
    """``out``, or the project's output folder / ``stage``."""
    return Path(out) if out is not None else mission.root / mission.config.project.output / stage


@dataclass(frozen=True)
class RunResult:
    segment: SegmentResult
    tie_planes: TiePlanesResult
    adjustment: AdjustmentResult
    #: the corrected files; None when the verdict found the run untrustworthy (and not forced)
    applied: ApplyResult | None
    summary: QaSummary
    folder: Path  #: the output folder; the report is folder / "report" / "report.html"
    rounds: tuple[Round, ...] = ()  #: coarse to fine: every round that led to the adjustment
    #: wall-clock seconds of each stage (segment, planes, adjust, apply, separation, report)
    seconds: dict[str, float] = field(default_factory=dict)
    #: the swath separation before and after (after: when corrected files were written)
    swath: tuple[SeparationResult, ...] = ()


def run(
    mission: Mission,
    out: str | Path | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    force: bool = False,
) -> RunResult:
    """The whole procedure: segment, tie planes and control, adjust, judge, apply, report. The
    per-file stages run on ``executor`` (by default as the project's [execution] says,
    ``workers`` overriding its number of local workers). A run the verdict finds untrustworthy
    writes no corrected files, unless ``force``. A mission without a trajectory:
    :func:`run_without_trajectory`."""
    mission.require_trajectory("the adjustment (mmsqa run does the QA of strips without one)")
    root = Path(out) if out is not None else mission.root / mission.config.project.output
    with RunContext(mission, root, workers, executor) as run:
        log.info("running on %s", run.executor.describe())
        # the inputs' checksums as the run found them, beside the work (one more read of each)
        checksums = run.beside("the inputs' checksums", lambda: input_checksums(mission))
        _note_inputs(mission)
        plan = cells_plan(mission)  # the swath separation's cells, gathered where files are read
        with run.stage("planes"):  # one read of the files as delivered, for every consumer
            log.info("reading the files: patches, control, time bins, separation cells")
            first = scan_mission(
                mission,
                executor=run.executor,
                store=run.samples,
                coarse=first_coarse(mission),
                cells=plan,
                decoded=run.decoded,
            )
        with run.stage("segment"):  # made of the laser-on intervals the read found
            log.info("segmenting the trajectory")
            seg = segment(mission, intervals=first.intervals)
        seg_figures = run.beside(
            "the segmentation's outputs",
            lambda: write_segment_outputs(seg, mission, root / "segments"),
        )
        log.info("tie planes and control, and the adjustment, coarse to fine as the data need")
        cal = tie_and_adjust(
            mission,
            seg.segmentation,
            first,
            executor=run.executor,
            store=run.samples,
            adjust_workers=getattr(run.executor, "fitting_workers", None),
            cells=plan,
            decoded=run.decoded,
        )
        run.count(cal.seconds)
        ties, adj = cal.tie_planes, cal.adjustment
        with run.stage("separation"):  # as delivered; its cells let go (hundreds of MB)
            before = [] if plan is None else [separation_of(plan, ties.cells, "before", run.cores)]
            ties = dataclasses.replace(ties, cells=())
        run.beside(
            "the tie planes' and the adjustment's outputs",
            lambda: _write_planes_and_adjustment(ties, adj, mission, seg.segmentation, root),
        )
        log_adjustment_warnings(adj)  # here, not in the process that writes the outputs
        check_stop()
        with run.stage("adjust"):  # judged before the corrections are applied
            verdict = summarize(mission, adj, tie_planes=ties, rounds=cal.rounds).verdict
        with run.stage("apply"):
            applied = _apply(mission, adj, seg, verdict.untrustworthy and not force, run, plan)
            run.release_copies()  # the last read of the files
        check_stop()
        with run.stage("separation"):  # the corrected points' cells, gathered where apply wrote
            after, applied = _separation_after(plan, applied, run.cores)
        swath = tuple(before + after)
        check_stop()
        run.side.join()  # every side output is there before the report and the run's record
        with run.stage("report"):
            log.info("writing the report")
            # the report shows the segmentation's figures as the segments folder has them
            keep_segmentation_pngs(
                seg.segmentation,
                mission.accuracy,
                seg.rows,
                segment_title(mission),
                [p.read_bytes() for p in seg_figures.result()],
            )
            summary = write_report(
                root / "report",
                mission,
                seg,
                adj,
                applied,
                ties,
                checksums.result(),
                cal.rounds,
                swath,
                run.cores,
            )
            run.wait_for_copies()
        _write_run_record(run, ties.points)
    log.info("stage times: %s", describe_seconds(run.seconds, ties.points))
    return RunResult(seg, ties, adj, applied, summary, root, cal.rounds, run.seconds, swath)


def _note_inputs(mission: Mission) -> None:
    """The inputs' notes before the work (the verdict repeats them); far control on stderr:
    a wrong CRS or swapped axes are worth a look before the work."""
    if unused := unused_sensors(mission):
        log.info("input note: %s", unused)
    if far := far_control(mission):
        log.warning("%s: %s", mission.control.source if mission.control else mission.path, far)


def _write_planes_and_adjustment(
    ties: TiePlanesResult,
    adj: AdjustmentResult,
    mission: Mission,
    segmentation: Segmentation,
    root: Path,
) -> None:
    write_planes_outputs(ties, mission, segmentation, root / "planes")
    write_adjustment(adj, mission, segmentation, root / "adjust")


def _apply(
    mission: Mission,
    adj: AdjustmentResult,
    seg: SegmentResult,
    untrustworthy: bool,
    run: RunContext,
    plan: CellsPlan | None,
) -> ApplyResult | None:
    """The corrected files, unless the verdict found the run untrustworthy (then an earlier
    run's corrected files are removed: none stands beside a verdict that says no)."""
    if untrustworthy:
        log.info(
            "the run is untrustworthy: no corrected files are written (force them with --force)"
        )
        _remove_stale_corrections(mission, run.root / "corrected")
        return None
    log.info("applying the corrections")
    return apply_corrections(
        mission,
        adj.corrections,
        run.root / "corrected",
        executor=run.executor,
        cells=plan,
        segmentation=seg.segmentation,
        decoded=run.decoded,
    )


def _separation_after(
    plan: CellsPlan | None, applied: ApplyResult | None, cores: int
) -> tuple[list[SeparationResult], ApplyResult | None]:
    """The swath separation of the corrected points, and the applied files' cells let go."""
    if plan is None or applied is None:
        return [], applied
    log.info("measuring the swath separation")
    after = separation_of(plan, [c for f in applied.files for c in f.cells], "after", cores)
    files = tuple(dataclasses.replace(f, cells=()) for f in applied.files)
    return [after], dataclasses.replace(applied, files=files)


def _write_run_record(run: RunContext, points: int) -> None:
    """The run's record: the effective config, the executor and every stage's time."""
    total = sum(run.seconds.values())
    timing = {
        **{k: round(v, 3) for k, v in run.seconds.items()},
        "total": round(total, 3),
        "points": points,
        "points_per_second": round(points / total) if total else 0,
    }
    # whether each file was decoded once (its copy kept for apply) or at every read
    write_record(
        run.root / "report" / "run.toml",
        run.mission.config,
        project=str(run.mission.path),
        executor=run.executor.describe(),
        seconds=timing,
        decoded_once=run.decoded is not None,
    )


def describe_seconds(seconds: dict[str, float], points: int) -> str:
    """The stages' times in one line, with the points read per second of the whole."""
    total = sum(seconds.values())
    parts = ", ".join(f"{k} {v:.1f} s" for k, v in seconds.items())
    rate = f", {points / total:,.0f} points per second" if total > 0 else ""
    return f"{total:.1f} s ({parts}){rate}"


def run_without_trajectory(
    mission: Mission,
    out: str | Path | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
) -> StripsResult:
    """The QA of strips delivered without a trajectory (:mod:`mmsqa.qa.strips`): the swath
    separation and the check points as delivered, and a report that says what could not be
    checked."""

    root = Path(out) if out is not None else mission.root / mission.config.project.output
    with executing(mission, workers, executor) as ex, output_lock(root):
        log.info("no trajectory: the relative accuracy and the check points, as delivered")
        files = [SourceFile(s, str(p), 0) for s, p in mission.all_files()]
        swath = swath_separation(mission, files, executor=ex)
        looks = delivered_control(mission, ex)
        seps = delivered_separations(mission, looks)
        summary, verdict = write_strips_report(root / "report", mission, swath, looks, seps)
        write_record(
            root / "report" / "run.toml",
            mission.config,
            project=str(mission.path),
            executor=ex.describe(),
        )
        return StripsResult(swath, tuple(looks), summary, verdict, root)


def _remove_stale_corrections(mission: Mission, folder: Path) -> None:
    """Remove what an earlier run into this folder corrected, so that no corrected file stands
    beside a verdict that says the data cannot be corrected (only the files a run writes)."""
    gone = [p for p in corrected_paths(mission, folder) if p.is_file()]
    for p in gone:
        p.unlink()
    if gone:
        log.warning(
            "removed %d corrected files of an earlier run from %s: this run is untrustworthy",
            len(gone),
            folder,
        )


def write_adjustment(
    result: AdjustmentResult, mission: Mission, segmentation: Segmentation, folder: Path
) -> None:
    """The adjustment's outputs and its record."""

    write_adjust_outputs(result, folder, segmentation)
    write_record(
        folder / "adjust-run.toml",
        result.config,
        project=str(mission.path),
        workers=result.workers,
        sigma0=result.sigma0,
        iterations=len(result.iterations),
        converged=result.converged,
        removed=len(result.removed),
        warnings=len(result.warnings),
    )


def log_adjustment_warnings(result: AdjustmentResult) -> None:
    """The adjustment's warnings in the log."""
    for w in result.warnings:
        log.info("adjustment warning: %s", w)
