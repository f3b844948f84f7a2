"""The command line's arguments: one subcommand per stage and the whole run, with their options."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from .. import __version__
from ..simulate.presets import PRESETS
from .commands import (
    EXIT_RED,
    _cmd_adjust,
    _cmd_apply,
    _cmd_demo,
    _cmd_info,
    _cmd_init,
    _cmd_planes,
    _cmd_report,
    _cmd_run,
    _cmd_segment,
    _cmd_simulate,
    _cmd_versions,
)

if TYPE_CHECKING:
    pass

__all__ = ["EPILOG", "build_parser"]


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


def _add_verdict(p: argparse.ArgumentParser, force: bool = True) -> None:
    v = p.add_argument_group("verdict")
    v.add_argument("--strict", action="store_true", help=f"exit with {EXIT_RED} on a red verdict")
    if force:
        v.add_argument(
            "--force",
            action="store_true",
            help="write the corrected files even when the verdict finds the run untrustworthy",
        )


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
