"""The procedure, as the paper's method section reads: each stage computes (its package's
``stage`` module: :mod:`mmsqa.segmentation.stage`, :mod:`mmsqa.planes.stage`, ...)
and its writer puts the result into its folder of the run (:mod:`mmsqa.report`)."""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .adjustment.result import AdjustmentResult
from .adjustment.rounds import Round, tie_and_adjust
from .apply.stage import ApplyResult, apply_corrections, corrected_paths
from .io.lock import output_lock
from .planes.stage import SourceFile, TiePlanesResult
from .project.checks import far_control, unused_sensors
from .project.mission import Mission
from .project.provenance import write_record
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
from .runtime.background import Background, Pending
from .runtime.executing import decoded_copies, executing, release_copies
from .runtime.executors import Executor
from .runtime.parallel import default_workers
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
    seconds = dict.fromkeys(("segment", "planes", "adjust", "apply", "separation", "report"), 0.0)
    clock = time.perf_counter()

    def lap(stage: str) -> None:  # the time since the last lap goes to ``stage``
        nonlocal clock
        now = time.perf_counter()
        seconds[stage] = seconds.get(stage, 0.0) + now - clock
        clock = now

    # the stages' side outputs (tables, figures) are written by forked processes while this
    # one goes on to apply the corrections (with more than one worker); all there at the end
    with (
        executing(mission, workers, executor) as ex,
        output_lock(root),
        decoded_copies(mission, root, ex) as decoded,
        Background(enabled=getattr(ex, "workers", 1) > 1) as side,
    ):
        where = ex.describe()
        log.info("running on %s", where)
        # the inputs' checksums as the run found them, taken beside the work (they read every
        # input once more: gigabytes on a day's mission)
        checksums = side.start("the inputs' checksums", lambda: input_checksums(mission))
        # the inputs' notes before the work (the verdict repeats them); far control on stderr:
        # a wrong CRS or swapped axes are worth a look before the work
        if unused := unused_sensors(mission):
            log.info("input note: %s", unused)
        if far := far_control(mission):
            log.warning("%s: %s", mission.control.source if mission.control else mission.path, far)
        log.info("tie planes and control, and the adjustment, coarse to fine as the data need")
        # the planes stage's first read bins the point times too: the laser-on intervals, and
        # the segmentation made of them, come out of it (one read of the files, not two)
        segmented: list[SegmentResult] = []
        seg_figures: list[Pending[list[Path]]] = []

        def segmenter(intervals: Sequence[tuple[float, float]]) -> Segmentation:
            start = time.perf_counter()
            log.info("segmenting the trajectory")
            segmented.append(segment(mission, intervals=intervals))
            if not seg_figures:  # the first segmentation's outputs, drawn beside matching and
                # the adjustment (where a core is often idle), not beside apply (where none is)
                first = segmented[0]
                seg_figures.append(
                    side.start(
                        "the segmentation's outputs",
                        lambda: write_segment_outputs(first, mission, root / "segments"),
                    )
                )
            seconds["segment"] += time.perf_counter() - start
            return segmented[-1].segmentation

        # the patches' samples wait beside the outputs (where a cluster's workers reach them);
        # an adjustment forms its normal equations on as many local processes as the budget
        # holds then (all cores beside a cluster)
        # the swath separation's cells are gathered where the planes stage and apply read
        plan = cells_plan(mission)
        cal = tie_and_adjust(
            mission,
            segmenter,
            executor=ex,
            store=root / "planes" / ".patch-samples",
            adjust_workers=getattr(ex, "fitting_workers", None),
            cells=plan,
            decoded=decoded,
        )
        ties, adj = cal.tie_planes, cal.adjustment
        lap("planes")  # the adjustments' share goes to "adjust", the segmentation's to "segment"
        seconds["planes"] -= cal.seconds.get("adjust", 0.0) + seconds["segment"]
        seconds["adjust"] += cal.seconds.get("adjust", 0.0)
        seg = segmented[0]
        lap("segment")
        # the separation as delivered now, and its cells let go (hundreds of MB on a city)
        cores = min(getattr(ex, "workers", 1), default_workers())  # this process's threads
        swath = [] if plan is None else [separation_of(plan, ties.cells, "before", cores)]
        ties = dataclasses.replace(ties, cells=())
        lap("separation")

        def planes_and_adjustment() -> None:
            write_planes_outputs(ties, mission, seg.segmentation, root / "planes")
            write_adjustment(adj, mission, seg.segmentation, root / "adjust")

        side.start("the tie planes' and the adjustment's outputs", planes_and_adjustment)
        log_adjustment_warnings(adj)  # here, not in the process that writes the outputs
        lap("planes")
        check_stop()
        # the verdict before the corrections are applied: an untrustworthy run corrects nothing
        verdict = summarize(mission, adj, tie_planes=ties, rounds=cal.rounds).verdict
        lap("adjust")
        applied = None
        if verdict.untrustworthy and not force:
            log.info(
                "the run is untrustworthy: no corrected files are written (force them with --force)"
            )
            _remove_stale_corrections(mission, root / "corrected")
        else:
            log.info("applying the corrections")
            applied = apply_corrections(
                mission,
                adj.corrections,
                root / "corrected",
                executor=ex,
                cells=plan,
                segmentation=seg.segmentation,
                decoded=decoded,
            )
        # the last read of the files: their copies' room given back, beside what follows
        copies_removed = release_copies(decoded)
        lap("apply")
        check_stop()
        log.info("measuring the swath separation")
        # the corrected points' cells were gathered where apply wrote them
        if plan is not None and applied is not None:
            swath.append(
                separation_of(plan, [c for f in applied.files for c in f.cells], "after", cores)
            )
            applied = dataclasses.replace(
                applied, files=tuple(dataclasses.replace(f, cells=()) for f in applied.files)
            )
        lap("separation")
        check_stop()
        side.join()  # every side output is there before the report and the run's record
        # the report shows the segmentation's figures as the segments folder has them
        keep_segmentation_pngs(
            seg.segmentation,
            mission.accuracy,
            seg.rows,
            segment_title(mission),
            [p.read_bytes() for p in seg_figures[0].result()],
        )
        log.info("writing the report")
        summary = write_report(
            root / "report",
            mission,
            seg,
            adj,
            applied,
            ties,
            checksums.result(),
            cal.rounds,
            tuple(swath),
            cores,
        )
        copies_removed()
        lap("report")
        total = sum(seconds.values())
        timing = {
            **{k: round(v, 3) for k, v in seconds.items()},
            "total": round(total, 3),
            "points": ties.points,
            "points_per_second": round(ties.points / total) if total else 0,
        }
        # whether each file was decoded once (its copy kept for apply) or at every read
        write_record(
            root / "report" / "run.toml",
            mission.config,
            project=str(mission.path),
            executor=where,
            seconds=timing,
            decoded_once=decoded is not None,
        )
    log.info("stage times: %s", describe_seconds(seconds, ties.points))
    return RunResult(seg, ties, adj, applied, summary, root, cal.rounds, seconds, tuple(swath))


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
