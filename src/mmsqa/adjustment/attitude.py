"""Where the trajectory attitude is corrected: ``[adjust] attitude = "auto"`` reads it from the
accuracy file.

A survey-grade INS holds its attitude in good GNSS far better than the lidar data could correct it
(0.005 degrees roll and pitch, 0.015 heading); estimating attitude corrections there only lets them
trade with the boresight. In a GNSS outage a lesser INS drifts, mostly in heading, and its
post-processing says so: the attitude RMS of the accuracy file (SMRMSG) rises. Left uncorrected,
that drift goes into the boresight heading and the points of the outage.

So, with ``auto``: the *level* is the median attitude RMS over the laser-on time (per roll/pitch,
taken together as the larger of the two, and heading); where the RMS exceeds ``attitude_auto_ratio``
times its level, the attitude is *degraded*, and every spline coefficient whose support reaches a
degraded time is estimated with the RMS as its prior (:func:`mmsqa.adjustment.prior.trajectory_prior`);
every other coefficient is held at zero (the prior's information restricted to the estimated
coefficients: a Gaussian conditioned on the held ones being zero), and there is no mission-wide
attitude bias (that is the boresight's). ``true`` estimates every coefficient, with the bias;
``false`` none.

Where the attitude is held, an attitude error the INS makes over the whole mission cannot be told
apart from a boresight common to the sensors: the boresights take it, and the points are right,
but a boresight is then known only as well as the INS holds its attitude. So the plan carries the
INS's stated accuracy of it (:attr:`AttitudePlan.absorbed`: the level and heading RMS in good
GNSS, or ``attitude_sigma`` where the accuracy file has none), which the boresights' standard
deviations include (:meth:`mmsqa.adjustment.model.Layout.absorbed_variance`); with ``true`` the
mission-wide bias is estimated and the normal equations hold it.

Angles: the accuracy file's roll, pitch and heading RMS [rad]; the corrections are rotations about
east, north, up (:mod:`mmsqa.core.georeference`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.trajectory import TrajectoryAccuracy
from .settings import AdjustConfig
from .spline import TrajectorySpline

__all__ = ["AttitudePlan", "Stretch", "plan_attitude"]


@dataclass(frozen=True)
class Stretch:
    """A time span over which the attitude corrections are estimated."""

    start: float  #: [s] in the trajectory's time
    end: float
    #: largest attitude RMS within it: roll/pitch (the larger), heading [rad]
    level_rms: float
    heading_rms: float


@dataclass(frozen=True)
class AttitudePlan:
    """Which attitude coefficients the adjustment estimates, and why."""

    mode: str  #: "auto", "on" or "off"
    estimated: NDArray[np.bool_]  #: (spline coefficients,)
    stretches: tuple[Stretch, ...]  #: the degraded time (auto) or every laser-on interval (on)
    #: the median roll/pitch and heading RMS over the laser-on time [rad] (NaN without one)
    typical: tuple[float, float]
    threshold: tuple[float, float]  #: above these the attitude counts as degraded [rad]
    reason: str  #: one sentence for the report
    bias: bool  #: whether a mission-wide attitude bias is estimated
    #: [rad] the INS's stated accuracy of an attitude error common to the mission, about the
    #: body x, y, z axes (roll/pitch, roll/pitch, heading), which the boresights take where the
    #: attitude is held (module docstring); zeros with the bias estimated
    absorbed: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def any(self) -> bool:
        return bool(self.estimated.any())


def _runs(flag: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of every run of True."""
    edges = np.diff(np.concatenate([[0], flag.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def plan_attitude(
    spline: TrajectorySpline, accuracy: TrajectoryAccuracy | None, cfg: AdjustConfig
) -> AttitudePlan:
    """The attitude coefficients to estimate under ``cfg.attitude`` (module docstring)."""
    n = spline.size
    nan2 = (float("nan"), float("nan"))
    if cfg.attitude is True:
        every = tuple(Stretch(a, b, np.nan, np.nan) for a, b in spline.intervals)
        return AttitudePlan(
            "on",
            np.ones(n, bool),
            every,
            nan2,
            nan2,
            "estimated everywhere ([adjust] attitude = true)",
            True,
        )
    if cfg.attitude is False:
        return AttitudePlan(
            "off",
            np.zeros(n, bool),
            (),
            nan2,
            nan2,
            "held everywhere ([adjust] attitude = false)",
            False,
            _unstated(cfg),
        )
    if accuracy is None or accuracy.attitude_rms is None:
        return AttitudePlan(
            "auto",
            np.zeros(n, bool),
            (),
            nan2,
            nan2,
            "held everywhere: the accuracy file gives no attitude RMS",
            False,
            _unstated(cfg),
        )
    t = accuracy.time
    inside = spline.interval_of(t) >= 0
    if not inside.any():
        return AttitudePlan(
            "auto",
            np.zeros(n, bool),
            (),
            nan2,
            nan2,
            "held everywhere: the accuracy file has no record in laser-on time",
            False,
            _unstated(cfg),
        )
    rms = accuracy.attitude_rms
    level = rms[:, :2].max(axis=1)
    typical = (float(np.median(level[inside])), float(np.median(rms[inside, 2])))
    threshold = (cfg.attitude_auto_ratio * typical[0], cfg.attitude_auto_ratio * typical[1])
    degraded = inside & ((level > threshold[0]) | (rms[:, 2] > threshold[1]))
    stretches = []
    for i, j in _runs(degraded):
        # a record stands for the time to its neighbours: the stretch reaches half way to them
        a = 0.5 * (t[max(i - 1, 0)] + t[i])
        b = 0.5 * (t[j] + t[min(j + 1, t.size - 1)])
        stretches.append(
            Stretch(
                float(a), float(b), float(level[i : j + 1].max()), float(rms[i : j + 1, 2].max())
            )
        )
    estimated = np.zeros(n, bool)
    for j in range(n):
        lo, hi = spline.support(j)
        estimated[j] = any(s.start < hi and s.end > lo for s in stretches)
    deg = np.degrees
    if stretches:
        total = sum(s.end - s.start for s in stretches)
        reason = (
            f"estimated over {len(stretches)} stretch(es), {total:.0f} s in all, where the"
            f" attitude RMS rises above {cfg.attitude_auto_ratio:g} times its median"
            f" ({deg(typical[0]):.4f} deg roll/pitch, {deg(typical[1]):.4f} deg heading),"
            " with that RMS as prior; held elsewhere"
        )
    else:
        reason = (
            f"held everywhere: the attitude RMS stays below {cfg.attitude_auto_ratio:g} times its"
            f" median ({deg(typical[0]):.4f} deg roll/pitch, {deg(typical[1]):.4f} deg heading)"
        )
    return AttitudePlan(
        "auto",
        estimated,
        tuple(stretches),
        typical,
        threshold,
        reason,
        False,
        (typical[0], typical[0], typical[1]),
    )


def _unstated(cfg: AdjustConfig) -> tuple[float, float, float]:
    """What the boresights take where the accuracy file states no attitude accuracy."""
    a = float(np.radians(cfg.attitude_sigma))
    return (a, a, a)
