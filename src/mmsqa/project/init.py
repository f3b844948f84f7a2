"""``mmsqa init``: a commented project file for a folder of survey data.

It looks for what a survey delivers — LAS/LAZ files, an SBET (``*.sbet``, ``*.out``) and its
accuracy file (``smrmsg*``, ``*.smrmsg``), a calibration TOML and a control CSV — fills in what it
finds, and lists every setting of every stage with its meaning, unit and default, commented out,
so that the file documents itself. Names are matched without regard to case (``GCP.csv``,
``Trajectory.SBET``). LAS/LAZ files are grouped into sensors by the sensor names of the
calibration file, as words of their file names (``Run1_Left.laz`` belongs to ``Left``); without
a calibration, by the words that tell scanners apart in file names (``left``/``right``,
``S1``/``S2``, ``scanner1``). A file that fits no sensor, or several, is not guessed: the file
says so (with the scanner channels it holds, when more than one: a file of several scanners),
and it is left out until the user places it.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import re
from pathlib import Path

from ..adjustment.settings import AdjustConfig, CoarseConfig
from ..errors import InputError, OutputError
from ..io.atomic import atomic_write_text
from ..io.las import LasSource
from ..io.serialize import toml_value
from ..planes.settings import PlanesConfig
from ..qa.settings import QaConfig
from ..segmentation.settings import SegmentConfig
from .settings import ExecutionSection, TimeSection

__all__ = ["write_project_template"]


def _rel(p: Path, root: Path) -> str:
    return p.relative_to(root).as_posix()


def _find(root: Path, patterns: tuple[str, ...]) -> list[Path]:
    """Files under ``root`` whose names match a pattern, without regard to case."""
    pats = [p.lower() for p in patterns]
    return sorted(
        p
        for p in root.rglob("*")
        if p.is_file()
        and ".part" not in p.name
        and any(fnmatch.fnmatchcase(p.name.lower(), pat) for pat in pats)
    )


#: words that tell scanners apart in file names when no calibration names them
SCANNER_WORD = re.compile(r"^(left|right|front|rear|back|s\d+|scanner\d+|sensor\d+|laser\d+)$")


def _words(p: Path) -> list[str]:
    return [w for w in re.split(r"[^a-z0-9]+", p.stem.lower()) if w]


def _group(clouds: list[Path], names: list[str]) -> tuple[dict[str, list[Path]], list[Path]]:
    """The point clouds by sensor (the calibration's ``names``, or the scanner words of the file
    names), and the files that fit no sensor or several."""
    if not names:
        words = {p: [w for w in _words(p) if SCANNER_WORD.match(w)] for p in clouds}
        found = sorted({w[0] for w in words.values() if len(w) == 1})
        if len(found) < 2:
            return ({"S1": clouds} if clouds else {}), []
        names = found
    sensors: dict[str, list[Path]] = {}
    unsure = []
    for p in clouds:
        hits = [n for n in names if n.lower() in _words(p)]
        if len(hits) == 1:
            sensors.setdefault(hits[0], []).append(p)
        else:
            unsure.append(p)
    if len(names) == 1 and not sensors:  # one sensor: every file is its
        return {names[0]: clouds}, []
    return sensors, unsure


#: points read to see which scanner channels a file holds
CHANNEL_SAMPLE = 200_000


def _channels(path: Path) -> list[int]:
    """The LAS scanner channels among a file's first points (none for formats without them, or
    a file that cannot be read: the run will say why)."""
    import numpy as np

    try:
        with LasSource.open(path, only=("z",), threads=False) as src:
            if "scanner_channel" not in src.header.point_format.dimension_names:
                return []
            return sorted(int(c) for c in np.unique(src.read(CHANNEL_SAMPLE).scanner_channel))
    except InputError:
        return []


def _section(name: str, cls: type) -> str:
    lines = [f"# [{name}]  {cls.__doc__.splitlines()[0] if cls.__doc__ else ''}"]
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else None
        if default is None:
            continue
        lines.append(f"# {f.name} = {toml_value(default)}  # {f.metadata.get('doc', '')}")
    return "\n".join(lines) + "\n"


def write_project_template(folder: str | Path, force: bool = False) -> Path:
    """Write ``folder``/project.toml; refuse to overwrite one unless ``force``."""
    root = Path(folder)
    if not root.is_dir():
        raise OutputError(f"{root}: not a folder; give the folder that holds the survey data")
    target = root / "project.toml"
    if target.exists() and not force:
        raise OutputError(
            f"{target}: a project file is there already; edit it, or pass --force to replace it"
        )
    clouds = _find(root, ("*.laz", "*.las"))
    clouds = [p for p in clouds if "truth" not in p.parts]
    sbet = _find(root, ("*.sbet", "*.out", "sbet*"))
    sbet = [p for p in sbet if "smrmsg" not in p.name.lower() and "truth" not in p.parts]
    smrmsg = [p for p in _find(root, ("*smrmsg*",)) if "truth" not in p.parts]
    calib = [p for p in _find(root, ("*calib*.toml",)) if "truth" not in p.parts]
    control = [p for p in _find(root, ("*control*.csv", "*gcp*.csv")) if "truth" not in p.parts]
    names: list[str] = []
    if calib:
        import tomllib

        names = list(tomllib.loads(calib[0].read_text()).get("sensors", {}))
    grouped, unsure = _group(clouds, names)
    sensors = {name: [_rel(p, root) for p in files] for name, files in grouped.items()}

    def first(found: list[Path], what: str) -> str:
        if not found:
            return f'""  # FILL IN: no {what} found'
        extra = (
            f"  # also found: {', '.join(_rel(p, root) for p in found[1:4])}"
            if len(found) > 1
            else ""
        )
        return f'"{_rel(found[0], root)}"{extra}'

    text = [
        "# mmsqa project file, written by `mmsqa init`. Paths are relative to this file.",
        "# Run it with: mmsqa run " + str(target),
        "# Unknown keys are errors. The commented settings are the defaults; uncomment to change.",
        "",
        "[project]",
        f'name = "{root.resolve().name}"',
        'output = "mmsqa-out"',
        '# crs = "EPSG:25832"  # only when the LAS/LAZ files carry no CRS',
        "",
        "[trajectory]",
        f"file = {first(sbet, 'SBET')}",
        'format = "sbet"  # or "ascii", with a [trajectory.ascii] table of columns',
        f"accuracy = {first(smrmsg, 'SMRMSG accuracy file')}",
        "",
        "[calibration]",
        f"file = {first(calib, 'calibration TOML')}  # [sensors.NAME] lever_arm_m, boresight_deg",
        "",
        "[control]",
        f"file = {first(control, 'control CSV')}  # id,x,y,z,kind,role[,sigma_h,sigma_v]",
        "",
    ]
    if unsure:
        text += [
            "# UNSURE: these point clouds fit no sensor or several; add each to its sensor's files:"
        ]
        for p in unsure:
            channels = _channels(p)
            text.append(
                f"#   {_rel(p, root)}"
                + (
                    f"  (holds scanner channels {', '.join(map(str, channels))}: name it in the files of each of"
                    " its sensors, with that sensor's channel = N)"
                    if len(channels) > 1
                    else ""
                )
            )
        text.append("")
    if not sensors:
        text += ["[[sensors]]", 'name = "S1"', "files = []  # FILL IN: no LAS/LAZ files found", ""]
    for name, files in sensors.items():
        text += [
            "[[sensors]]",
            f'name = "{name}"',
            "files = [" + ", ".join(f'"{f}"' for f in files) + "]",
            "",
        ]
    for name, cls in (
        ("time", TimeSection),
        ("segment", SegmentConfig),
        ("planes", PlanesConfig),
        ("adjust", AdjustConfig),
        ("coarse", CoarseConfig),
        ("qa", QaConfig),
        ("execution", ExecutionSection),
    ):
        text.append(_section(name, cls))
    atomic_write_text(target, "\n".join(text))
    return target
