"""Configuration: one frozen dataclass per section, strict TOML loading.

Unknown keys are errors at every level, and so are values of the wrong type; the message names the
file, the key and what is allowed. Every field documents its meaning and unit in ``metadata["doc"]``,
which ``mmsqa`` uses to write commented project files and to record the effective config next to
every result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..adjustment.settings import AdjustConfig, CoarseConfig
from ..planes.settings import PlanesConfig
from ..qa.settings import QaConfig, SeparationConfig
from ..segmentation.settings import SegmentConfig
from .fields import documented

__all__ = [
    "SensorInput",
    "AsciiTrajectoryFormat",
    "TrajectoryInput",
    "ProjectSection",
    "TimeSection",
    "ProjectConfig",
]


@dataclass(frozen=True)
class SensorInput:
    """One scanner and its point-cloud files (one file per pass is usual; a file may hold
    several passes, told apart by time, and several scanners, told apart by ``channel``)."""

    name: str = documented("sensor name, as in the calibration file")
    files: tuple[str, ...] = documented(
        "LAS/LAZ files or glob patterns, relative to the project file"
    )
    channel: int | None = documented(
        "where one file holds several scanners: this one's LAS scanner_channel (0-3; point"
        " formats 6-10); unset: every point of its files is this scanner's",
        default=None,
    )


AsciiColumn = Literal[
    "time",
    "lat",
    "lon",
    "height",
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "heading",
    "rms_north",
    "rms_east",
    "rms_down",
    "skip",
]


@dataclass(frozen=True)
class AsciiTrajectoryFormat:
    """Column layout of an ASCII trajectory."""

    columns: tuple[AsciiColumn, ...] = documented(
        "column names in file order: time, lat, lon, height (geodetic) or x, y, z (projected, in "
        "`crs`), roll, pitch, heading, optional rms_north/rms_east/rms_down [m], skip",
        default=("time", "lat", "lon", "height", "roll", "pitch", "heading"),
    )
    delimiter: str = documented("column separator; empty means any white space", default="")
    skip_rows: int = documented("header lines to skip", default=0)
    angles: Literal["deg", "rad"] = documented("unit of lat/lon and attitude angles", default="deg")
    crs: str = documented("CRS of x/y/z columns; empty: the project CRS", default="")
    time: Literal["week-seconds", "adjusted-standard", "standard"] = documented(
        "time base: GPS seconds of week, adjusted standard GPS time (GPS - 1e9) or GPS seconds",
        default="week-seconds",
    )


@dataclass(frozen=True)
class TrajectoryInput:
    """The post-processed trajectory and its accuracy."""

    file: str = documented("trajectory file, relative to the project file")
    format: Literal["sbet", "ascii"] = documented("sbet (Applanix) or ascii", default="sbet")
    accuracy: str = documented(
        "SMRMSG accuracy file; empty if none (or RMS in ASCII columns)", default=""
    )
    datum: str = documented(
        "geographic CRS of the trajectory's lat/lon/height; empty: the datum of the project CRS",
        default="",
    )
    ascii: AsciiTrajectoryFormat = documented(
        "column layout when format = ascii", default_factory=AsciiTrajectoryFormat
    )


@dataclass(frozen=True)
class ProjectSection:
    """Names and the CRS."""

    name: str = documented("project name, used in reports", default="mission")
    crs: str = documented(
        "CRS of point clouds and control when the LAS files carry none (EPSG:<code> or WKT)",
        default="",
    )
    vertical_unit: float = documented(
        "metres per stored height unit; 0: from the CRS (its horizontal unit for a 2-D CRS)",
        default=0.0,
    )
    output: str = documented("output folder, relative to the project file", default="mmsqa-out")


@dataclass(frozen=True)
class TimeSection:
    """Time bases."""

    gps_week: int = documented(
        "GPS week in which the trajectory starts; 0: found from the point times", default=0
    )


@dataclass(frozen=True)
class ExecutionSection:
    """Where and how wide the per-file stages run."""

    workers: int = documented("local worker processes; 0: one per core", default=0)
    scheduler: str = documented(
        "address of a Dask scheduler (tcp://host:8786) to run on its cluster; empty: this machine",
        default="",
    )
    memory: str = documented(
        "memory budget of a local run (4GB, 512MB); empty: as many workers as cores", default=""
    )
    decoded_copy: bool = documented(
        "a run keeps the LAZ files' points decoded once on the output folder's disk (about 7"
        " times the LAZ: 30 bytes a point of format 6; removed when the run ends), and its later"
        " reads of a file (a corrected round, applying the corrections) decode nothing; false,"
        " on a cluster, on a file system held in memory (tmpfs), or where that disk cannot hold"
        " them beside the corrected files: every read decodes",
        default=True,
    )


@dataclass(frozen=True)
class FileRef:
    """A file reference."""

    file: str = documented("path, relative to the project file", default="")


ControlColumn = Literal[
    "id",
    "x",
    "y",
    "z",
    "northing",
    "easting",
    "height",
    "description",
    "kind",
    "role",
    "sigma_h",
    "sigma_v",
    "shape",
    "size",
    "skip",
]


@dataclass(frozen=True)
class ControlInput:
    """The surveyed control and check points."""

    file: str = documented("control CSV, relative to the project file", default="")
    crs: str = documented(
        "CRS of the control's coordinates (EPSG:<code> or WKT; a compound CRS for orthometric"
        " heights, its geoid grid installed for PROJ); empty: the project's CRS",
        default="",
    )
    geoid: str = documented(
        "a geoid grid (GeoTIFF or GTX, as PROJ reads it; relative to the project file) that the"
        " control's heights are above: they are orthometric and the point clouds' ellipsoidal,"
        " and ellipsoidal = orthometric + the grid's geoid height at the point",
        default="",
    )
    columns: tuple[ControlColumn, ...] = documented(
        "column names in file order, for a file whose header line is missing or names them"
        " otherwise (northing/easting/height are y/x/z); empty: from the header line; without"
        " one, id, x, y, z, kind, role, ... where the 5th and 6th columns hold kind and role words"
        " on every line, else PNEZD (point, northing, easting, height, description)",
        default=(),
    )
    target_words: str = documented(
        "where no kind column is given: a description matching this (regular expression,"
        " any case) is a target, any other a point on a plane",
        default=r"target|tgt|disc|square|checker|chequer",
    )
    check_words: str = documented(
        "where no role column is given: a description matching this (regular expression, any"
        " case) is a check point, any other a control point",
        default=r"\bchecks?\b|\bchk\b|\bcp\b",
    )


@dataclass(frozen=True)
class ProjectConfig:
    """A project file: the inputs of one mission and the settings that differ from the defaults."""

    project: ProjectSection = documented("names, CRS, output", default_factory=ProjectSection)
    sensors: tuple[SensorInput, ...] = documented("the scanners and their files", default=())
    trajectory: TrajectoryInput | None = documented("trajectory and accuracy files", default=None)
    calibration: FileRef = documented("mounting calibration file (TOML)", default_factory=FileRef)
    control: ControlInput = documented(
        "control CSV (id, x, y, z, kind, role; or PNEZD) and its CRS", default_factory=ControlInput
    )
    time: TimeSection = documented("time bases", default_factory=TimeSection)
    segment: SegmentConfig = documented("trajectory segmentation", default_factory=SegmentConfig)
    planes: PlanesConfig = documented(
        "tie planes and control in the lidar data", default_factory=PlanesConfig
    )
    adjust: AdjustConfig = documented("the block adjustment", default_factory=AdjustConfig)
    coarse: CoarseConfig = documented(
        "coarse to fine, for large misalignment", default_factory=CoarseConfig
    )
    execution: ExecutionSection = documented(
        "local workers, memory budget or a Dask cluster", default_factory=ExecutionSection
    )
    separation: SeparationConfig = documented(
        "swath separation images and statistics", default_factory=SeparationConfig
    )
    qa: QaConfig = documented("the tolerances the verdict judges against", default_factory=QaConfig)


# --- strict loading ---------------------------------------------------------------------------
