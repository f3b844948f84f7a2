"""A mission: the project file resolved into its inputs, the local frame and the time base."""

from __future__ import annotations

import glob
import logging
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
from numpy.typing import NDArray

from ..core.frames import LocalFrame, PointCrs, crs_from_user
from ..core.georeference import SensorCalibration
from ..core.gpstime import week_seconds_from_adjusted
from ..core.trajectory import LocalTrajectory, Trajectory, TrajectoryAccuracy
from ..errors import ConfigError, CrsError, InputError
from ..io.ascii_trajectory import read_ascii_trajectory
from ..io.calibration import read_calibration
from ..io.control import ControlSet, read_control
from ..io.las import LasSource, extent
from ..io.sbet import read_sbet
from ..io.smrmsg import read_smrmsg
from .settings import ProjectConfig, from_mapping, load_project, to_mapping

__all__ = ["Mission", "load_mission", "PROJECT_FILE", "share_mission", "task_mission"]

log = logging.getLogger(__name__)
PROJECT_FILE = "project.toml"
WEEK_SAMPLE = 100_000  #: points read to find the GPS week of adjusted standard times
#: [s] seconds of week beyond this are not seconds of week (a mission may run into the next week)
WEEK_SECONDS_LIMIT = 3 * 604800.0


def project_path(path: str | Path) -> Path:
    """A project file, or a folder holding ``project.toml``."""
    path = Path(path)
    if path.is_dir():
        path = path / PROJECT_FILE
    if not path.is_file():
        raise ConfigError(
            path, "no project file here", "Give a project TOML file or a folder with project.toml"
        )
    return path


@dataclass(frozen=True)
class Mission:
    """Everything one survey delivered, loaded and checked. Frozen: a stage never changes it;
    another calibration or other settings make another mission (``dataclasses.replace``,
    :meth:`with_settings`), which keeps this one's inputs."""

    path: Path  #: the project file
    config: ProjectConfig
    files: dict[str, list[Path]]  #: sensor name -> point-cloud files
    point_crs: PointCrs
    #: the trajectory as delivered; None for strips delivered without one (a project file
    #: needs one today: the stages that need it ask for it, :meth:`require_trajectory`)
    trajectory: Trajectory | None
    accuracy: TrajectoryAccuracy | None
    calibration: dict[str, SensorCalibration]
    control: ControlSet | None
    frame: LocalFrame
    #: geographic CRS of the trajectory's lat/lon/height (by default the point CRS's datum)
    trajectory_datum: pyproj.CRS | None = None
    #: GPS week of the trajectory start, from the config or found from the first file's
    #: adjusted standard times (None: no file stores them)
    gps_week: int | None = None

    @property
    def root(self) -> Path:
        return self.path.parent

    def require_trajectory(self, what: str = "this step") -> Trajectory:
        """The trajectory; an error naming ``what`` needs it when the mission has none."""
        if self.trajectory is None:
            raise InputError(
                self.path,
                f"{what} needs a trajectory, and the project names none",
                "Add a [trajectory] table with the SBET or ASCII trajectory file",
            )
        return self.trajectory

    @cached_property
    def local_trajectory(self) -> LocalTrajectory:
        """The trajectory in the local frame (computed once)."""
        return self.require_trajectory("georeferencing").in_frame(
            self.frame, self.trajectory_datum or self.point_crs.geodetic
        )

    def point_times(self, source: LasSource, gps_time: NDArray[np.float64]) -> NDArray[np.float64]:
        """A file's GPS times converted to trajectory seconds; an error where the header calls
        them seconds of the week and they are far beyond a week (adjusted standard times whose
        header bit was not set)."""
        if not source.adjusted_standard_time:
            t = np.asarray(gps_time, dtype=np.float64)
            if t.size and float(t.max()) > WEEK_SECONDS_LIMIT:
                raise InputError(
                    source.path,
                    "the header's global encoding says the point times are GPS seconds of "
                    f"the week, but they reach {float(t.max()):.0f} s, far beyond a week's 604800 s: they "
                    "look like adjusted standard GPS time (GPS seconds since 1980, less 1e9)",
                    "Set bit 0 (GPS time type) of the header's global encoding where the points are "
                    "exported, keeping its other bits; or give the trajectory in the same time base",
                )
            return t
        span = None if self.trajectory is None else self.trajectory.span
        t, _ = week_seconds_from_adjusted(gps_time, span, self.gps_week)
        return t

    def with_settings(self, **sections: Mapping[str, Any]) -> Mission:
        """This mission with some settings changed, checked as the project file's are:
        ``mission.with_settings(adjust={"attitude": True}, planes={"cell_size": 1.0})``."""
        mapping = to_mapping(self.config)
        for name, values in sections.items():
            if name not in mapping or not isinstance(mapping[name], dict):
                raise ConfigError(
                    self.path,
                    f"no settings section {name!r}",
                    "Valid sections: segment, planes, adjust, execution, project, time",
                )
            mapping[name] = {**mapping[name], **values}
        config = from_mapping(ProjectConfig, _without_none(mapping), f"{self.path} (with_settings)")
        return replace(self, config=config)

    def control_local(self) -> NDArray[np.float64]:
        """(N, 3) control coordinates in the local frame [m] (empty without control; a copy
        of those computed once)."""
        return self._control_local.copy()

    @cached_property
    def _control_local(self) -> NDArray[np.float64]:
        if self.control is None or len(self.control) == 0:
            return np.zeros((0, 3))
        xyz = self.control.xyz
        return self.point_crs.to_local(self.frame, xyz[:, 0], xyz[:, 1], xyz[:, 2])

    def all_files(self) -> list[tuple[str, Path]]:
        """Every (sensor, file): a file holding two scanners' points is there once for each."""
        return [(s, p) for s, paths in self.files.items() for p in paths]

    def paths(self) -> list[Path]:
        """Every point-cloud file once, in the order of :meth:`all_files`."""
        return list(dict.fromkeys(p for _, p in self.all_files()))

    def decoded_copy(self, folder: str | Path, path: str | Path) -> Path:
        """Where the decoded copy of the point-cloud file ``path`` goes in ``folder``
        (:func:`mmsqa.io.decoded.copy_of`)."""
        from ..io.decoded import copy_of

        return copy_of(folder, self.paths().index(Path(path)), path)

    def sensors_of(self, path: Path) -> list[str]:
        """The sensors whose points ``path`` holds."""
        return [s for s, p in self.all_files() if p == path]

    def channel(self, sensor: str) -> int | None:
        """The LAS scanner_channel of the sensor's points; None: all points of its files."""
        return next(s.channel for s in self.config.sensors if s.name == sensor)


def _resolve_files(cfg: ProjectConfig, root: Path, path: Path) -> dict[str, list[Path]]:
    files: dict[str, list[Path]] = {}
    for sensor in cfg.sensors:
        found: list[Path] = []
        for pattern in sensor.files:
            full = str(root / pattern)
            matches = (
                sorted(Path(m) for m in glob.glob(full)) if glob.has_magic(full) else [Path(full)]
            )
            if not matches or not all(m.is_file() for m in matches):
                raise InputError(
                    path,
                    f"sensor {sensor.name}: no file matches {pattern!r}",
                    "Check the [[sensors]] files patterns (relative to the project file)",
                )
            found.extend(matches)
        files[sensor.name] = found
    # a file may be several sensors' only when each names its scanner channel, and no two alike
    channel = {s.name: s.channel for s in cfg.sensors}
    owners: dict[Path, list[str]] = {}
    for name, paths in files.items():
        for p in paths:
            others = owners.setdefault(p.resolve(), [])
            for other in others:
                if channel[other] is None or channel[name] is None:
                    raise InputError(
                        path,
                        f"the file {p} is matched by the files of two sensors, {other} and {name}",
                        "Make the [[sensors]] files patterns name each file once, or, where one file "
                        "holds both scanners, give each sensor its channel (the LAS scanner_channel)",
                    )
                if channel[other] == channel[name]:
                    raise InputError(
                        path,
                        f"the sensors {other} and {name} both take channel {channel[name]} of {p}",
                        "Give each sensor of a file its own scanner channel",
                    )
            others.append(name)
    return files


def _point_crs(cfg: ProjectConfig, files: dict[str, list[Path]], path: Path) -> PointCrs:
    fallback = None
    if cfg.project.crs:
        user = crs_from_user(cfg.project.crs, str(path))
        fallback = PointCrs.from_crs(user, cfg.project.vertical_unit or None, source=str(path))
    found: PointCrs | None = None
    channel = {s.name: s.channel for s in cfg.sensors}
    for sensor, paths in files.items():
        for p in paths:
            with LasSource.open(p) as src:
                if src.point_count == 0:
                    raise InputError(
                        p,
                        "the point cloud holds no points",
                        "Export it again, or leave it out of [[sensors]]",
                    )
                if channel[sensor] is not None:
                    src.require_scanner_channel(sensor)
                crs = src.crs(fallback)
            if found is None:
                found = crs
            elif not crs.crs.equals(found.crs) or crs.z_to_metre != found.z_to_metre:
                raise CrsError(
                    p,
                    f"its CRS ({crs.describe()}) differs from {found.source} ({found.describe()})",
                    "Reproject the files to one CRS",
                )
    assert found is not None
    if cfg.project.vertical_unit:
        found = PointCrs(found.crs, cfg.project.vertical_unit, found.source)
    return found


def _without_none(v: Any) -> Any:
    """A config mapping as TOML would hold it (no None: an absent optional table)."""
    if isinstance(v, dict):
        return {k: _without_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_without_none(x) for x in v]
    return v


def _require_gps_time(files: dict[str, list[Path]]) -> None:
    """Every file's point format stores GPS time (its header is enough)."""
    for paths in files.values():
        for p in paths:
            with LasSource.open(p, only=("gps_time",), threads=False) as src:
                src.require_gps_time()


def _gps_week(files: dict[str, list[Path]], trajectory: Trajectory) -> int | None:
    """The GPS week of the trajectory, from the first file that stores adjusted standard GPS
    time (its first points are enough); None if no file does."""
    for paths in files.values():
        for p in paths:
            with LasSource.open(p, only=("gps_time",), threads=False) as src:
                if not src.adjusted_standard_time or not src.has_gps_time:
                    continue
                for chunk in src.chunks(WEEK_SAMPLE):
                    _, week = week_seconds_from_adjusted(
                        np.asarray(chunk.gps_time), trajectory.span
                    )
                    log.info("GPS week %d found from the point times of %s", week, p.name)
                    return week
    return None


def _control(cfg: ProjectConfig, root: Path, point_crs: PointCrs) -> ControlSet | None:
    """The control, in the CRS of the point clouds (transformed from ``[control] crs``)."""
    c = cfg.control
    if not c.file:
        return None
    path = root / c.file
    control = read_control(path, c.columns, c.target_words, c.check_words)
    if len(control) == 0:
        return control
    if c.crs:
        control = _control_in_crs(control, c.crs, path, point_crs)
    if c.geoid:
        control = _on_ellipsoid(control, root / c.geoid, point_crs)
    return control


def _on_ellipsoid(control: ControlSet, grid: Path, point_crs: PointCrs) -> ControlSet:
    """Orthometric control heights made ellipsoidal with the geoid ``grid``: h = H + N (PROJ's
    vgridshift, bilinear in the grid)."""
    if not grid.is_file():
        raise InputError(
            grid,
            "the geoid grid of [control] geoid does not exist",
            "Give the path of the grid file (GeoTIFF or GTX), relative to the project file",
        )
    to_geo = pyproj.Transformer.from_crs(point_crs.crs, point_crs.geodetic, always_xy=True)
    lon, lat = to_geo.transform(control.xyz[:, 0], control.xyz[:, 1])
    try:
        shift = pyproj.Transformer.from_pipeline(
            "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
            f"+step +proj=vgridshift +grids={grid.resolve()} +multiplier=1 "
            "+step +proj=unitconvert +xy_in=rad +xy_out=deg"
        )
        _, _, n = shift.transform(lon, lat, np.zeros(len(lon)))
    except pyproj.exceptions.ProjError as exc:
        raise InputError(
            grid, f"is not a geoid grid PROJ can read ({exc})", "Give a GeoTIFF or GTX geoid model"
        ) from None
    n = np.asarray(n, float)
    outside = ~np.isfinite(n) | (np.abs(n) > 1e4)
    if outside.any():
        ids = ", ".join(control.ids[i] for i in np.flatnonzero(outside)[:5])
        raise InputError(
            grid,
            f"does not cover control points {ids} ({int(outside.sum())} of {len(n)})",
            "Give a geoid grid that covers the survey area",
        )
    xyz = control.xyz.copy()
    xyz[:, 2] += n / point_crs.z_to_metre
    return replace(control, xyz=xyz)


def _control_in_crs(control: ControlSet, crs: str, path: Path, point_crs: PointCrs) -> ControlSet:
    """The control taken from its own ``crs`` into the point clouds'."""
    try:
        source = crs_from_user(crs)
        to = pyproj.Transformer.from_crs(source, point_crs.crs, always_xy=True)
        x, y, z = to.transform(
            control.xyz[:, 0], control.xyz[:, 1], control.xyz[:, 2], errcheck=True
        )
    except (pyproj.exceptions.CRSError, pyproj.exceptions.ProjError) as exc:
        raise CrsError(
            path,
            f"its coordinates cannot be taken from [control] crs = {crs!r} to the project's CRS "
            f"({exc})",
            "Name a CRS pyproj knows; for orthometric heights install the geoid "
            "grid PROJ needs (projsync, or PROJ_DATA)",
        ) from None
    xyz = np.column_stack([x, y, z])
    if not np.isfinite(xyz).all():
        raise CrsError(
            path,
            f"[control] crs = {crs!r} gives no coordinates for some points",
            "Check the CRS and the column order (northing, easting)",
        )
    return replace(control, xyz=xyz)


def _frame(traj: Trajectory, crs: PointCrs) -> LocalFrame:
    """ENU frame at the centre of the trajectory's bounding box, at its mean height."""
    lat = 0.5 * (traj.lat.min() + traj.lat.max())
    lon = 0.5 * (traj.lon.min() + traj.lon.max())
    return LocalFrame.at(crs.geodetic, float(lat), float(lon), float(traj.height.mean()))


def _points_frame(files: dict[str, list[Path]], crs: PointCrs) -> LocalFrame:
    """ENU frame at the centre of the point clouds' extent (strips delivered without a
    trajectory), from the files' headers."""
    mins, maxs = extent(p for paths in files.values() for p in paths)
    centre = 0.5 * (mins + maxs)
    ecef = crs.to_ecef(*centre[:, None])[0]
    to = pyproj.Transformer.from_crs(crs.geocentric, crs.geodetic.to_3d(), always_xy=True)
    lon, lat, height = to.transform(*ecef)
    return LocalFrame.at(
        crs.geodetic, float(np.radians(lat)), float(np.radians(lon)), float(height)
    )


def load_mission(path: str | Path) -> Mission:
    """Load a project file (or a folder with ``project.toml``) and check its inputs."""
    path = project_path(path)
    cfg = load_project(path)
    root = path.parent
    files = _resolve_files(cfg, root, path)
    tcfg = cfg.trajectory
    if tcfg is not None:  # before any stage reads a point: georeferencing needs their times
        _require_gps_time(files)
    point_crs = _point_crs(cfg, files, path)
    trajectory, accuracy, datum = None, None, None
    if tcfg is not None:
        if tcfg.format == "sbet":
            trajectory = read_sbet(root / tcfg.file)
        else:
            trajectory, accuracy = read_ascii_trajectory(
                root / tcfg.file, tcfg.ascii, point_crs.crs, cfg.time.gps_week
            )
        if tcfg.accuracy:
            accuracy = read_smrmsg(root / tcfg.accuracy)
        if tcfg.datum:
            datum = crs_from_user(tcfg.datum, str(path))
            if not datum.is_geographic:
                raise ConfigError(path, f"trajectory.datum {tcfg.datum!r} is not a geographic CRS")
            datum = datum.to_3d()
    calibration: dict[str, SensorCalibration] = {}
    if tcfg is not None and not cfg.calibration.file:
        raise ConfigError(path, "no [calibration] file is given", "Add [calibration] file = ...")
    if cfg.calibration.file:  # without a trajectory the calibration is not used
        calibration = read_calibration(root / cfg.calibration.file)
        for name in files if tcfg is not None else ():
            if name not in calibration:
                raise ConfigError(
                    root / cfg.calibration.file,
                    f"no calibration for sensor {name!r}",
                    f"Add a [sensors.{name}] table",
                )
    control = _control(cfg, root, point_crs)
    frame = (
        _frame(trajectory, point_crs) if trajectory is not None else _points_frame(files, point_crs)
    )
    return Mission(
        path,
        cfg,
        files,
        point_crs,
        trajectory,
        accuracy,
        calibration,
        control,
        frame,
        trajectory_datum=datum,
        gps_week=cfg.time.gps_week
        or (None if trajectory is None else _gps_week(files, trajectory)),
    )


#: the mission a stage runs on, for its tasks (:func:`share_mission`)
_SHARED: Mission | None = None


@contextmanager
def share_mission(mission: Mission) -> Iterator[None]:
    """While the block runs, ``mission`` (its trajectory in the local frame computed first) is
    the one that tasks of this process and of the worker processes it forks take for its project
    file (:func:`task_mission`): forked workers then share its pages, the trajectory above all,
    instead of reading and transforming it again for every file (an hour at 200 Hz is some
    200 MB)."""
    global _SHARED
    if mission.trajectory is not None:
        mission.local_trajectory  # noqa: B018 -- computed before the workers fork
    # so are the control's local coordinates and the point CRS's transformers (a tenth of a
    # second each to build, in every worker)
    mission._control_local  # noqa: B018
    mission.point_crs.transformers()
    before, _SHARED = _SHARED, mission
    try:
        yield
    finally:
        _SHARED = before


def task_mission(project: str | Path) -> Mission:
    """The mission of a task: the shared one if it is this project's, else loaded anew (a Dask
    worker, a process started another way)."""
    shared = _SHARED
    if shared is not None and Path(project) == shared.path:
        return shared
    return load_mission(project)
