"""A mission's inputs found and read for :func:`mmsqa.project.mission.load_mission`: the point-
cloud files per sensor, their CRS and GPS week, the control in the points' CRS (transformed, and
heights made ellipsoidal with a geoid), the local frame."""

from __future__ import annotations

import glob
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyproj

from ..core.frames import LocalFrame, PointCrs, crs_from_user
from ..core.gpstime import week_seconds_from_adjusted
from ..core.trajectory import Trajectory
from ..errors import CrsError, InputError
from ..io.control import ControlSet, read_control
from ..io.las import LasSource, extent
from .settings import ProjectConfig

__all__ = [
    "WEEK_SAMPLE",
    "resolve_files",
    "point_crs_of",
    "require_gps_time",
    "gps_week_of",
    "mission_control",
    "trajectory_frame",
    "points_frame",
]

log = logging.getLogger(__name__)


WEEK_SAMPLE = 100_000  #: points read to find the GPS week of adjusted standard times


def resolve_files(cfg: ProjectConfig, root: Path, path: Path) -> dict[str, list[Path]]:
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


def point_crs_of(cfg: ProjectConfig, files: dict[str, list[Path]], path: Path) -> PointCrs:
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


def require_gps_time(files: dict[str, list[Path]]) -> None:
    """Every file's point format stores GPS time (its header is enough)."""
    for paths in files.values():
        for p in paths:
            with LasSource.open(p, only=("gps_time",), threads=False) as src:
                src.require_gps_time()


def gps_week_of(files: dict[str, list[Path]], trajectory: Trajectory) -> int | None:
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


def mission_control(cfg: ProjectConfig, root: Path, point_crs: PointCrs) -> ControlSet | None:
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


def trajectory_frame(traj: Trajectory, crs: PointCrs) -> LocalFrame:
    """ENU frame at the centre of the trajectory's bounding box, at its mean height."""
    lat = 0.5 * (traj.lat.min() + traj.lat.max())
    lon = 0.5 * (traj.lon.min() + traj.lon.max())
    return LocalFrame.at(crs.geodetic, float(lat), float(lon), float(traj.height.mean()))


def points_frame(files: dict[str, list[Path]], crs: PointCrs) -> LocalFrame:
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
