"""Trajectory data as delivered (geodetic position and attitude per record) and its accuracy;
its interpolation in the local frame is :mod:`mmsqa.core.local_trajectory`.

Attitude convention (see :mod:`mmsqa.core.rotation`): roll, pitch, heading [rad] give
``R_ned_body = euler_zyx((roll, pitch, heading))`` relative to the local-level north-east-down frame
*at the vehicle*; heading is the true heading (clockwise from true north). The SBET wander angle
describes the wander-azimuth frame of the SBET *velocities* only; it does not enter the attitude
(leeward's real SBET confirms the heading field is the platform's true heading: with it, its scan
lines are planar and the scan angle matches to 0.9998 correlation).

In the local frame the attitude is ``R_local_body = R_local_ecef R_ecef_ned(lat, lon) R_ned_body``,
which carries the meridian convergence and the curvature of the Earth between vehicle and centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyproj
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .frames import LocalFrame, ecef_to_geodetic, geodetic_to_ecef
from .gpstime import check_increasing
from .local_trajectory import LocalTrajectory
from .rotation import euler_zyx, euler_zyx_from_matrix

__all__ = ["Trajectory", "TrajectoryAccuracy"]

ARCMIN = np.pi / (180.0 * 60.0)


@dataclass(frozen=True)
class Trajectory:
    """A trajectory as delivered: geodetic position and attitude per record.

    All arrays are (N,). Times are trajectory seconds (GPS seconds of week, unwrapped).
    """

    time: NDArray[np.float64]  #: [s]
    lat: NDArray[np.float64]  #: geodetic latitude [rad]
    lon: NDArray[np.float64]  #: longitude [rad]
    height: NDArray[np.float64]  #: ellipsoidal height [m]
    roll: NDArray[np.float64]  #: [rad]
    pitch: NDArray[np.float64]  #: [rad]
    heading: NDArray[np.float64]  #: true heading [rad]
    wander: NDArray[np.float64] | None = None  #: SBET wander angle [rad], velocities only
    #: (N, 3) velocity in the wander frame (x, y, z) [m/s], SBET only
    velocity: NDArray[np.float64] | None = None
    #: (N, 3) body accelerations [m/s^2] and (N, 3) body angular rates [rad/s], SBET only
    acceleration: NDArray[np.float64] | None = None
    angular_rate: NDArray[np.float64] | None = None
    source: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_increasing(self.time, self.source, "trajectory")
        for name in ("lat", "lon", "height", "roll", "pitch", "heading"):
            arr = getattr(self, name)
            if arr.shape != self.time.shape:
                raise InputError(self.source, f"trajectory field {name} has shape {arr.shape}")
            if not np.isfinite(arr).all():
                bad = int(np.argmax(~np.isfinite(arr)))
                raise InputError(
                    self.source,
                    f"trajectory field {name} is not finite at record {bad + 1} "
                    f"(time {self.time[bad]:.6f} s)",
                    "Remove or repair the broken records",
                )

    def __len__(self) -> int:
        return int(self.time.size)

    @property
    def span(self) -> tuple[float, float]:
        return float(self.time[0]), float(self.time[-1])

    def in_frame(self, frame: LocalFrame, geodetic: pyproj.CRS) -> LocalTrajectory:
        """This trajectory in the local frame; ``geodetic`` is the datum its lat/lon/h refer to."""
        ecef = geodetic_to_ecef(geodetic, frame.geocentric, self.lat, self.lon, self.height)
        position = frame.from_ecef(ecef)
        rotation = frame.local_from_ned(self.lat, self.lon) @ euler_zyx(
            np.stack([self.roll, self.pitch, self.heading], axis=-1)
        )
        return LocalTrajectory(self.time, position, rotation, source=self.source)

    @classmethod
    def from_local(
        cls,
        local: LocalTrajectory,
        frame: LocalFrame,
        geodetic: pyproj.CRS,
        wander: ArrayLike | None = None,
    ) -> Trajectory:
        """The geodetic trajectory of a local one (exact inverse of :meth:`in_frame`)."""
        lat, lon, h = ecef_to_geodetic(frame.geocentric, geodetic, frame.to_ecef(local.position))
        r_ned_body = np.swapaxes(frame.local_from_ned(lat, lon), -1, -2) @ local.rotation
        angles = euler_zyx_from_matrix(r_ned_body)
        heading = np.mod(angles[:, 2], 2 * np.pi)
        dt = np.gradient(local.time)
        v_local = np.gradient(local.position, axis=0) / dt[:, None]
        v_ned = np.einsum("nji,nj->ni", frame.local_from_ned(lat, lon), v_local)
        w = np.zeros_like(lat) if wander is None else np.asarray(wander, dtype=np.float64)
        cw, sw = np.cos(w), np.sin(w)
        velocity = np.column_stack(
            [v_ned[:, 0] * cw + v_ned[:, 1] * sw, -v_ned[:, 0] * sw + v_ned[:, 1] * cw, v_ned[:, 2]]
        )
        return cls(
            local.time.copy(),
            lat,
            lon,
            h,
            angles[:, 0],
            angles[:, 1],
            heading,
            wander=w,
            velocity=velocity,
        )


@dataclass(frozen=True)
class TrajectoryAccuracy:
    """Post-processing accuracy of a trajectory (SMRMSG or RMS columns of an ASCII trajectory)."""

    time: NDArray[np.float64]  #: (N,) [s], trajectory seconds
    position_rms: NDArray[np.float64]  #: (N, 3) north, east, down [m]
    velocity_rms: NDArray[np.float64] | None = None  #: (N, 3) north, east, down [m/s]
    attitude_rms: NDArray[np.float64] | None = None  #: (N, 3) roll, pitch, heading [rad]
    source: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_increasing(self.time, self.source, "accuracy file")
        if self.position_rms.shape != (self.time.size, 3):
            raise InputError(self.source, "position RMS must have three columns (N, E, D)")
        if not np.isfinite(self.position_rms).all() or (self.position_rms < 0).any():
            raise InputError(
                self.source, "position RMS has negative or non-finite values", "Repair the file"
            )

    @property
    def total_position_rms(self) -> NDArray[np.float64]:
        """(N,) sqrt(N^2 + E^2 + D^2) [m]: the quantity the segmentation works on."""
        return np.sqrt((self.position_rms**2).sum(axis=1))

    def total_rms_over(self, a: float, b: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Total position RMS [m] over [a, b]: the times [s] ``a``, every record inside, ``b``,
        and the RMS at them (linear between records)."""
        t = np.concatenate([[a], self.time[(self.time > a) & (self.time < b)], [b]])
        return t, np.interp(t, self.time, self.total_position_rms)

    def position_rms_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(M, 3) N, E, D position RMS [m] linearly interpolated at times ``t`` (clamped at ends)."""
        t = np.asarray(t, dtype=np.float64)
        return np.column_stack([np.interp(t, self.time, c) for c in self.position_rms.T])
