"""What the data cannot determine, said in words a surveyor can act on.

The priors keep every parameter finite, so the solved system is never singular: a parameter the
data say nothing about is simply held at zero by its prior, silently. To see that, look at the
observations alone: the data's normal matrix, scaled by the a-priori sigmas, has an eigenvalue
near zero for every combination of parameters that the observations cannot tell from zero (a
*null direction*). Each such direction is described by the groups that make it up:

* a sensor's lever arm together with trajectory position corrections: the classic ambiguity when
  every pass runs in one direction, since a lever arm then moves every point as a trajectory
  offset would; and always for the vertical lever arm common to all sensors, which a level
  vehicle cannot tell from the trajectory height;
* a sensor's boresight with trajectory attitude: the same, for angles;
* trajectory corrections alone: a stretch of trajectory with no tie planes and no control.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from ..segmentation import Segmentation

__all__ = ["diagnose", "null_directions", "NULL"]

NULL = 1e-3  #: a direction in which the data know less than this fraction of the prior is null
SHARE = 0.05  #: groups with at least this share of a null direction are named
PRIOR_SHARE = 0.5  #: a calibration parameter whose sigma is above this share of its prior's is weak


def null_directions(result) -> list[tuple[float, dict[str, float]]]:  # noqa: ANN001
    """(information ratio, {group: share}) of every null direction of the data.

    The generalized eigenproblem ``N_data v = lambda P v`` (``P`` the prior information) gives, per
    direction, how much the observations know compared with the prior: ``lambda`` near zero means
    the data are silent and only the prior holds that combination of parameters."""
    from scipy.linalg import eigh

    lay = result.layout
    w, v = eigh(result.normals.data, lay.prior)
    out = []
    for k in np.flatnonzero(w < NULL):
        energy = v[:, k] * (lay.prior @ v[:, k])  # each parameter's share of the direction
        energy = np.abs(energy) / np.abs(energy).sum()
        share: dict[str, float] = defaultdict(float)
        for i, c in enumerate(energy):
            share[lay.groups[i]] += float(c)
        out.append((float(w[k]), {g: c for g, c in share.items() if c >= SHARE}))
    return out


def _kind(group: str) -> str:
    return group.split()[0]


def diagnose(result, data, segmentation: Segmentation) -> list[str]:  # noqa: ANN001
    """Warnings: calibration the data cannot separate from the trajectory, stretches nothing ties."""
    warnings: list[str] = []
    ambiguous: dict[str, set[str]] = defaultdict(set)
    for _, share in null_directions(result):
        cal = [g for g in share if _kind(g) in ("lever", "boresight", "range", "scan")]
        traj = {_kind(g) for g in share if _kind(g) in ("position", "attitude")}
        for g in cal:
            ambiguous[g] |= traj
    for g, traj in sorted(ambiguous.items()):
        if traj:
            what = " and ".join(f"trajectory {t}" for t in sorted(traj))
            if g.startswith("lever"):
                hint = ("A lever arm along the vertical can never be told from the trajectory height "
                        "by a level vehicle; horizontally, passes in both directions over the same "
                        "surfaces separate them")  # fmt: skip
            elif g.startswith("boresight"):
                hint = "Passes in both directions and turns, with planes of several orientations, separate them"
            else:
                hint = "Planes seen at different ranges and scan angles separate them"
            warnings.append(f"{g}: the data cannot tell it apart from the {what} corrections; the "
                            f"split between them rests on the priors (the points are not affected). {hint}.")  # fmt: skip
        else:
            warnings.append(f"{g} is not determined by the data, only by its prior: tie planes of "
                            "several orientations seen by this sensor would determine it.")  # fmt: skip
    warnings += _resting_on_prior(result, set(ambiguous))
    warnings += _untied_segments(result, data, segmentation)
    return warnings


def _resting_on_prior(result, already: set[str]) -> list[str]:  # noqa: ANN001
    """Calibration parameters whose a-posteriori sigma is hardly below the a-priori one."""
    lay = result.layout
    cov = np.linalg.inv(result.normals.matrix)  # a-priori scale: compare with the prior's sigma
    out = []
    for i, (name, group) in enumerate(zip(lay.names, lay.groups, strict=True)):
        if _kind(group) not in ("lever", "boresight", "range", "scan") or group in already:
            continue
        ratio = np.sqrt(cov[i, i]) * np.sqrt(lay.prior[i, i])
        if ratio > PRIOR_SHARE:
            out.append(f"{name} is hardly determined by the data: its precision is {ratio:.0%} of its "
                       "a-priori sigma. Tie planes of several orientations seen by this sensor from "
                       "both directions would determine it.")  # fmt: skip
    return out


def _untied_segments(result, data, segmentation: Segmentation) -> list[str]:  # noqa: ANN001
    """Segments with no tie-plane sample and no control look inside them."""
    prob = result.problem
    times = [g.points.t[g.active] for g in prob.planes if not g.removed]
    times += [tl.points.t for tl in prob.targets if not tl.removed]
    t = np.concatenate(times) if times else np.zeros(0)
    out = []
    for n, seg in enumerate(segmentation.segments, start=1):
        inside = int(((t >= seg.start) & (t <= seg.end)).sum())
        if inside == 0:
            out.append(f"segment {n} (interval {seg.interval}, {seg.start:.1f}-{seg.end:.1f} s) has no tie "
                       "planes and no control: its trajectory corrections rest on the GNSS accuracy "
                       "alone. Tie planes or control in that stretch would determine them.")  # fmt: skip
    return out
