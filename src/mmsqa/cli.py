"""The `mmsqa` command line: parse, call the library, print a summary, return an exit code."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING

from . import __version__
from .errors import MmsqaError
from .io.lock import output_lock
from .project.provenance import versions
from .simulate.presets import PRESETS

if TYPE_CHECKING:
    from .adjustment.result import SensorEstimate
    from .pipeline import RunResult
    from .project.mission import Mission
    from .qa.strips import StripsResult
    from .qa.verdict import Verdict
    from .runtime.parallel import Executor
    from .segmentation.segments import Segmentation

__all__ = ["main", "versions"]

EPILOG = """\
Typical use:
  mmsqa demo                                       simulate a mission and run it: the QA report
  mmsqa init FOLDER                                a commented project file for your data
  mmsqa run FOLDER/project.toml                    the whole procedure on your data
  mmsqa info mission                               check what a mission holds
  mmsqa report FOLDER --vertical-rmse 0.02         judge a finished run again with other tolerances
  mmsqa segment | planes | adjust | apply mission  one stage at a time

A mission is a folder with project.toml (or the path of a project file): it names the LAS/LAZ
files per sensor, the trajectory (SBET or ASCII) with its accuracy file, the mounting
calibration and the control.
"""


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate.mission import simulate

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
    from .project.info import format_info, mission_info
    from .project.mission import load_mission

    info = mission_info(load_mission(args.mission))
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        print(format_info(info))
    return 1 if any("problem" in f for f in info["files"]) else 0


def _cmd_segment(args: argparse.Namespace) -> int:
    from .pipeline import output_folder
    from .project.mission import load_mission
    from .report.segments import write_segment_outputs
    from .segmentation.stage import segment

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
    from .io.segments import read_segments
    from .segmentation.segments import laser_on_intervals, segment_mission

    cfg = mission.config.segment
    if segments:
        return read_segments(segments, laser_on_intervals(mission, cfg.laser_gap), cfg.shortest)
    return segment_mission(mission)


def _executor(mission: Mission, args: argparse.Namespace) -> AbstractContextManager[Executor]:
    """The executor the options ask for, as a context that closes it (a Dask client it connected)."""
    from .runtime.executing import executor_for
    from .runtime.parallel import closing

    return closing(executor_for(mission, args.workers, args.scheduler, args.memory))


def _add_execution(p: argparse.ArgumentParser) -> None:
    e = p.add_argument_group("execution (over the project's [execution])")
    e.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    e.add_argument(
        "--memory",
        metavar="SIZE",
        help="memory budget of a local run, e.g. 4GB: fewer workers if it holds fewer",
    )
    e.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the per-file stages on the Dask cluster of this scheduler (tcp://host:8786)",
    )


def _cmd_planes(args: argparse.Namespace) -> int:
    from .pipeline import output_folder
    from .planes.stage import extract_tie_planes
    from .project.mission import load_mission
    from .report.planes import write_planes_outputs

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
    from .adjustment.data import AdjustmentData
    from .adjustment.stage import adjust
    from .pipeline import log_adjustment_warnings, output_folder, write_adjustment
    from .planes.stage import extract_tie_planes
    from .project.mission import load_mission
    from .report.planes import write_planes_outputs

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


def _print_sensors(estimates: dict[str, SensorEstimate]) -> None:
    for name, e in estimates.items():
        bs = ", ".join(f"{x:+.4f}" for x in e.boresight_deg)
        la = ", ".join(f"{x * 1000:+.1f}" for x in e.lever_arm_m)
        late = f", latency {1000 * e.latency_s:+.2f} ms" if e.latency_std_s else ""
        print(f"  {name}: boresight [{bs}] deg, lever arm [{la}] mm{late}")


def _cmd_apply(args: argparse.Namespace) -> int:
    from .adjustment.corrections import Corrections
    from .apply.stage import apply_corrections
    from .pipeline import output_folder
    from .project.mission import load_mission

    mission = load_mission(args.mission)
    corrections = Corrections.load(args.corrections)
    files = None
    if args.files:
        files = []
        for f in args.files:
            sensor, _, path = f.partition("=")
            if not path or sensor not in mission.calibration:
                from .errors import ConfigError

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


def _print_verdict(verdict: Verdict) -> None:
    print(f"QA verdict: {verdict.headline()}")
    for r in verdict.reasons:
        print(f"  - {r.severity} ({r.kind}): {r.text}")


def _print_run(result: RunResult) -> None:
    s = result.summary
    _print_verdict(s.verdict)
    a = s.adjustment
    print(
        f"adjustment: {'converged' if a.converged else 'did NOT converge'} in {a.iterations} iterations, "
        f"sigma0 {a.sigma0:.3f}, {a.tie_planes} tie planes"
    )
    if a.point_sigma_estimated_m == a.point_sigma_estimated_m:  # estimated (not NaN)
        print(
            f"  variance components: tie point {1000 * a.point_sigma_estimated_m:.2f} mm, shared by a patch "
            f"{1000 * a.patch_sigma_estimated_m:.2f} mm"
        )
    if a.attitude:
        print(f"  trajectory attitude: {a.attitude}")
    for r in s.rounds:
        if len(s.rounds) > 1:
            print(f"  round {r['number']} ({r['kind']}, {r['tie_planes']} tie planes): {r['why']}")
    for role in ("control", "check"):
        st = s.separations[role]
        if st["looks"]:
            print(
                f"  {role} points: RMS separation {st['rms_before'] * 100:.1f} cm before -> {st['rms_after'] * 100:.1f} cm after "
                f"({int(st['looks'])} looks)"
            )
    c = s.accuracy["after"]
    if c["points"]:
        print(
            f"  check points (ASPRS Edition 2, {int(c['points'])} points): RMSE_H {c['rmse_h'] * 100:.1f} cm, "
            f"RMSE_V {c['rmse_v'] * 100:.1f} cm (measured {c['rmse_h_measured'] * 100:.1f} and "
            f"{c['rmse_v_measured'] * 100:.1f} cm, with the survey's own accuracy)"
        )
    for surface in ("ground", "facade"):
        rows = [
            r
            for r in s.swath_separation.get("pairs", [])
            if r["surface"] == surface and r["cells_before"]
        ]
        if rows:
            worst = max(rows, key=lambda r: r["rms_before_m"])
            after = max((r["rms_after_m"] for r in rows if r["cells_after"]), default=float("nan"))
            print(
                f"  swath separation on smooth {surface}: largest RMS {worst['rms_before_m'] * 1000:.1f} mm before "
                f"({worst['group']} {worst['pair']}), {after * 1000:.1f} mm after"
            )
    _print_sensors(s.sensors)
    if result.applied is None:
        print(
            "  no corrected files: the run is untrustworthy (see the verdict; --force writes them all the same)"
        )
    else:
        print(
            f"  corrected {result.applied.points:,} points in {len(result.applied.files)} files, the trajectory "
            "and the calibration"
        )
    if result.seconds:
        from .pipeline import describe_seconds

        print(f"  time: {describe_seconds(result.seconds, result.tie_planes.points)}")
    print(f"report: {result.folder / 'report' / 'report.html'}")


def _exit(verdict: Verdict, strict: bool) -> int:
    return EXIT_RED if strict and verdict.status == "red" else EXIT_OK


def _cmd_run(args: argparse.Namespace) -> int:
    from .pipeline import run
    from .project.mission import load_mission

    mission = load_mission(args.project)
    if mission.trajectory is None:
        from .pipeline import run_without_trajectory

        with _executor(mission, args) as ex:
            strips = run_without_trajectory(mission, args.out, executor=ex)
        _print_strips(strips)
        return _exit(strips.verdict, args.strict)
    with _executor(mission, args) as ex:
        result = run(mission, args.out, executor=ex, force=args.force)
    _print_run(result)
    return _exit(result.summary.verdict, args.strict)


def _print_strips(result: StripsResult) -> None:
    s = result.summary
    _print_verdict(result.verdict)
    rows = s["swath_separation"].get("pairs", [])
    for surface in ("ground", "facade"):
        mine = [r for r in rows if r["surface"] == surface]
        if mine:
            worst = max(mine, key=lambda r: r["rms_before_m"])
            print(
                f"  swath separation on smooth {surface}: {len(mine)} pairs, largest RMS {worst['rms_before_m'] * 1000:.1f} mm "
                f"({worst['group']} {worst['pair']}, {worst['cells_before']} cells)"
            )
    c = s["accuracy"]["delivered"]
    print(
        f"  check points as delivered: {int(c['points'])} located in {int(c['looks'])} looks"
        + (
            f", RMSE_H {c['rmse_h'] * 100:.1f} cm, RMSE_V {c['rmse_v'] * 100:.1f} cm"
            if c["points"]
            else ""
        )
    )
    print(f"report: {result.folder / 'report' / 'report.html'}")


def _cmd_demo(args: argparse.Namespace) -> int:
    from .pipeline import run
    from .project.mission import load_mission
    from .simulate.mission import simulate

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
    from .simulate.evaluate import point_errors

    corrected = None if result.applied is None else result.folder / "corrected" / "lidar"
    print(point_errors(mission, corrected).text())
    return _exit(result.summary.verdict, args.strict)


def _cmd_report(args: argparse.Namespace) -> int:
    from .report.rejudge import judge_again

    changes = {
        k: getattr(args, k)
        for k in ("horizontal_rmse", "vertical_rmse", "relative_rmse", "min_check_points")
        if getattr(args, k) is not None
    }
    verdict = judge_again(args.folder, changes)
    _print_verdict(verdict)
    print(f"report: {args.folder / 'report' / 'report.html'}")
    return _exit(verdict, args.strict)


def _add_verdict(p: argparse.ArgumentParser, force: bool = True) -> None:
    v = p.add_argument_group("verdict")
    v.add_argument("--strict", action="store_true", help=f"exit with {EXIT_RED} on a red verdict")
    if force:
        v.add_argument(
            "--force",
            action="store_true",
            help="write the corrected files even when the verdict finds the run untrustworthy",
        )


def _cmd_init(args: argparse.Namespace) -> int:
    from .project.init import write_project_template

    path = write_project_template(args.folder, args.force)
    print(f"wrote {path}; check the FILL IN lines, then: mmsqa run {path}")
    return 0


def _cmd_versions(args: argparse.Namespace) -> int:
    found = versions()
    width = max(map(len, found)) + 1
    for k, v in found.items():
        print(f"{k:{width}} {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mmsqa",
        description="Post-mission quality assurance and self-calibration for mobile lidar mapping.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"mmsqa {__version__}")
    p.add_argument(
        "--log-level",
        default="warning",
        choices=["debug", "info", "warning", "error"],
        help="how much to log on stderr (default: warning)",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser(
        "simulate",
        help="simulate a mission with known truth",
        description="Write a simulated mission (LAZ, SBET, SMRMSG, control, "
        "calibration, project.toml) and its truth into a new folder.",
    )
    s.add_argument("out", type=Path, help="new folder for the mission")
    s.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    s.add_argument(
        "--preset",
        default="small",
        choices=list(PRESETS),
        help="small: 1.5 million points, for tests; city: 55 million; day: the city driven 8 "
        "times, 110 million; dense: the city at twice the line rate, 110 million; spinning: a car "
        "with a 16-beam spinning sensor on a fresh installation (1.5 deg, 10 cm); uav: the same "
        "sensor on a UAV 25 m up; heading: the small mission with a 5 deg heading error in the "
        "calibration (default small)",
    )
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument(
        "--replace",
        action="store_true",
        help="replace a mission simulated before in OUT (nothing else is ever replaced)",
    )
    s.set_defaults(func=_cmd_simulate)

    i = sub.add_parser(
        "info",
        help="summarise a mission's inputs",
        description="Files, point counts, time spans per pass and sensor, CRS, "
        "trajectory span and sampling, RMS statistics, control counts.",
    )
    i.add_argument("mission", type=Path, help="project file, or folder with project.toml")
    i.add_argument("--json", action="store_true", help="print JSON instead of a table")
    i.set_defaults(func=_cmd_info)

    g = sub.add_parser(
        "segment",
        help="segment the trajectory by position accuracy",
        description="Find the laser-on intervals, split them where the total position "
        "RMS jumps, and write the segments (an editable CSV), their table and a figure.",
    )
    g.add_argument("mission", type=Path, help="project file, or folder with project.toml")
    g.add_argument(
        "--segments", type=Path, help="an edited segments CSV to use instead of the automatic split"
    )
    g.add_argument(
        "--out", type=Path, help="output folder (default: the project's output folder/segments)"
    )
    g.set_defaults(func=_cmd_segment)

    q = sub.add_parser(
        "planes",
        help="extract, match and select tie planes; locate control",
        description="Extract planar patches per sensor and pass, match them across "
        "passes and sensors into tie planes, select them, and find the control in the "
        "lidar data.",
    )
    q.add_argument("mission", type=Path, help="project file, or folder with project.toml")
    q.add_argument(
        "--segments", type=Path, help="segments CSV (default: the automatic segmentation)"
    )
    q.add_argument(
        "--out", type=Path, help="output folder (default: the project's output folder/planes)"
    )
    _add_execution(q)
    q.set_defaults(func=_cmd_planes)

    a = sub.add_parser(
        "adjust",
        help="the self-calibration block adjustment",
        description="Estimate boresight, lever-arm and scanner corrections per sensor and "
        "trajectory corrections per segment from the tie planes and the control; report "
        "precision, residuals, removed observations and what the data cannot determine.",
    )
    a.add_argument("mission", type=Path, help="project file, or folder with project.toml")
    a.add_argument(
        "--planes",
        type=Path,
        help="a planes output folder (with tie-samples.npz) to use instead of running the planes stage",
    )
    a.add_argument(
        "--segments", type=Path, help="segments CSV (default: the automatic segmentation)"
    )
    a.add_argument(
        "--out", type=Path, help="output folder (default: the project's output folder/adjust)"
    )
    _add_execution(a)
    a.set_defaults(func=_cmd_adjust)

    p_ = sub.add_parser(
        "apply",
        help="apply saved corrections to the point clouds and the trajectory",
        description="Re-georeference every point of the mission's files (or of --file) with "
        "the corrections of an adjustment and write corrected LAZ files and SBET.",
    )
    p_.add_argument("mission", type=Path, help="project file, or folder with project.toml")
    p_.add_argument(
        "--corrections", type=Path, required=True, help="corrections.npz written by `mmsqa adjust`"
    )
    p_.add_argument(
        "--file",
        dest="files",
        action="append",
        metavar="SENSOR=PATH",
        help="a file of the same mission to correct instead of the project's files (repeatable)",
    )
    p_.add_argument(
        "--out", type=Path, help="output folder (default: the project's output folder/corrected)"
    )
    _add_execution(p_)
    p_.set_defaults(func=_cmd_apply)

    r = sub.add_parser(
        "run",
        help="the whole procedure: segment, tie planes, adjust, apply, report",
        description="Read the mission, segment the trajectory, extract and match tie planes, "
        "locate the control, adjust, write corrected LAZ and SBET, and the QA report.",
    )
    r.add_argument("project", type=Path, help="project file, or folder with project.toml")
    r.add_argument("--out", type=Path, help="output folder (default: the project's output folder)")
    _add_execution(r)
    _add_verdict(r)
    r.set_defaults(func=_cmd_run)

    j = sub.add_parser(
        "report",
        help="judge a finished run again with other tolerances",
        description="Judge the run in FOLDER (its output folder) again: its recorded [qa] tolerances, "
        "the options below overriding them; the verdict in its summary.json and report.html is "
        "replaced.",
    )
    j.add_argument("folder", type=Path, help="the output folder of a finished `mmsqa run`")
    j.add_argument(
        "--horizontal-rmse", type=float, metavar="M", help="horizontal accuracy class, RMSE_H [m]"
    )
    j.add_argument(
        "--vertical-rmse", type=float, metavar="M", help="vertical accuracy class, RMSE_V [m]"
    )
    j.add_argument(
        "--relative-rmse",
        type=float,
        metavar="M",
        help="largest RMS between passes on tie planes [m]",
    )
    j.add_argument(
        "--min-check-points", type=int, metavar="N", help="fewest check points (default 30)"
    )
    _add_verdict(j, force=False)
    j.set_defaults(func=_cmd_report)

    d = sub.add_parser(
        "demo",
        help="simulate a mission and run the whole procedure on it",
        description="Simulate a mission with known truth into FOLDER (a mission simulated "
        "there before is replaced), then run it: the report is in FOLDER/qa/report.",
    )
    d.add_argument(
        "folder", type=Path, nargs="?", default=Path("mmsqa-demo"), help="default: mmsqa-demo"
    )
    d.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    d.add_argument("--preset", default="small", choices=list(PRESETS), help="default small")
    d.add_argument("--quiet", action="store_true", help="no progress bar while simulating")
    _add_execution(d)
    _add_verdict(d)
    d.set_defaults(func=_cmd_demo)

    n = sub.add_parser(
        "init",
        help="write a commented project file for a folder of survey data",
        description="Find the LAS/LAZ files, SBET, SMRMSG, calibration and control in FOLDER "
        "and write FOLDER/project.toml with every setting documented.",
    )
    n.add_argument("folder", type=Path)
    n.add_argument("--force", action="store_true", help="replace an existing project.toml")
    n.set_defaults(func=_cmd_init)

    v = sub.add_parser("versions", help="print the versions of mmsqa and its libraries")
    v.set_defaults(func=_cmd_versions)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return EXIT_ERROR
    from .runtime.parallel import install_stop_handlers

    install_stop_handlers()  # Ctrl-C and SIGTERM unwind: temporary outputs are removed
    try:
        return args.func(args)
    except MmsqaError as exc:
        print(f"mmsqa: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:  # a folder that cannot be written, a missing disk: said, not traced
        if args.log_level == "debug":
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"mmsqa: error: {where}{exc.strerror or exc}. Check the path, its permissions and the free "
            "disk space, and run again (--log-level debug shows where it happened)",
            file=sys.stderr,
        )
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("mmsqa: interrupted; no partial output was left behind", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
