"""What the data cannot determine, said in words a surveyor can act on.

The priors keep every parameter finite, so the solved system is never singular: a parameter the
data say little about is held by its prior, silently. Two questions show it:

* **Does only the trajectory prior determine a calibration parameter?** The covariance from the
  observations and the calibration priors alone, with the trajectory prior all but switched off
  (:func:`free_covariance`), answers it: a calibration parameter whose sigma there is close to
  its a-priori sigma cannot be told from the trajectory corrections by the tie planes and
  control. That is the lever arm when every pass runs in one direction (a lever arm then moves
  every point as a trajectory offset would), and always the vertical lever arm common to all
  sensors, which a level vehicle cannot tell from the trajectory height. The warning names the
  trajectory group it trades with and the data that would separate them.
* **Were the surfaces seen from both directions?** If (almost) no tie plane is, every pass ran
  the same way, and lever arm and boresight trade with the trajectory (:func:`_one_direction`).
* **Is a stretch of trajectory tied at all?** A segment with no tie-plane point and no control
  look inside it has corrections that rest on the GNSS accuracy alone.
* **Is there a latency the run does not estimate?** With ``[adjust] latency`` off, one
  Gauss-Newton step from the solution with a latency per sensor freed
  (:func:`unmodelled_latency`) gives the latency the tie planes would take and its standard
  deviation. Along a straight pass a latency moves the points as an along-track trajectory
  error does, and the trajectory corrections take it; in turns and where the speed changes they
  cannot, and the points are left off by up to the latency times the speed.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.georeference import LATENCY
from ..core.trajectory import TrajectoryAccuracy
from ..segmentation.segments import Segmentation
from .model import Layout
from .settings import AdjustConfig
from .solve import Normals, Problem, normal_equations
from .sparse import Covariance, Factor

log = logging.getLogger(__name__)

__all__ = ["diagnose", "free_covariance", "unmodelled_latency"]

#: a calibration parameter whose free sigma is above this share of its prior's is flagged
PRIOR_SHARE = 0.5
BOTH_WAYS = 0.2  #: below this share of tie planes seen from both directions, the data are one-way
FREE = 1e-6  #: how much of the trajectory prior is left when judging what the data determine
#: a latency the tie planes would take is significant beyond this many of its standard
#: deviations (above the usual 3: docs/precision.md shows them up to 1.5 times small)
LATENCY_SIGNIFICANCE = 4.0


def _kind(group: str) -> str:
    return group.split()[0]


CALIBRATION = ("lever", "boresight", "range", "scan")


def free_covariance(lay: Layout, data_normals: sp.csr_matrix) -> Covariance:
    """The parameters' covariance (a-priori scale) as the observations (``data_normals``, the
    normal equations without the priors) and the calibration priors alone determine them: the
    trajectory prior is all but switched off (scaled by ``FREE``). Whole columns are computed
    for the calibration parameters."""
    traj = np.array([_kind(g) in ("position", "attitude") for g in lay.groups])
    scale = sp.diags(np.where(traj, np.sqrt(FREE), 1.0))
    prior = scale @ lay.prior @ scale
    return Factor(data_normals + prior).covariance(lay.calibration_index)


def diagnose(prob: Problem, ne: Normals, segmentation: Segmentation) -> list[str]:
    """Warnings at the solution (``ne``, with its observations-only matrix): calibration that
    only the trajectory prior separates from the trajectory corrections, calibration the data
    do not determine at all, stretches nothing ties."""
    lay = prob.layout
    assert ne.data is not None, "the solution's normal equations carry the observations' part"
    free = free_covariance(lay, ne.data)
    sd = free.std
    warnings: list[str] = []
    for i, (name, group) in enumerate(zip(lay.names, lay.groups, strict=True)):
        if _kind(group) not in CALIBRATION:
            continue
        ratio = sd[i] / lay.own_sigma[i]
        if ratio <= PRIOR_SHARE:
            continue
        corr = np.abs(free.columns[i] / (sd[i] * sd))
        corr[i] = 0.0
        partner = lay.groups[int(np.argmax(corr))]
        if _kind(partner) in ("position", "attitude"):
            if name.startswith("lever arm z"):
                hint = (
                    "A level vehicle cannot tell a vertical lever arm common to all sensors from "
                    "the trajectory height; the difference between the sensors is determined"
                )
            elif group.startswith("lever"):
                hint = "Passes in both directions over the same surfaces would separate them"
            elif group.startswith("boresight"):
                hint = "Passes in both directions and turns, with planes of several orientations, would separate them"
            else:
                hint = "Planes seen at different ranges and scan angles would separate them"
            warnings.append(
                f"{name}: the tie planes and control cannot tell it from the trajectory {_kind(partner)} "
                f"corrections (correlation {corr.max():.2f}); only the GNSS accuracy prior "
                f"separates them, so its value rests on that prior. {hint}."
            )
        else:
            warnings.append(
                f"{name} is hardly determined by the data: its precision is {ratio:.0%} of its "
                "a-priori sigma. Tie planes of several orientations, seen by this sensor at "
                "different ranges and from both directions, would determine it."
            )
    if not any(g.control >= 0 for g in prob.planes) and not prob.targets:
        warnings.append(
            "no control point entered the adjustment: the passes are fitted to each other, "
            "but their position as a whole rests on the GNSS alone. Control points on planes, "
            "or targets, would tie the data to the survey."
        )
    warnings += _one_direction(prob)
    warnings += _untied_segments(prob, segmentation)
    return warnings


def _one_direction(prob: Problem) -> list[str]:
    """A warning when (almost) no tie plane is seen while driving in opposite directions.

    A lever arm or a boresight angle moves the points of every pass driven the same way as a
    trajectory offset or attitude error would; only passes in opposite directions over the same
    surfaces turn that into a difference the tie planes see. Turns separate them a little, but
    through the rigidity of the trajectory model, not through the data."""
    planes = [g for g in prob.planes if not g.removed and g.control < 0]
    if not planes:
        return []
    both = 0
    for g in planes:
        h = g.points.pose.rotation[g.active][:, :2, 0]  # the body x axis: the driving direction
        h = h / np.maximum(np.linalg.norm(h, axis=1), 1e-9)[:, None]
        both += bool((h @ h[0] < -0.5).any())
    share = both / len(planes)
    if share >= BOTH_WAYS:
        return []
    return [
        f"only {share:.0%} of the tie planes are seen from both driving directions: the lever arms and "
        "boresight angles can hardly be told from trajectory offsets and attitude errors, and their "
        "estimates rest on the turns and the priors. Drive passes in both directions over the same "
        "surfaces."
    ]


def _untied_segments(prob: Problem, segmentation: Segmentation) -> list[str]:
    """Segments with no tie-plane sample and no control look inside them."""
    times = [g.points.t[g.active] for g in prob.planes if not g.removed]
    times += [tl.points.t for tl in prob.targets if not tl.removed]
    t = np.concatenate(times) if times else np.zeros(0)
    out = []
    for n, seg in enumerate(segmentation.segments, start=1):
        inside = int(((t >= seg.start) & (t <= seg.end)).sum())
        if inside == 0:
            out.append(
                f"segment {n} (interval {seg.interval}, {seg.start:.1f}-{seg.end:.1f} s) has no tie "
                "planes and no control: its trajectory corrections rest on the GNSS accuracy "
                "alone. Tie planes or control in that stretch would determine them."
            )
    return out


def unmodelled_latency(
    prob: Problem,
    theta: NDArray[np.float64],
    cfg: AdjustConfig,
    accuracy: TrajectoryAccuracy | None,
    scale: float,
) -> list[str]:
    """Warnings for the latencies the tie planes would take where ``[adjust] latency`` is off:
    one Gauss-Newton step from the solution ``theta`` with a latency per sensor freed (a-priori
    sigma ``latency_sigma``), the standard deviations scaled by ``scale`` (``max(sigma0, 1)``,
    as the result's). A warning where the latency is ``LATENCY_SIGNIFICANCE`` standard
    deviations from zero and moves points by more than ``latency_check`` at the tie points'
    median vehicle speed."""
    if cfg.latency or cfg.latency_check <= 0 or prob.shared is None:
        return []
    lay = prob.layout
    freed = Layout.build(lay.sensors, lay.spline, dataclasses.replace(cfg, latency=True), accuracy)
    where = {n: i for i, n in enumerate(lay.names)}
    start = np.zeros(freed.size)
    for i, n in enumerate(freed.names):
        if n in where:
            start[i] = theta[where[n]]
    probe = dataclasses.replace(prob, layout=freed)
    ne = normal_equations(probe, start)
    factor = Factor(ne.matrix)
    step = -factor.solve(ne.rhs)
    index = freed.sensor_index[:, LATENCY]
    unit = np.zeros((freed.size, index.size))
    unit[index, np.arange(index.size)] = 1.0
    std = scale * np.sqrt(np.diag(factor.solve(unit)[index]))
    speed = np.linalg.norm(prob.shared.velocity, axis=1)
    out = []
    for s, name in enumerate(lay.sensors):
        mine = prob.shared.sensor == s
        if not mine.any():
            continue
        dt, sd = float(step[index[s]]), float(std[s])
        moved = abs(dt) * float(np.median(speed[mine]))
        log.info(
            "latency probe %s: %+.3f ms (std %.3f ms), %.1f mm at the median speed",
            name,
            1e3 * dt,
            1e3 * sd,
            1e3 * moved,
        )
        if abs(dt) > LATENCY_SIGNIFICANCE * sd and moved > cfg.latency_check:
            out.append(
                f"the tie planes see a time latency of {name} of {1e3 * dt:+.2f} ms (standard deviation "
                f"{1e3 * sd:.2f} ms, {abs(dt) / sd:.0f} of them), which this run does not estimate: at the "
                f"vehicle's median speed it moves the points by {1e3 * moved:.0f} mm, which the trajectory "
                "corrections take along straight passes but not in turns. Set [adjust] latency = true "
                "(a time offset between the scanner's clock and the INS's)"
            )
    return out
