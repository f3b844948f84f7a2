"""What the GNSS/INS post-processing got wrong: the recorded trajectory's position errors and the
accuracy (RMS) the processing reports with them.

Errors (recorded minus true, local ENU [m]) are smooth in time, as those of a smoothed GNSS/INS
solution are: a constant offset, a slow drift, and bumps where GNSS degrades. A GNSS outage lets
the error grow to ``outage_peak`` and the reported RMS jumps at its start (the fixed solution is
lost), grows with the error, and falls back at its end. A shorter multipath episode does the same
on a smaller scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .presets import SimulationConfig

__all__ = ["Degradation", "TrajectoryErrors", "trajectory_errors"]


@dataclass(frozen=True)
class Degradation:
    """One episode of degraded GNSS."""

    kind: str  #: "outage" or "multipath"
    start: float  #: [s] from the mission start
    end: float
    peak: float  #: peak position error and RMS [m]
    direction: tuple[float, float, float]  #: unit ENU direction of the error


@dataclass(frozen=True)
class TrajectoryErrors:
    """Errors and reported accuracy at the trajectory times."""

    position: NDArray[np.float64]  #: (N, 3) recorded - true, ENU [m]
    rms: NDArray[np.float64]  #: (N, 3) reported N, E, D position RMS [m]
    episodes: list[Degradation]


def _bump(t: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
    u = np.clip((t - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * u) ** 2


def trajectory_errors(
    cfg: SimulationConfig,
    time: NDArray[np.float64],
    passes: list[tuple[float, float]],
    rng: np.random.Generator,
) -> TrajectoryErrors:
    """Draw the position errors of the recorded trajectory and the RMS that goes with them."""
    t0, t1 = float(time[0]), float(time[-1])
    u = (time - t0) / (t1 - t0)
    offset = rng.normal(0.0, cfg.offset_sigma, 3)
    drift = rng.normal(0.0, cfg.drift, 3)
    err = offset + np.outer(u - 0.5, drift)
    # a gentle wander of the solution (periods of minutes)
    for _ in range(2):
        period = rng.uniform(60.0, 180.0)
        amp = rng.normal(0.0, 0.004, 3)
        err = err + np.outer(np.sin(2 * np.pi * time / period + rng.uniform(0, 2 * np.pi)), amp)
    base = np.asarray(cfg.base_rms)
    rms = np.tile(base, (time.size, 1)) * (1.0 + 0.05 * np.sin(2 * np.pi * time / 97.0))[:, None]
    episodes = []
    for kind, pass_no, duration, peak in (
        ("outage", cfg.outage_pass, cfg.outage_duration, cfg.outage_peak),
        ("multipath", cfg.multipath_pass, cfg.multipath_duration, cfg.multipath_peak),
    ):
        if not pass_no or pass_no > len(passes):
            continue
        ps, pe = passes[pass_no - 1]
        duration = min(duration, 0.6 * (pe - ps))
        mid = 0.5 * (ps + pe) + rng.uniform(-0.1, 0.1) * (pe - ps - duration)
        a, b = mid - 0.5 * duration, mid + 0.5 * duration
        direction = rng.normal(0.0, 1.0, 3) * [1.0, 1.0, 0.6]
        direction /= np.linalg.norm(direction)
        shape = _bump(time, a, b)
        err = err + np.outer(shape, peak * direction)
        inside = (time >= a) & (time <= b)
        # reported accuracy: a jump at loss of the fixed solution, then growing with the error
        level = np.maximum(0.2 * peak, peak * np.sin(np.pi * np.clip((time - a) / (b - a), 0, 1)))
        per_axis = np.where(inside[:, None], level[:, None] * np.array([0.6, 0.6, 0.5]), 0.0)
        rms = np.maximum(rms, per_axis)
        episodes.append(Degradation(kind, a, b, peak, tuple(direction)))
    return TrajectoryErrors(err, rms, episodes)
