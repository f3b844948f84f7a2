"""Trajectory errors the adjustment does not assume: the families of error processes a GNSS/INS
solution shows in the field, for the Monte Carlo (``SimulationConfig.error_process``).

The adjustment models a trajectory error as a piecewise quadratic per segment under an
Ornstein-Uhlenbeck prior scaled by the SMRMSG's RMS; the default simulation (:mod:`.perturb`,
"bump") is close to that. These are not:

* ``ins-drift``: a GNSS outage whose INS drift grows over the outage, mostly along the track
  (the direction a velocity error integrates in), and recovers smoothly over 5-30 s after GNSS
  returns (a smoothed solution's tail); the SMRMSG shows a smooth hump, no jump.
* ``multipath-jumps``: three to six episodes of 2-6 s on random passes, each a step of 3-8 cm
  in a random direction, on and off within 0.2 s; the RMS steps with it.
* ``random-walk``: a slow wander, an Ornstein-Uhlenbeck process per axis with a correlation
  time of 60-200 s and about the stated RMS (1.5 cm horizontal, 2 cm vertical).
* ``pass-offset``: a constant offset per pass (3 cm horizontal, 2 cm vertical sigma), blended
  between passes while the lasers are off; the RMS does not show it.
* ``attitude-wander``: a slow attitude wander well inside the stated attitude RMS (heading
  0.005 deg, roll and pitch 0.002 deg, correlation time 60-200 s).
* ``heading-drift``: ``ins-drift`` with the INS's heading drifting 0.03 deg in the outage
  (roll and pitch 0.01), with the same shape; the attitude RMS grows with it.
* ``mixture``: ``ins-drift``, ``multipath-jumps``, ``random-walk``, ``pass-offset`` and
  ``attitude-wander`` together, each at 0.6 of its size.
* ``none``: no trajectory error at all (the floor: what the range noise and the calibration
  leave).

Every family but ``none`` also has the solution's constant offset (``offset_sigma`` per axis).
Frames and units: errors recorded minus true, local ENU [m]; attitude errors small rotations
about east, north, up [rad] (recorded = ``euler_zyx(error) @ true``); times [s].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from .perturb import Degradation, TrajectoryErrors
from .presets import SimulationConfig

__all__ = ["FAMILIES", "family_errors"]

FAMILIES = (
    "ins-drift",
    "multipath-jumps",
    "random-walk",
    "pass-offset",
    "attitude-wander",
    "heading-drift",
    "mixture",
    "none",
)
#: what the mixture holds, each at MIXED of its size
MIXTURE = ("ins-drift", "multipath-jumps", "random-walk", "pass-offset", "attitude-wander")
MIXED = 0.6


def _smoothstep(u: NDArray[np.float64]) -> NDArray[np.float64]:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _drift_shape(t: NDArray[np.float64], a: float, b: float, tau: float) -> NDArray[np.float64]:
    """0 before the outage [a, b], growing smoothly to 1 at its end, back to 0 over ``tau``
    after it (slope 0 at b: continuous with its slope)."""
    after = np.exp(-(((t - b) / tau) ** 2))
    return np.where(t <= b, _smoothstep((t - a) / (b - a)), after)


def _ou(
    t: NDArray[np.float64], tau: float, sigma: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """An Ornstein-Uhlenbeck process per column at the (even) times ``t``: stationary
    standard deviation ``sigma`` (3,), correlation time ``tau`` [s]."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    phi = np.exp(-dt / tau)
    noise = rng.normal(0.0, 1.0, (t.size, 3)) * np.sqrt(1.0 - phi * phi)
    noise[0] = rng.normal(0.0, 1.0, 3)  # started in its stationary state
    return lfilter([1.0], [1.0, -phi], noise, axis=0) * sigma


def _outage(
    passes: Sequence[tuple[float, float]], cfg: SimulationConfig, rng: np.random.Generator
) -> tuple[float, float]:
    ps, pe = passes[min(cfg.outage_pass, len(passes)) - 1]
    duration = min(cfg.outage_duration, 0.6 * (pe - ps))
    mid = 0.5 * (ps + pe) + rng.uniform(-0.1, 0.1) * (pe - ps - duration)
    return mid - 0.5 * duration, mid + 0.5 * duration


def family_errors(
    cfg: SimulationConfig,
    time: NDArray[np.float64],
    passes: Sequence[tuple[float, float]],
    travel: NDArray[np.float64],
    rng: np.random.Generator,
) -> TrajectoryErrors:
    """The errors of ``cfg.error_process`` at ``time`` and the accuracy reported with them
    (:class:`mmsqa.simulate.perturb.TrajectoryErrors`); ``travel``: (N, 2) the unit horizontal
    direction of travel (east, north)."""
    kind = cfg.error_process
    if kind not in FAMILIES:
        raise ValueError(f"unknown error process {kind!r}; choose bump or one of {FAMILIES}")
    n = time.size
    position, attitude = np.zeros((n, 3)), np.zeros((n, 3))
    rms = np.tile(np.asarray(cfg.base_rms, np.float64), (n, 1))
    att_rms = np.tile(np.radians(cfg.base_attitude_rms_deg), (n, 1))
    episodes: list[Degradation] = []
    if kind == "none":
        return TrajectoryErrors(position, rms, episodes, attitude, att_rms)
    position += rng.normal(0.0, cfg.offset_sigma, 3)  # the solution's datum
    parts = MIXTURE if kind == "mixture" else (kind,)
    scale = MIXED if kind == "mixture" else 1.0
    for part in parts:
        if part in ("ins-drift", "heading-drift"):
            a, b = _outage(passes, cfg, rng)
            tau = rng.uniform(5.0, 30.0)
            shape = _drift_shape(time, a, b, tau)
            mid = int(np.clip(np.searchsorted(time, 0.5 * (a + b)), 0, n - 1))
            along = np.array([*travel[mid], 0.0])
            cross = np.array([-along[1], along[0], 0.0])
            direction = 0.9 * along + rng.choice([-1.0, 1.0]) * 0.35 * cross + [0.0, 0.0, 0.15]
            direction /= np.linalg.norm(direction)
            direction *= rng.choice([-1.0, 1.0])
            peak = scale * cfg.outage_peak * rng.uniform(0.6, 1.0)
            position += np.outer(shape, peak * direction)
            # the reported RMS: a smooth hump over the error's envelope, no jump
            rms = np.maximum(rms, 0.8 * peak * shape[:, None] * np.array([0.6, 0.6, 0.5]))
            drift = np.zeros(3)
            if part == "heading-drift":
                drift = np.radians([0.01, 0.01, 0.03]) * rng.choice([-1.0, 1.0], 3)
                attitude += np.outer(shape, drift)
                att_rms = att_rms + shape[:, None] * np.abs(drift)
            att_rms = att_rms * (1.0 + shape / 3.0)[:, None]  # the INS alone in the outage
            ae, an, au = (float(v) for v in np.degrees(drift))
            end = b + 3.0 * tau  # the drift's tail: 1e-4 of its peak is left here
            episodes.append(Degradation("outage", a, end, peak, _unit(direction), (ae, an, au)))
        elif part == "multipath-jumps":
            for _ in range(int(rng.integers(3, 7))):
                ps, pe = passes[int(rng.integers(len(passes)))]
                duration = rng.uniform(2.0, 6.0)
                a = rng.uniform(ps, max(ps, pe - duration))
                b = a + duration
                box = _smoothstep((time - a) / 0.2) * (1.0 - _smoothstep((time - b) / 0.2))
                direction = rng.normal(0.0, 1.0, 3) * [1.0, 1.0, 0.6]
                direction /= np.linalg.norm(direction)
                peak = scale * rng.uniform(0.03, 0.08)
                position += np.outer(box, peak * direction)
                rms = np.maximum(rms, 0.7 * peak * box[:, None] * np.ones(3))
                episodes.append(Degradation("multipath", a, b, peak, _unit(direction)))
        elif part == "random-walk":
            sigma = scale * np.array([0.015, 0.015, 0.02])
            position += _ou(time, rng.uniform(60.0, 200.0), sigma, rng)
        elif part == "pass-offset":
            offsets = rng.normal(0.0, 1.0, (len(passes), 3)) * scale * np.array([0.03, 0.03, 0.02])
            # each pass's own offset, blended linearly across the gaps between passes
            starts = np.array([s for s, _ in passes])
            ends = np.array([e for _, e in passes])
            knots = np.ravel(np.column_stack([starts, ends]))
            values = np.repeat(offsets, 2, axis=0)
            order = np.argsort(knots, kind="stable")
            for ax in range(3):
                position[:, ax] += np.interp(time, knots[order], values[order, ax])
        elif part == "attitude-wander":
            sigma = scale * np.radians([0.002, 0.002, 0.005])
            attitude += _ou(time, rng.uniform(60.0, 200.0), sigma, rng)
    return TrajectoryErrors(position, rms, episodes, attitude, att_rms)


def _unit(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))
