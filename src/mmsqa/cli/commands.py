"""The command line's commands: each turns its arguments into a call of the library and returns an
exit code."""

from __future__ import annotations

import argparse
import json
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING

from ..io.lock import output_lock
from ..project.provenance import versions
from .printing import _print_run, _print_sensors, _print_strips, _print_verdict

if TYPE_CHECKING:
    from ..project.mission import Mission
    from ..qa.verdict import Verdict
    from ..runtime.executors import Executor
    from ..segmentation.segments import Segmentation

__all__ = ["EXIT_CODES", "EXIT_ERROR", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_RED"]


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..simulate.mission import simulate

    result = simulate(
        args.out,
        seed=args.seed,
        preset_name=args.preset,
        show_progress=not args.quiet,
        replace=args.replace,
    )
    print(
        f"simulated {result.point_count:,} points in {result.files} files "
        f"({result.seconds_of_scanning:.0f} s of scanning) into {result.folder}"
    )
    print(f"project file: {result.project}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from ..project.info import format_info, mission_info
    from ..project.mission import load_mission

    info = mission_info(load_mission(args.mission))
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        print(format_info(info))
    return 1 if any("problem" in f for f in info["files"]) else 0


def _cmd_segment(args: argparse.Namespace) -> int:
    from ..pipeline import output_folder
    from ..project.mission import load_mission
    from ..report.segments import write_segment_outputs
    from ..segmentation.stage import segment

    mission = load_mission(args.mission)
    stage = segment(mission, edited=args.segments)
    folder = output_folder(mission, "segments", args.out)
    with output_lock(folder):
        write_segment_outputs(stage, mission, folder)
    seg = stage.segmentation
    flagged = [r for r in stage.rows if r["flag"]]
    print(f"{len(seg.intervals)} laser-on interval(s), {len(seg.segments)} segment(s) -> {folder}")
    print(
        f"{'seg':>4} {'int':>4} {'start [s]':>12} {'end [s]':>12} {'dur [s]':>8} {'RMS mean':>9} "
        f"{'RMS max':>8} {'ctrl':>5}  flag"
    )
    for r in stage.rows:
        print(
            f"{r['segment']:4d} {r['interval']:4d} {r['start']:12.3f} {r['end']:12.3f} {r['duration']:8.1f} "
            f"{r.get('rms_mean', float('nan')):9.3f} {r.get('rms_max', float('nan')):8.3f} "
            f"{r['control']:5d}  {r['flag']}"
        )
    if flagged:
        print(
            f"warning: {len(flagged)} segment(s) without control: their corrections rest on tie planes "
            "and continuity alone"
        )
    print(f"edit {folder / 'segments.csv'} and run again with --segments to change the segments")
    return 0


def _segmentation(mission: Mission, segments: Path | None) -> Segmentation:
    """The edited segments file if one is given, else the automatic segmentation."""
    from ..io.segments import read_segments
    from ..segmentation.bins import laser_on_intervals
    from ..segmentation.segments import segment_mission

    cfg = mission.config.segment
    if segments:
        return read_segments(segments, laser_on_intervals(mission, cfg.laser_gap), cfg.shortest)
    return segment_mission(mission)


def _executor(mission: Mission, args: argparse.Namespace) -> AbstractContextManager[Executor]:
    """The executor the options ask for, as a context that closes it (a Dask client it connected)."""
    from ..runtime.executing import executor_for
    from ..runtime.executors import closing

    return closing(executor_for(mission, args.workers, args.scheduler, args.memory))


def _cmd_planes(args: argparse.Namespace) -> int:
    from ..pipeline import output_folder
    from ..planes.stage import extract_tie_planes
    from ..project.mission import load_mission
    from ..report.planes import write_planes_outputs

    mission = load_mission(args.mission)
    seg = _segmentation(mission, args.segments)
    folder = output_folder(mission, "planes", args.out)
    with _executor(mission, args) as ex, output_lock(folder):
        stage = extract_tie_planes(mission, seg, executor=ex, store=folder / ".patch-samples")
        write_planes_outputs(stage, mission, seg, folder)
    seen = sum(o.seen for o in stage.control)
    print(
        f"{stage.patches} planar patches, {stage.candidates} tie planes found, {len(stage.ties)} selected, "
        f"{stage.ambiguous} ambiguous groups dropped -> {folder}"
    )
    print(f"control: {seen} sightings in {len(stage.control)} file neighbourhoods")
    if stage.unseen:
        print(f"warning: control not seen well by any pass: {', '.join(stage.unseen)}")
    return 0


def _cmd_adjust(args: argparse.Namespace) -> int:
    from ..adjustment.data import AdjustmentData
    from ..adjustment.stage import adjust
    from ..pipeline import log_adjustment_warnings, output_folder, write_adjustment
    from ..planes.stage import extract_tie_planes
    from ..project.mission import load_mission
    from ..report.planes import write_planes_outputs

    mission = load_mission(args.mission)
    seg = _segmentation(mission, args.segments)
    if args.planes:
        samples = AdjustmentData.load(Path(args.planes) / "tie-samples.npz")
    else:
        folder = output_folder(mission, "planes")
        with _executor(mission, args) as ex, output_lock(folder):
            ties = extract_tie_planes(mission, seg, executor=ex, store=folder / ".patch-samples")
            write_planes_outputs(ties, mission, seg, folder)
        samples = ties.samples
    result = adjust(mission, samples, seg, workers=args.workers)
    folder = output_folder(mission, "adjust", args.out)
    with output_lock(folder):
        write_adjustment(result, mission, seg, folder)
    log_adjustment_warnings(result)
    s = result.summary()
    state = "converged" if s.converged else "did NOT converge"
    print(
        f"adjustment {state} in {s.iterations} iterations ({s.rounds} rounds): sigma0 {s.sigma0:.3f}, "
        f"redundancy {s.redundancy:,} -> {folder}"
    )
    _print_sensors(result.sensor_estimates())
    for role in ("control", "check"):
        r = result.separation_stats(role)
        if r["looks"]:
            print(
                f"  {role} points: RMS separation {r['rms_before'] * 100:.1f} cm before, "
                f"{r['rms_after'] * 100:.1f} cm after ({int(r['points'])} points, {int(r['looks'])} looks)"
            )
    if result.removed:
        print(f"  removed: {len(result.removed)} observation groups (see removed.csv)")
    for w in s.warnings:
        print(f"warning: {w}")
    return 0


def _cmd_apply(args: argparse.Namespace) -> int:
    from ..adjustment.corrections import Corrections
    from ..apply.stage import apply_corrections
    from ..pipeline import output_folder
    from ..project.mission import load_mission

    mission = load_mission(args.mission)
    corrections = Corrections.load(args.corrections)
    files = None
    if args.files:
        files = []
        for f in args.files:
            sensor, _, path = f.partition("=")
            if not path or sensor not in mission.calibration:
                from ..errors import ConfigError

                raise ConfigError(
                    args.mission,
                    f"--file {f!r} must be SENSOR=PATH with a sensor of the "
                    f"calibration ({', '.join(mission.calibration)})",
                )
            files.append((sensor, Path(path)))
    folder = output_folder(mission, "corrected", args.out)
    with _executor(mission, args) as ex, output_lock(folder):
        stage = apply_corrections(mission, corrections, folder, files, executor=ex)
    print(
        f"corrected {stage.points:,} points in {len(stage.files)} files (RMS shift {stage.rms_shift * 100:.1f} cm) "
        f"and the trajectory -> {folder}"
    )
    return 0


#: The exit codes, the one table (docs/reference.md lists it): done, whatever the verdict unless
#: --strict; a clear error in an input, an output or the command, OS errors included; a red
#: verdict under --strict; interrupted (Ctrl-C, SIGTERM), with no partial output left
EXIT_OK, EXIT_ERROR, EXIT_RED, EXIT_INTERRUPTED = 0, 2, 3, 130


EXIT_CODES = {
    EXIT_OK: "done",
    EXIT_ERROR: "a clear error in an input, an output or the command",
    EXIT_RED: "a red verdict under --strict",
    EXIT_INTERRUPTED: "interrupted",
}


def _exit(verdict: Verdict, strict: bool) -> int:
    return EXIT_RED if strict and verdict.status == "red" else EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from ..pipeline import run
    from ..project.mission import load_mission

    mission = load_mission(args.project)
    if mission.trajectory is None:
        from ..pipeline import run_without_trajectory

        with _executor(mission, args) as ex:
            strips = run_without_trajectory(mission, args.out, executor=ex)
        _print_strips(strips)
        return _exit(strips.verdict, args.strict)
    with _executor(mission, args) as ex:
        result = run(mission, args.out, executor=ex, force=args.force)
    _print_run(result)
    return _exit(result.summary.verdict, args.strict)


def _cmd_demo(args: argparse.Namespace) -> int:
    from ..pipeline import run
    from ..project.mission import load_mission
    from ..simulate.mission import simulate

    sim = simulate(
        args.folder,
        seed=args.seed,
        preset_name=args.preset,
        show_progress=not args.quiet,
        replace=True,
    )
    print(f"simulated {sim.point_count:,} points in {sim.files} files into {sim.folder}")
    mission = load_mission(sim.project)
    with _executor(mission, args) as ex:
        result = run(mission, executor=ex, force=args.force)
    _print_run(result)
    from ..simulate.evaluate import point_errors

    corrected = None if result.applied is None else result.folder / "corrected" / "lidar"
    print(point_errors(mission, corrected).text())
    return _exit(result.summary.verdict, args.strict)


def _cmd_report(args: argparse.Namespace) -> int:
    from ..report.rejudge import judge_again

    changes = {
        k: getattr(args, k)
        for k in ("horizontal_rmse", "vertical_rmse", "relative_rmse", "min_check_points")
        if getattr(args, k) is not None
    }
    verdict = judge_again(args.folder, changes)
    _print_verdict(verdict)
    print(f"report: {args.folder / 'report' / 'report.html'}")
    return _exit(verdict, args.strict)


def _cmd_init(args: argparse.Namespace) -> int:
    from ..project.init import write_project_template

    path = write_project_template(args.folder, args.force)
    print(f"wrote {path}; check the FILL IN lines, then: mmsqa run {path}")
    return 0


def _cmd_versions(args: argparse.Namespace) -> int:
    found = versions()
    width = max(map(len, found)) + 1
    for k, v in found.items():
        print(f"{k:{width}} {v}")
    return 0
