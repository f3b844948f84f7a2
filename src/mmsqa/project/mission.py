"""A mission: the project file resolved into its inputs, the local frame and the time base."""

from __future__ import annotations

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
from ..core.local_trajectory import LocalTrajectory
from ..core.trajectory import Trajectory, TrajectoryAccuracy
from ..errors import ConfigError, InputError
from ..io.ascii_trajectory import read_ascii_trajectory
from ..io.calibration import read_calibration
from ..io.control import ControlSet
from ..io.decoded import copy_of
from ..io.las import LasSource
from ..io.sbet import read_sbet
from ..io.smrmsg import read_smrmsg
from .inputs import (
    gps_week_of,
    mission_control,
    point_crs_of,
    points_frame,
    require_gps_time,
    resolve_files,
    trajectory_frame,
)
from .loader import from_mapping, load_project, to_mapping
from .settings import ProjectConfig

__all__ = ["Mission", "load_mission", "PROJECT_FILE", "share_mission", "task_mission"]

log = logging.getLogger(__name__)
PROJECT_FILE = "project.toml"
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

        return copy_of(folder, self.paths().index(Path(path)), path)

    def sensors_of(self, path: Path) -> list[str]:
        """The sensors whose points ``path`` holds."""
        return [s for s, p in self.all_files() if p == path]

    def channel(self, sensor: str) -> int | None:
        """The LAS scanner_channel of the sensor's points; None: all points of its files."""
        return next(s.channel for s in self.config.sensors if s.name == sensor)


def _without_none(v: Any) -> Any:
    """A config mapping as TOML would hold it (no None: an absent optional table)."""
    if isinstance(v, dict):
        return {k: _without_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_without_none(x) for x in v]
    return v


def load_mission(path: str | Path) -> Mission:
    """Load a project file (or a folder with ``project.toml``) and check its inputs."""
    path = project_path(path)
    cfg = load_project(path)
    root = path.parent
    files = resolve_files(cfg, root, path)
    tcfg = cfg.trajectory
    if tcfg is not None:  # before any stage reads a point: georeferencing needs their times
        require_gps_time(files)
    point_crs = point_crs_of(cfg, files, path)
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
    control = mission_control(cfg, root, point_crs)
    frame = (
        trajectory_frame(trajectory, point_crs)
        if trajectory is not None
        else points_frame(files, point_crs)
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
        or (None if trajectory is None else gps_week_of(files, trajectory)),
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
