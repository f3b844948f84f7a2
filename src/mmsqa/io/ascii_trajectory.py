"""ASCII trajectories with a configurable column layout (:class:`mmsqa.project.settings.AsciiTrajectoryFormat`).

Positions are geodetic (``lat``, ``lon`` and ellipsoidal ``height``) or projected (``x``, ``y``, ``z``
in the format's CRS, heights ellipsoidal); attitude is roll, pitch, true heading in the
convention of :mod:`mmsqa.core.rotation`. Optional ``rms_north``, ``rms_east``, ``rms_down`` columns [m]
give the position accuracy the segmentation needs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyproj

from ..core.frames import crs_from_user, geodetic_of
from ..core.gpstime import ADJUSTED_OFFSET, SECONDS_PER_WEEK, unwrap_week_seconds
from ..core.trajectory import Trajectory, TrajectoryAccuracy
from ..errors import InputError
from ..project.settings import AsciiTrajectoryFormat

__all__ = ["read_ascii_trajectory"]


def read_ascii_trajectory(
    path: str | Path,
    fmt: AsciiTrajectoryFormat,
    project_crs: pyproj.CRS | None = None,
    gps_week: int = 0,
) -> tuple[Trajectory, TrajectoryAccuracy | None]:
    """Read an ASCII trajectory; returns the trajectory and, with RMS columns, its accuracy."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the trajectory file does not exist", "Check [trajectory] file")
    cols = list(fmt.columns)
    need_geo = {"lat", "lon", "height"} <= set(cols)
    need_xyz = {"x", "y", "z"} <= set(cols)
    for required in ("time", "roll", "pitch", "heading"):
        if required not in cols:
            raise InputError(
                path,
                f"the column layout names no {required!r} column",
                "List it in [trajectory.ascii] columns",
            )
    if not (need_geo or need_xyz):
        raise InputError(
            path,
            "the column layout has neither lat/lon/height nor x/y/z",
            "List the position columns in [trajectory.ascii] columns",
        )
    try:
        data = np.loadtxt(
            path,
            delimiter=fmt.delimiter or None,
            skiprows=fmt.skip_rows,
            comments="#",
            ndmin=2,
            dtype=np.float64,
        )
    except ValueError as exc:
        raise InputError(
            path,
            f"cannot read the columns as numbers ({exc})",
            "Check [trajectory.ascii] delimiter, skip_rows and columns",
        ) from None
    if data.shape[1] < len(cols):
        raise InputError(
            path,
            f"the file has {data.shape[1]} columns, the layout names {len(cols)}",
            "Fix [trajectory.ascii] columns",
        )
    bad = ~np.isfinite(data[:, : len(cols)]).all(axis=1)
    if bad.any():
        raise InputError(
            path,
            f"line {int(np.argmax(bad)) + 1 + fmt.skip_rows} holds NaN or infinite values",
            "Remove or repair the broken records",
        )
    c = {name: data[:, i] for i, name in enumerate(cols) if name != "skip"}
    ang = np.radians if fmt.angles == "deg" else (lambda v: v)
    t = c["time"]
    if fmt.time == "adjusted-standard":
        t = t + ADJUSTED_OFFSET
    if fmt.time in ("adjusted-standard", "standard"):
        week = gps_week or int(t.min() // SECONDS_PER_WEEK)
        t = t - week * SECONDS_PER_WEEK
    else:
        t = unwrap_week_seconds(t)
    if need_geo:
        lat, lon, h = ang(c["lat"]), ang(c["lon"]), c["height"]
    else:
        crs = crs_from_user(fmt.crs, str(path)) if fmt.crs else project_crs
        if crs is None:
            raise InputError(
                path, "x/y/z columns need a CRS", "Set [trajectory.ascii] crs or [project] crs"
            )
        geo = geodetic_of(crs).to_3d()
        tr = pyproj.Transformer.from_crs(
            crs.to_3d() if len(crs.axis_info) == 2 else crs, geo, always_xy=True
        )
        lon_d, lat_d, h = tr.transform(c["x"], c["y"], c["z"])
        lat, lon = np.radians(lat_d), np.radians(lon_d)
    traj = Trajectory(
        t,
        lat,
        lon,
        np.asarray(h, dtype=np.float64),
        ang(c["roll"]),
        ang(c["pitch"]),
        ang(c["heading"]),
        source=path,
    )
    acc = None
    if {"rms_north", "rms_east", "rms_down"} <= set(cols):
        rms = np.column_stack([c["rms_north"], c["rms_east"], c["rms_down"]])
        acc = TrajectoryAccuracy(t, rms, source=path)
    return traj, acc
