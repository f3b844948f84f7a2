"""Applanix SBET: 17 little-endian float64 per record, no header.

Fields: time [s, GPS seconds of week], latitude, longitude [rad], ellipsoidal height [m], x, y, z
velocity in the wander frame [m/s], roll, pitch, platform (true) heading, wander angle [rad],
x, y, z body acceleration [m/s^2], x, y, z body angular rate [rad/s].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.gpstime import unwrap_week_seconds
from ..core.trajectory import Trajectory
from ..errors import InputError
from .atomic import atomic_path
from .records import read_records

__all__ = ["SBET_FIELDS", "SBET_DTYPE", "read_sbet", "write_sbet"]

SBET_FIELDS = (
    "time",
    "latitude",
    "longitude",
    "height",
    "x_velocity",
    "y_velocity",
    "z_velocity",
    "roll",
    "pitch",
    "heading",
    "wander_angle",
    "x_acceleration",
    "y_acceleration",
    "z_acceleration",
    "x_angular_rate",
    "y_angular_rate",
    "z_angular_rate",
)
SBET_DTYPE = np.dtype([(name, "<f8") for name in SBET_FIELDS])
RECORD_SIZE = SBET_DTYPE.itemsize  # 136 bytes


def read_sbet(path: str | Path) -> Trajectory:
    """Read an SBET file into a :class:`Trajectory` (times unwrapped across a week rollover)."""
    path = Path(path)
    rec = read_records(path, SBET_DTYPE, "SBET", "trajectory")
    time = unwrap_week_seconds(rec["time"])
    lat, lon = rec["latitude"], rec["longitude"]
    if np.abs(lat).max() > np.pi / 2 + 1e-9 or np.abs(lon).max() > 2 * np.pi + 1e-9:
        raise InputError(path, "latitude/longitude are not in radians", "Check the file format")
    return Trajectory(
        time=time,
        lat=lat.copy(),
        lon=lon.copy(),
        height=rec["height"].copy(),
        roll=rec["roll"].copy(),
        pitch=rec["pitch"].copy(),
        heading=rec["heading"].copy(),
        wander=rec["wander_angle"].copy(),
        velocity=np.column_stack([rec["x_velocity"], rec["y_velocity"], rec["z_velocity"]]),
        acceleration=np.column_stack(
            [rec["x_acceleration"], rec["y_acceleration"], rec["z_acceleration"]]
        ),
        angular_rate=np.column_stack(
            [rec["x_angular_rate"], rec["y_angular_rate"], rec["z_angular_rate"]]
        ),
        source=path,
    )


def write_sbet(path: str | Path, traj: Trajectory) -> None:
    """Write a :class:`Trajectory` as SBET (times wrapped back into seconds of week), atomically."""
    n = len(traj)
    rec = np.zeros(n, dtype=SBET_DTYPE)
    rec["time"] = np.mod(traj.time, 604800.0)
    rec["latitude"], rec["longitude"], rec["height"] = traj.lat, traj.lon, traj.height
    rec["roll"], rec["pitch"], rec["heading"] = traj.roll, traj.pitch, traj.heading
    if traj.wander is not None:
        rec["wander_angle"] = traj.wander
    for arr, names in (
        (traj.velocity, ("x_velocity", "y_velocity", "z_velocity")),
        (traj.acceleration, ("x_acceleration", "y_acceleration", "z_acceleration")),
        (traj.angular_rate, ("x_angular_rate", "y_angular_rate", "z_angular_rate")),
    ):
        if arr is not None:
            for k, name in enumerate(names):
                rec[name] = arr[:, k]
    with atomic_path(path) as tmp:
        rec.tofile(tmp)
