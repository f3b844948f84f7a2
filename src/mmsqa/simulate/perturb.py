"""What the GNSS/INS post-processing got wrong: the recorded trajectory's position and attitude
errors and the accuracy (RMS) the processing reports with them.

Errors (recorded minus true, local ENU [m]) are smooth in time, as those of a smoothed GNSS/INS
solution are: a constant offset, a slow drift, and bumps where GNSS degrades. A GNSS outage lets
the error grow to ``outage_peak`` and the reported RMS jumps at its start (the fixed solution is
lost), grows with the error, and falls back at its end. A shorter multipath episode does the same
on a smaller scale.

Attitude: a survey-grade INS holds its attitude through an outage (its reported RMS rises by a
third at the outage's peak, as a POS LV 420's heading goes from 0.015 to 0.02 degrees in a minute
without GNSS); a preset with ``outage_attitude_deg`` adds an attitude error in the outage with the
same bump in time (a heading drift that the smoothing brings back at the outage's end), rotations
about east, north, up (recorded = ``euler_zyx(error) @ true``), and the reported RMS grows to that
error's size (added to the INS's own). Its signs follow the outage's position error (no random number is drawn, so the
presets without it keep their random stream).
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
    #: peak attitude error about east, north, up [deg]
    attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TrajectoryErrors:
    """Errors and reported accuracy at the trajectory times."""

    position: NDArray[np.float64]  #: (N, 3) recorded - true, ENU [m]
    rms: NDArray[np.float64]  #: (N, 3) reported N, E, D position RMS [m]
    episodes: list[Degradation]
    #: (N, 3) recorded - true attitude: small rotations about east, north, up [rad]
    attitude: NDArray[np.float64]
    #: (N, 3) reported roll, pitch, heading RMS [rad]
    attitude_rms: NDArray[np.float64]


def _bump(t: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
    u = np.clip((t - a) / (b - a), 0.0, 1.0)
    return np.sin(np.pi * u) ** 2


def trajectory_errors(
    cfg: SimulationConfig,
    time: NDArray[np.float64],
    passes: list[tuple[float, float]],
    rng: np.random.Generator,
) -> TrajectoryErrors:
    """Draw the position errors of the recorded trajectory and the RMS that goes with them (the
    "bump" process; the others: :func:`mmsqa.simulate.errors.family_errors`)."""
    t0, t1 = float(time[0]), float(time[-1])
    u = (time - t0) / (t1 - t0)
    offset = rng.normal(0.0, cfg.offset_sigma, 3)
    drift = rng.normal(0.0, cfg.drift, 3)
    err = offset + np.outer(u - 0.5, drift)
    # a gentle wander of the solution (periods of minutes)
    for _ in range(2):
        period = rng.uniform(60.0, 180.0)
        amp = rng.normal(0.0, cfg.wander, 3)
        err = err + np.outer(np.sin(2 * np.pi * time / period + rng.uniform(0, 2 * np.pi)), amp)
    base = np.asarray(cfg.base_rms)
    attitude = np.zeros((time.size, 3))
    att_rms = np.tile(np.radians(cfg.base_attitude_rms_deg), (time.size, 1))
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
        if kind != "outage":
            episodes.append(Degradation(kind, a, b, peak, tuple(direction)))
            continue
        att_rms = att_rms * (1.0 + shape / 3.0)[:, None]
        # the attitude error: about east, north, up (roll and pitch taken alike about the level
        # axes); its signs from the position error's direction
        rph = np.radians(cfg.outage_attitude_deg)
        sx, sy = np.sign(direction[0]) or 1.0, np.sign(direction[1]) or 1.0
        peak_enu = rph * [sy, sx, sx * sy]
        if rph.any():
            attitude = attitude + np.outer(shape, peak_enu)
            # the reported RMS: the INS's own plus the drift's envelope (a reported accuracy errs
            # on the safe side)
            att_rms = att_rms + (level / peak)[:, None] * np.where(inside[:, None], rph, 0.0)
        ae, an, au = (float(v) for v in np.degrees(peak_enu))
        episodes.append(Degradation(kind, a, b, peak, tuple(direction), (ae, an, au)))
    return TrajectoryErrors(err, rms, episodes, attitude, att_rms)
