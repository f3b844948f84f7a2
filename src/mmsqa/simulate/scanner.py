"""Scanners: pulse times and beam angles of a rotating-mirror profile scanner or a spinning
multi-beam sensor, and the rays they send out from a moving vehicle.

Scanner frame as in :mod:`mmsqa.core.georeference`: x is the axis the beam turns about (a profile
scanner's mirror axis, a multi-beam sensor's spin axis). A beam at scan angle theta and elevation
``e`` (its angle out of the plane x = 0) points along
``(sin e, -sin theta cos e, cos theta cos e)``: a profile scanner's single beam has e = 0, so it
sweeps the scan plane; each beam of a multi-beam sensor sweeps a cone about x. The scan angle
``theta = atan2(-r_y, r_z)`` is the same for both, so the georeferencing model, its scan-angle
scale and range offset apply to either unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.georeference import SensorCalibration
from ..core.local_trajectory import Pose
from .presets import ScannerSpec

__all__ = ["Pulses", "fire", "beam_directions", "unit_beams"]


@dataclass(frozen=True)
class Pulses:
    time: NDArray[np.float64]  #: (M,) [s]
    theta: NDArray[np.float64]  #: (M,) scan angle [rad]
    elevation: NDArray[np.float64]  #: (M,) beam elevation out of the plane x = 0 [rad]


def fire(spec: ScannerSpec, t0: float, t1: float, phase: float = 0.0) -> Pulses:
    """Every pulse of one scanner in [t0, t1): full 360-degree turns at ``spec.line_rate``, a
    firing every ``spec.angle_step_deg``; a multi-beam sensor fires all its beams at once."""
    per_line = int(round(360.0 / spec.angle_step_deg))
    k0 = int(np.ceil(t0 * spec.line_rate))
    k1 = int(np.ceil(t1 * spec.line_rate))
    lines = np.arange(k0, k1) / spec.line_rate
    j = np.arange(per_line)
    frac = j / per_line
    time = (lines[:, None] + frac[None, :] / spec.line_rate).ravel()
    theta = (
        (-np.pi + 2 * np.pi * (frac + 0.5 / per_line) + phase)[None, :]
        .repeat(len(lines), 0)
        .ravel()
    )
    keep = time < t1
    time, theta = time[keep], theta[keep]
    beams = np.radians(np.asarray(spec.beams_deg or (0.0,), dtype=np.float64))
    if beams.size == 1 and beams[0] == 0.0:
        return Pulses(time, theta, np.zeros_like(theta))
    # the beams of a firing leave one after another within a couple of microseconds: one time
    return Pulses(
        np.repeat(time, beams.size), np.repeat(theta, beams.size), np.tile(beams, time.size)
    )


def unit_beams(
    theta: NDArray[np.float64], elevation: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Scanner-frame unit beam vectors (M, 3) at scan angles ``theta`` and elevations [rad]."""
    if elevation is None:
        return np.column_stack([np.zeros_like(theta), -np.sin(theta), np.cos(theta)])
    c = np.cos(elevation)
    return np.column_stack([np.sin(elevation), -np.sin(theta) * c, np.cos(theta) * c])


def beam_directions(
    pose: Pose,
    calib: SensorCalibration,
    theta: NDArray[np.float64],
    elevation: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ray origins (the scanner's origin) and unit directions (M, 3) in the local frame."""
    origins = pose.position + np.einsum("nij,j->ni", pose.rotation, calib.lever_arm)
    dirs = np.einsum("nij,nj->ni", pose.rotation, unit_beams(theta, elevation) @ calib.matrix.T)
    return origins, dirs
