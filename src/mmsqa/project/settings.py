"""Configuration: one frozen dataclass per section, strict TOML loading.

Unknown keys are errors at every level, and so are values of the wrong type; the message names the
file, the key and what is allowed. Every field documents its meaning and unit in ``metadata["doc"]``,
which ``mmsqa`` uses to write commented project files and to record the effective config next to
every result.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError

__all__ = [
    "SensorInput",
    "AsciiTrajectoryFormat",
    "TrajectoryInput",
    "ProjectSection",
    "TimeSection",
    "SegmentConfig",
    "PlanesConfig",
    "AdjustConfig",
    "CoarseConfig",
    "QaConfig",
    "ProjectConfig",
    "load_project",
    "from_mapping",
    "to_mapping",
]


def _doc(text: str, **kw: Any) -> Any:
    return field(metadata={"doc": text}, **kw)


@dataclass(frozen=True)
class SensorInput:
    """One scanner and its point-cloud files (one file per pass is usual; a file may hold
    several passes, told apart by time, and several scanners, told apart by ``channel``)."""

    name: str = _doc("sensor name, as in the calibration file")
    files: tuple[str, ...] = _doc("LAS/LAZ files or glob patterns, relative to the project file")
    channel: int | None = _doc(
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

    columns: tuple[AsciiColumn, ...] = _doc(
        "column names in file order: time, lat, lon, height (geodetic) or x, y, z (projected, in "
        "`crs`), roll, pitch, heading, optional rms_north/rms_east/rms_down [m], skip",
        default=("time", "lat", "lon", "height", "roll", "pitch", "heading"),
    )
    delimiter: str = _doc("column separator; empty means any white space", default="")
    skip_rows: int = _doc("header lines to skip", default=0)
    angles: Literal["deg", "rad"] = _doc("unit of lat/lon and attitude angles", default="deg")
    crs: str = _doc("CRS of x/y/z columns; empty: the project CRS", default="")
    time: Literal["week-seconds", "adjusted-standard", "standard"] = _doc(
        "time base: GPS seconds of week, adjusted standard GPS time (GPS - 1e9) or GPS seconds",
        default="week-seconds",
    )


@dataclass(frozen=True)
class TrajectoryInput:
    """The post-processed trajectory and its accuracy."""

    file: str = _doc("trajectory file, relative to the project file")
    format: Literal["sbet", "ascii"] = _doc("sbet (Applanix) or ascii", default="sbet")
    accuracy: str = _doc(
        "SMRMSG accuracy file; empty if none (or RMS in ASCII columns)", default=""
    )
    datum: str = _doc(
        "geographic CRS of the trajectory's lat/lon/height; empty: the datum of the project CRS",
        default="",
    )
    ascii: AsciiTrajectoryFormat = _doc(
        "column layout when format = ascii", default_factory=AsciiTrajectoryFormat
    )


@dataclass(frozen=True)
class ProjectSection:
    """Names and the CRS."""

    name: str = _doc("project name, used in reports", default="mission")
    crs: str = _doc(
        "CRS of point clouds and control when the LAS files carry none (EPSG:<code> or WKT)",
        default="",
    )
    vertical_unit: float = _doc(
        "metres per stored height unit; 0: from the CRS (its horizontal unit for a 2-D CRS)",
        default=0.0,
    )
    output: str = _doc("output folder, relative to the project file", default="mmsqa-out")


@dataclass(frozen=True)
class TimeSection:
    """Time bases."""

    gps_week: int = _doc(
        "GPS week in which the trajectory starts; 0: found from the point times", default=0
    )


@dataclass(frozen=True)
class SegmentConfig:
    """Trajectory segmentation by position accuracy (section 3.2 of the paper)."""

    laser_gap: float = _doc(
        "a gap in the point times longer than this ends a laser-on interval [s]", default=2.0
    )
    rms_jump: float = _doc(
        "split where the total position RMS changes by more than this from the segment's start [m]",
        default=0.005,
    )
    rms_jump_relative: float = _doc(
        "... and by more than this fraction of the segment's starting RMS [-]", default=0.25
    )
    min_duration: float = _doc(
        "pieces between RMS jumps shorter than this are merged into a neighbour [s]", default=3.0
    )
    shortest: float = _doc(
        "no segment, found or in an edited segments file, may be shorter than this [s]",
        default=0.75,
    )
    max_duration: float = _doc(
        "longest segment; longer ones are split evenly. About twice adjust.prior_correlation: a"
        " longer quadratic piece cannot follow the slow wander of a post-processed trajectory,"
        " and the lever arms common to all sensors take what it leaves (docs/precision.md) [s]",
        default=20.0,
    )
    poor_rms: float = _doc(
        "a segment whose mean total position RMS exceeds this is poor GNSS ... [m]", default=0.05
    )
    poor_ratio: float = _doc(
        "... as is one whose mean RMS exceeds this many times the mission's good level (the"
        " median total position RMS over the laser-on time): a few seconds of multipath that"
        " double the RMS move the trajectory in a way a long quadratic piece cannot follow, and"
        " the calibration would take the rest [-]",
        default=1.5,
    )
    poor_max_duration: float = _doc(
        "... and is split evenly into segments no longer than this; segments next to a jump are"
        " cut this far from it. The quadratic pieces can then follow an error that changes"
        " quickly (these short segments may be shorter than min_duration) [s]",
        default=1.5,
    )
    control_radius: float = _doc(
        "control counts as available while the vehicle is within this distance of it [m]",
        default=30.0,
    )
    min_ties: int = _doc("segments with no control and fewer tie planes are flagged", default=10)


@dataclass(frozen=True)
class PlanesConfig:
    """Tie planes and control in the lidar data (section 3.1 of the paper)."""

    tile_size: float = _doc("planes are extracted tile by tile, tiles this wide [m]", default=40.0)
    tile_idle: float = _doc(
        "a tile is processed once no point fell in it for this long [s]", default=8.0
    )
    tile_points: int = _doc(
        "a tile that a chunk of points (1 M) brings to this many points is processed at once, as "
        "if the vehicle had left it: bounds a worker's memory at any point density (64 bytes "
        "a point)",
        default=1_000_000,
    )
    from_data: bool = _doc(
        "raise the thickness, distance and angle thresholds below (and [adjust] point_sigma) to"
        " what each sensor's noise, measured from its data, needs: each is then the larger of"
        " its value here and a multiple of the noise (mmsqa.planes.noise); false: the values"
        " here as they are",
        default=True,
    )
    noise: float = _doc(
        "the sensors' noise about a planar surface, if known: what the thresholds follow from"
        " [m]; 0: measured per sensor from cells sampled across every file",
        default=0.0,
    )
    cell_size: float = _doc("cells in which local planarity is tested [m]", default=0.8)
    min_cell_points: int = _doc("fewest points in a cell that is tested", default=6)
    cell_thickness: float = _doc(
        "a planar cell's points lie within this RMS of its plane [m]", default=0.012
    )
    max_angle: float = _doc(
        "a cell joins a region if its normal is within this angle [deg]", default=2.0
    )
    region_distance: float = _doc(
        "... and its centroid within this distance of the region's plane [m]", default=0.02
    )
    min_cells: int = _doc("fewest cells in a patch", default=4)
    min_points: int = _doc("fewest points in a patch", default=40)
    max_thickness: float = _doc("largest RMS of a patch's points from its plane [m]", default=0.015)
    samples_per_patch: int = _doc(
        "points per patch kept for the adjustment, spread over time", default=48
    )
    match_angle: float = _doc(
        "patches of one surface in two passes differ in normal by less than this [deg]", default=2.0
    )
    match_distance: float = _doc(
        "... and in offset by less than this (the trajectory error before adjustment) [m]",
        default=0.4,
    )
    match_consistency: float = _doc(
        "the patches of one tie plane lie within this angle of their common normal; the ones that"
        " lean further are dropped from it [deg]",
        default=0.5,
    )
    match_overlap: float = _doc(
        "... and overlap in their plane by at least this many m^2", default=1.0
    )
    match_overlap_fraction: float = _doc(
        "... and by at least this share of the smaller patch: parallel surfaces side by side (a"
        " wall and its recess) overlap little [-]",
        default=0.3,
    )
    min_area: float = _doc("smallest tie plane, per patch [m^2]", default=2.0)
    max_tie_planes: int = _doc("cap on the number of tie planes selected", default=5000)
    per_segment_class: int = _doc(
        "tie planes wanted per segment and orientation class before the rest is filled by quality",
        default=4,
    )
    control_radius: float = _doc(
        "lidar points within this distance of a control point form its plane [m]", default=1.0
    )
    target_radius: float = _doc(
        "lidar points within this distance of a target are searched for it [m]", default=0.6
    )
    target_shape: Literal["disc", "square"] = _doc(
        "shape of the targets where the control file names none: disc or square", default="disc"
    )
    target_size: float = _doc(
        "size of the targets where the control file names none: a disc's diameter, a square's"
        " side [m]",
        default=0.6,
    )
    control_min_points: int = _doc(
        "fewest lidar points around a control point for it to count as seen", default=15
    )
    control_inlier: float = _doc(
        "the lidar plane around a control point is the one with most points this close to it,"
        " and a look whose plane is thicker is not seen [m]",
        default=0.015,
    )


@dataclass(frozen=True)
class AdjustConfig:
    """The self-calibration block adjustment (sections 2-3 of the paper). Every group of unknowns
    can be estimated or held fixed, and has an a-priori sigma that keeps it near zero where the
    data say little."""

    boresight: bool = _doc("estimate the boresight angle corrections per sensor", default=True)
    boresight_sigma: float = _doc("a-priori sigma of a boresight correction [deg]", default=0.5)
    lever_arm: bool = _doc("estimate the lever-arm corrections per sensor", default=True)
    lever_arm_sigma: float = _doc("a-priori sigma of a lever-arm correction [m]", default=0.10)
    lever_arm_vertical: Literal["relative", "each"] = _doc(
        "relative: the vertical lever-arm corrections of the sensors are estimated relative to each"
        " other (their mean held at zero), since a level vehicle cannot tell a vertical lever arm"
        " common to all sensors from the trajectory height; each: every one estimated, the split"
        " resting on the priors",
        default="relative",
    )
    range_offset: bool = _doc("estimate a range offset per sensor", default=False)
    range_offset_sigma: float = _doc("a-priori sigma of the range offset [m]", default=0.05)
    scan_scale: bool = _doc("estimate a scan-angle scale per sensor", default=False)
    scan_scale_sigma: float = _doc("a-priori sigma of the scan-angle scale [-]", default=0.001)
    latency: bool = _doc(
        "estimate a time latency per sensor: the time its points are stamped with, against the"
        " INS's; separates from an along-track position error only where the vehicle turns and"
        " changes speed, and from the trajectory corrections only over passes in both directions",
        default=False,
    )
    latency_sigma: float = _doc("a-priori sigma of the latency [s]", default=0.01)
    latency_check: float = _doc(
        "with latency off, a latency the tie planes would take (one step from the solution with"
        " it freed) is a warning when it is 4 standard deviations from zero and moves the points"
        " by more than this at the vehicle's median speed; 0: not checked [m]",
        default=0.005,
    )
    position: bool = _doc(
        "estimate trajectory position corrections (quadratic per segment, continuous in value and"
        " slope)",
        default=True,
    )
    position_sigma_min: float = _doc(
        "smallest a-priori sigma of a position correction, whatever the accuracy file says [m]",
        default=0.005,
    )
    position_sigma: float = _doc(
        "a-priori sigma of a position correction where there is no accuracy file [m]", default=0.05
    )
    prior_correlation: float = _doc(
        "the trajectory errors that the accuracy file describes are correlated over about this"
        " long [s]",
        default=10.0,
    )
    prior_bias: float = _doc(
        "a-priori sigma of a position bias common to the whole mission, on top of the accuracy"
        " file's RMS (a base station or datum error) [m]",
        default=0.03,
    )
    attitude: bool | Literal["auto"] = _doc(
        "estimate trajectory attitude corrections (same model as the position). auto: where the"
        " accuracy file's attitude RMS rises above attitude_auto_ratio times what the INS holds"
        " in good GNSS (its median over the laser-on time), with that RMS as prior, and held"
        " elsewhere (a survey-grade INS holds its attitude far better than the data could"
        " correct it, and the corrections trade with the boresight); true: everywhere; false:"
        " nowhere",
        default="auto",
    )
    attitude_auto_ratio: float = _doc(
        "auto: attitude corrections are estimated where the attitude RMS exceeds this many times"
        " its median over the laser-on time [-]",
        default=2.0,
    )
    attitude_sigma_min: float = _doc(
        "smallest a-priori sigma of an attitude correction [deg]", default=0.002
    )
    attitude_sigma: float = _doc(
        "a-priori sigma of an attitude correction where the accuracy file has none [deg]",
        default=0.02,
    )
    attitude_bias: float = _doc(
        "a-priori sigma of an attitude bias common to the whole mission [deg]", default=0.005
    )
    point_sigma: float = _doc(
        "a-priori sigma of a lidar point's distance from its plane (range noise and surface"
        " roughness) [m]",
        default=0.005,
    )
    variance_components: bool = _doc(
        "estimate from the residuals how noisy the tie points are and how much error the points"
        " of one patch share, and weight with them (mmsqa.adjustment.variance): the standard"
        " deviations then describe what the data determine; false: point_sigma alone, every"
        " point independent. Off by default until it is validated on every preset (issue 17:"
        " benchmarks/monte_carlo.py)",
        default=False,
    )
    patch_sigma: float = _doc(
        "a-priori sigma of the error the points of one patch share (the trajectory at that"
        " instant, the scanner's local bias): where the variance components start, or what is"
        " used when they are not estimated; 0: none [m]",
        default=0.0,
    )
    variance_iterations: int = _doc(
        "most re-solutions with re-estimated variance components", default=3
    )
    target_sigma: float = _doc(
        "sigma of a target centre located in the lidar data beyond the precision of its disc fit"
        " (which every look reports), per axis [m]",
        default=0.003,
    )
    max_iterations: int = _doc("most Gauss-Newton iterations per solve", default=15)
    tolerance: float = _doc(
        "converged when no parameter changes by more than this fraction of its a-priori sigma",
        default=1e-4,
    )
    outlier_threshold: float = _doc(
        "observations whose standardized residual exceeds this are removed [sigma]", default=4.0
    )
    max_rounds: int = _doc("most rounds of outlier removal and re-solving", default=8)
    thick_plane_ratio: float = _doc(
        "a tie plane whose residual RMS exceeds this many times the median one (two surfaces"
        " taken for one) is removed ... [-]",
        default=3.0,
    )
    thick_plane_floor: float = _doc(
        "... when it also exceeds this many point sigmas [-]", default=4.0
    )
    patch_floor: float = _doc(
        "a patch whose mean lies this many point sigmas off its tie plane (and beyond the"
        " outlier threshold) is a wrong match and removed [-]",
        default=5.0,
    )
    look_tolerance: float = _doc(
        "the looks at one control point that disagree with its other looks by more than this"
        " after the adjustment found another surface or another bright patch and are set aside;"
        " raised to 10 point sigmas for a noisy sensor [m]",
        default=0.05,
    )
    widen_priors: int = _doc(
        "a calibration correction held back by its prior (at more than [qa] prior_pull"
        " a-priori sigmas): its prior is widened to what the data ask and the adjustment run"
        " again, at most this many times; 0: never (the verdict reports the pull)",
        default=2,
    )


@dataclass(frozen=True)
class CoarseConfig:
    """Coarse to fine: when the passes disagree by more than the fine matching tolerates (a
    fresh installation's mounting known to a degree, passes a metre apart), a coarse round on the
    large surfaces first estimates the calibration and a trajectory bias; the planes are then
    extracted again on the corrected geometry, and the fine adjustment follows."""

    mode: Literal["auto", "always", "never"] = _doc(
        "auto: a coarse round when the large surfaces of the passes disagree beyond the fine"
        " matching's tolerances; always; never",
        default="auto",
    )
    cell_size: float = _doc("cell size of the coarse round's planes [m]", default=1.6)
    match_distance: float = _doc(
        "how far apart the passes may be before the coarse round [m]", default=2.0
    )
    match_angle: float = _doc(
        "how far the passes' surfaces may lean apart before the coarse round [deg]", default=8.0
    )
    min_area: float = _doc("smallest coarse tie plane, per patch [m^2]", default=4.0)
    agreement: float = _doc(
        "the passes agree when 90 % of the coarse tie planes' patches lie within this share of"
        " the fine match_distance and match_angle of their common plane [-]",
        default=0.5,
    )
    boresight_sigma: float = _doc(
        "a-priori sigma of a boresight correction in the coarse round [deg]", default=5.0
    )
    lever_arm_sigma: float = _doc(
        "a-priori sigma of a lever-arm correction in the coarse round [m]", default=0.3
    )
    max_rounds: int = _doc("most coarse rounds before the fine one", default=3)


@dataclass(frozen=True)
class QaConfig:
    """The tolerances a contract states, and what the verdict treats as untrustworthy. Accuracy
    classes after the ASPRS Positional Accuracy Standards, Edition 2 (2023): named by their RMSE,
    the checkpoints' own survey accuracy combined in quadrature with the RMSE found against them."""

    horizontal_rmse: float = _doc(
        "horizontal accuracy class the delivery must meet: largest RMSE_H (radial) [m]; 0: none"
        " stated (the verdict is then at best amber)",
        default=0.0,
    )
    vertical_rmse: float = _doc(
        "vertical accuracy class the delivery must meet: largest RMSE_V [m]; 0: none stated",
        default=0.0,
    )
    relative_rmse: float = _doc(
        "largest RMS disagreement between passes (and between sensors) on the tie planes and in"
        " the swath separation on smooth ground and facades after the adjustment, the relative"
        " accuracy [m]; 0: none stated",
        default=0.0,
    )
    min_check_points: int = _doc(
        "fewest independent check points for a product accuracy assessment (ASPRS Edition 2: 30);"
        " fewer make the verdict amber",
        default=30,
    )
    max_set_aside: float = _doc(
        "largest share of the check points set aside (no look located, or every look set aside:"
        " another surface, looks that disagree) before the verdict turns amber [-]",
        default=0.2,
    )
    prior_pull: float = _doc(
        "a calibration correction this many a-priori sigmas from zero is held by its prior against"
        " the data: untrustworthy (red) [-]",
        default=3.0,
    )
    scan_plane_tolerance: float = _doc(
        "the beams recovered from the delivered points with the given trajectory, times and"
        " calibration lie in the scanner's scan plane; a tilt or scatter out of it beyond this says"
        " the inputs do not belong together (another calibration, times that do not match, a file"
        " in the wrong sensor group): untrustworthy (red) [deg]",
        default=0.05,
    )
    max_sigma0: float = _doc(
        "a-posteriori sigma0 above this: the model does not fit the data (a wrong calibration"
        " file, two scanners in one sensor group): untrustworthy (red) [-]",
        default=3.0,
    )


@dataclass(frozen=True)
class ExecutionSection:
    """Where and how wide the per-file stages run."""

    workers: int = _doc("local worker processes; 0: one per core", default=0)
    scheduler: str = _doc(
        "address of a Dask scheduler (tcp://host:8786) to run on its cluster; empty: this machine",
        default="",
    )
    memory: str = _doc(
        "memory budget of a local run (4GB, 512MB); empty: as many workers as cores", default=""
    )
    decoded_copy: bool = _doc(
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

    file: str = _doc("path, relative to the project file", default="")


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

    file: str = _doc("control CSV, relative to the project file", default="")
    crs: str = _doc(
        "CRS of the control's coordinates (EPSG:<code> or WKT; a compound CRS for orthometric"
        " heights, its geoid grid installed for PROJ); empty: the project's CRS",
        default="",
    )
    geoid: str = _doc(
        "a geoid grid (GeoTIFF or GTX, as PROJ reads it; relative to the project file) that the"
        " control's heights are above: they are orthometric and the point clouds' ellipsoidal,"
        " and ellipsoidal = orthometric + the grid's geoid height at the point",
        default="",
    )
    columns: tuple[ControlColumn, ...] = _doc(
        "column names in file order, for a file whose header line is missing or names them"
        " otherwise (northing/easting/height are y/x/z); empty: from the header line; without"
        " one, id, x, y, z, kind, role, ... where the 5th and 6th columns hold kind and role words"
        " on every line, else PNEZD (point, northing, easting, height, description)",
        default=(),
    )
    target_words: str = _doc(
        "where no kind column is given: a description matching this (regular expression,"
        " any case) is a target, any other a point on a plane",
        default=r"target|tgt|disc|square|checker|chequer",
    )
    check_words: str = _doc(
        "where no role column is given: a description matching this (regular expression, any"
        " case) is a check point, any other a control point",
        default=r"\bchecks?\b|\bchk\b|\bcp\b",
    )


@dataclass(frozen=True)
class SeparationConfig:
    """Swath separation: how far the passes and sensors lie apart on smooth surfaces, cell by
    cell (:mod:`mmsqa.qa.separation`); images (GeoTIFF, PNG) and RMS per pass pair."""

    enabled: bool = _doc("measure the separations and write the images", default=True)
    passes: Literal["auto", "file", "point_source_id", "scanner_channel"] = _doc(
        "how passes are told apart: auto, the laser-on intervals with a trajectory and the"
        " point_source_id (the flight line's) without one; file, one pass per file (with a"
        " trajectory: its laser-on interval); or the LAS dimension that numbers them",
        default="auto",
    )
    cell: float = _doc("cells are cubes this large; the images' pixel [m]", default=0.5)
    min_points: int = _doc("a file's cell needs this many points to be judged smooth", default=10)
    max_rms: float = _doc(
        "a cell is smooth where its points lie within this RMS of their plane (the planarity"
        " mask: vegetation, edges and corners are left out) [m]",
        default=0.015,
    )
    max_angle: float = _doc(
        "two passes' planes in a cell are one surface where their normals agree within this [deg]",
        default=5.0,
    )
    ground_angle: float = _doc(
        "a normal within this of vertical is ground, within this of horizontal a facade [deg]",
        default=20.0,
    )
    bands: tuple[float, ...] = _doc(
        "the images' colour bands: upper bounds of the absolute separation, ascending; mobile"
        " survey grade by default, [0.08, 0.16] for the USGS Lidar Base Specification's [m]",
        default=(0.01, 0.02, 0.03),
    )


@dataclass(frozen=True)
class ProjectConfig:
    """A project file: the inputs of one mission and the settings that differ from the defaults."""

    project: ProjectSection = _doc("names, CRS, output", default_factory=ProjectSection)
    sensors: tuple[SensorInput, ...] = _doc("the scanners and their files", default=())
    trajectory: TrajectoryInput | None = _doc("trajectory and accuracy files", default=None)
    calibration: FileRef = _doc("mounting calibration file (TOML)", default_factory=FileRef)
    control: ControlInput = _doc(
        "control CSV (id, x, y, z, kind, role; or PNEZD) and its CRS", default_factory=ControlInput
    )
    time: TimeSection = _doc("time bases", default_factory=TimeSection)
    segment: SegmentConfig = _doc("trajectory segmentation", default_factory=SegmentConfig)
    planes: PlanesConfig = _doc(
        "tie planes and control in the lidar data", default_factory=PlanesConfig
    )
    adjust: AdjustConfig = _doc("the block adjustment", default_factory=AdjustConfig)
    coarse: CoarseConfig = _doc(
        "coarse to fine, for large misalignment", default_factory=CoarseConfig
    )
    execution: ExecutionSection = _doc(
        "local workers, memory budget or a Dask cluster", default_factory=ExecutionSection
    )
    separation: SeparationConfig = _doc(
        "swath separation images and statistics", default_factory=SeparationConfig
    )
    qa: QaConfig = _doc("the tolerances the verdict judges against", default_factory=QaConfig)


# --- strict loading ---------------------------------------------------------------------------


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if origin is Literal:
        return " | ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        return f"list of {_type_name(typing.get_args(tp)[0])}"
    if dataclasses.is_dataclass(tp):
        return "table"
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, where: str, source: Path | str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _convert(value, args[0], where, source)
        for arg in args:  # the first that takes the value (e.g. bool | Literal["auto"])
            try:
                return _convert(value, arg, where, source)
            except ConfigError:
                continue
        raise ConfigError(source, f"{where} = {value!r} is not allowed", f"Use {_type_name(tp)}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(source, f"{where} must be a table, not {type(value).__name__}")
        return from_mapping(tp, value, source, where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(source, f"{where} must be a list, not {value!r}")
        item = typing.get_args(tp)[0]
        return tuple(_convert(v, item, f"{where}[{i}]", source) for i, v in enumerate(value))
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(
                source,
                f"{where} = {value!r} is not allowed",
                f"Use one of {', '.join(map(repr, allowed))}",
            )
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, f"{where} must be a number, not {value!r}")
        if value != value:  # NaN
            raise ConfigError(source, f"{where} is NaN", "Give a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, f"{where} must be a whole number, not {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, f"{where} must be true or false, not {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, f"{where} must be a string, not {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r}")  # a programming error, not a user's


def from_mapping(cls: type, data: dict[str, Any], source: Path | str, where: str = "") -> Any:
    """Build dataclass ``cls`` from a TOML table, refusing unknown keys and wrong types."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        section = f"[{where}]" if where else "the top level"
        raise ConfigError(
            source,
            f"unknown key {unknown[0]!r} in {section}",
            f"Valid keys there: {', '.join(sorted(fields))}",
        )
    kwargs = {}
    for name, f in fields.items():
        key = f"{where}.{name}" if where else name
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], key, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(
                source, f"missing required key {key!r}", f"Add {key} ({f.metadata.get('doc', '')})"
            )
    return cls(**kwargs)


def to_mapping(obj: Any) -> Any:
    """Dataclass -> plain dict/list values (for writing the effective config)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_mapping(v) for v in obj]
    return obj


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file with a message that names the file and the position of a syntax error."""
    if not path.is_file():
        raise ConfigError(path, "the file does not exist")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(
            path, f"is not valid TOML ({exc})", "Fix the syntax at that line"
        ) from None


def load_project(path: str | Path) -> ProjectConfig:
    """Load and validate a project file (``project.toml``)."""
    path = Path(path)
    cfg = from_mapping(ProjectConfig, read_toml(path), path)
    if not cfg.sensors:
        raise ConfigError(path, "no [[sensors]] are given", "Add a [[sensors]] table per scanner")
    names = [s.name for s in cfg.sensors]
    if len(set(names)) != len(names):
        raise ConfigError(
            path, f"sensor names repeat: {names}", "Give each [[sensors]] its own name"
        )
    for sensor in cfg.sensors:
        if sensor.channel is not None and not 0 <= sensor.channel <= 3:
            raise ConfigError(
                path,
                f"sensor {sensor.name}: channel {sensor.channel} is no LAS scanner channel",
                "A LAS 1.4 scanner_channel is 0, 1, 2 or 3",
            )
    seg = cfg.segment
    for key in (
        "laser_gap",
        "rms_jump",
        "min_duration",
        "shortest",
        "max_duration",
        "poor_max_duration",
        "control_radius",
    ):
        if getattr(seg, key) <= 0:
            raise ConfigError(path, f"segment.{key} must be positive, not {getattr(seg, key)}")
    if seg.max_duration < 2 * seg.min_duration:
        raise ConfigError(
            path,
            f"segment.max_duration ({seg.max_duration} s) must be at least twice "
            f"segment.min_duration ({seg.min_duration} s)",
            "Raise max_duration or lower min_duration, so that a long segment can be split into"
            " parts no shorter than the minimum",
        )
    if seg.poor_max_duration < 2 * seg.shortest:
        raise ConfigError(
            path,
            f"segment.poor_max_duration ({seg.poor_max_duration} s) must be at least twice "
            f"segment.shortest ({seg.shortest} s)",
            "Raise poor_max_duration or lower shortest, so that poor-GNSS segments can be split"
            " into parts no shorter than the shortest",
        )
    _check_separation(cfg.separation, path)
    return cfg


def _check_separation(sep: SeparationConfig, path: Path) -> None:
    for key in ("cell", "max_rms"):
        if getattr(sep, key) <= 0:
            raise ConfigError(path, f"separation.{key} must be positive, not {getattr(sep, key)}")
    if sep.min_points < 3:
        raise ConfigError(
            path, f"separation.min_points must be at least 3 (a plane), not {sep.min_points}"
        )
    for key, top in (("max_angle", 90.0), ("ground_angle", 45.0)):
        if not 0 < getattr(sep, key) < top:
            raise ConfigError(
                path,
                f"separation.{key} must lie between 0 and {top:g} deg, not {getattr(sep, key)}",
            )
    bands = list(sep.bands)
    if not bands or any(b <= 0 for b in bands) or bands != sorted(set(bands)):
        raise ConfigError(
            path,
            f"separation.bands must be positive and ascending, not {bands}",
            "e.g. bands = [0.01, 0.02, 0.03] (metres), or [0.08, 0.16] for the USGS bands",
        )
