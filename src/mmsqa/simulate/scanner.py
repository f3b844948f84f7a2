"""Profile scanners: pulse times and scan angles of a rotating-mirror scanner, and the rays they
send out from a moving vehicle.

Scanner frame as in :mod:`mmsqa.georeference`: the beam at scan angle theta points along
``rot_x(theta) @ (0, 0, 1) = (0, -sin theta, cos theta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..georeference import SensorCalibration
from ..trajectory import Pose
from .presets import ScannerSpec

__all__ = ["Pulses", "fire", "beam_directions"]


@dataclass(frozen=True)
class Pulses:
    time: NDArray[np.float64]  #: (M,) [s]
    theta: NDArray[np.float64]  #: (M,) scan angle [rad]


def fire(spec: ScannerSpec, t0: float, t1: float, phase: float = 0.0) -> Pulses:
    """Every pulse of one scanner in [t0, t1): full 360-degree lines at ``spec.line_rate``."""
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
    return Pulses(time[keep], theta[keep])


def unit_beams(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Scanner-frame unit beam vectors (M, 3) at scan angles ``theta`` [rad]."""
    return np.column_stack([np.zeros_like(theta), -np.sin(theta), np.cos(theta)])


def beam_directions(
    pose: Pose, calib: SensorCalibration, theta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Ray origins (the scanner's origin) and unit directions (M, 3) in the local frame."""
    origins = pose.position + np.einsum("nij,j->ni", pose.rotation, calib.lever_arm)
    dirs = np.einsum("nij,nj->ni", pose.rotation, unit_beams(theta) @ calib.matrix.T)
    return origins, dirs
