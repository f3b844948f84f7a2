"""Applanix SMRMSG accuracy file: 10 little-endian float64 per record, no header.

Fields: time [s, GPS seconds of week], north, east, down position RMS [m], north, east, down
velocity RMS [m/s], roll, pitch, heading RMS [arc-minutes].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.gpstime import unwrap_week_seconds
from ..core.trajectory import ARCMIN, TrajectoryAccuracy
from .atomic import atomic_path
from .records import read_records

__all__ = ["SMRMSG_FIELDS", "read_smrmsg", "write_smrmsg"]

SMRMSG_FIELDS = (
    "time",
    "north_position_rms",
    "east_position_rms",
    "down_position_rms",
    "north_velocity_rms",
    "east_velocity_rms",
    "down_velocity_rms",
    "roll_rms",
    "pitch_rms",
    "heading_rms",
)
SMRMSG_DTYPE = np.dtype([(name, "<f8") for name in SMRMSG_FIELDS])
RECORD_SIZE = SMRMSG_DTYPE.itemsize  # 80 bytes


def read_smrmsg(path: str | Path) -> TrajectoryAccuracy:
    """Read an SMRMSG file; attitude RMS is returned in radians."""
    path = Path(path)
    rec = read_records(path, SMRMSG_DTYPE, "SMRMSG", "accuracy")

    def cols(*names: str) -> np.ndarray:
        return np.column_stack([rec[n] for n in names])

    return TrajectoryAccuracy(
        time=unwrap_week_seconds(rec["time"]),
        position_rms=cols("north_position_rms", "east_position_rms", "down_position_rms"),
        velocity_rms=cols("north_velocity_rms", "east_velocity_rms", "down_velocity_rms"),
        attitude_rms=cols("roll_rms", "pitch_rms", "heading_rms") * ARCMIN,
        source=path,
    )


def write_smrmsg(path: str | Path, acc: TrajectoryAccuracy) -> None:
    """Write a :class:`TrajectoryAccuracy` as SMRMSG, atomically."""
    rec = np.zeros(acc.time.size, dtype=SMRMSG_DTYPE)
    rec["time"] = np.mod(acc.time, 604800.0)
    for k, name in enumerate(SMRMSG_FIELDS[1:4]):
        rec[name] = acc.position_rms[:, k]
    if acc.velocity_rms is not None:
        for k, name in enumerate(SMRMSG_FIELDS[4:7]):
            rec[name] = acc.velocity_rms[:, k]
    if acc.attitude_rms is not None:
        for k, name in enumerate(SMRMSG_FIELDS[7:10]):
            rec[name] = acc.attitude_rms[:, k] / ARCMIN
    with atomic_path(path) as tmp:
        rec.tofile(tmp)
