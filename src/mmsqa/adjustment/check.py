"""Separation between the lidar data and the surveyed control, before and after the adjustment,
for every look at every control and check point.

* A point on a plane: the lidar points of the look, corrected, are fitted with a plane; the
  separation is the surveyed point's offset from it, along the plane's normal (lidar minus
  survey), as a 3-vector along that normal.
* A target: the located centre moves as its bright points move; the separation is the 3-D
  vector from the surveyed position to it.

Check points never enter the adjustment; this is where they are measured.
"""

from __future__ import annotations

from collections.abc import Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.local_trajectory import LocalTrajectory
from ..planes.fit import fit_plane
from .data import AdjustmentData
from .model import Layout, PointSet, point_rows

__all__ = ["Separation", "control_separations", "separation_stats", "signed_separation"]


@dataclass(frozen=True)
class Separation:
    control: int
    id: str
    role: str  #: "control" or "check"
    kind: str  #: "plane" or "target"
    file: int
    time: float  #: [s]
    normal: NDArray[np.float64]  #: (3,) lidar plane normal (targets: the host plane's)
    before: NDArray[np.float64]  #: (3,) lidar minus survey [m]
    after: NDArray[np.float64]  #: (3,)
    used: bool  #: entered the adjustment (control not removed as an outlier)
    #: why this look is left out of the statistics ("" if it is not): removed by the
    #: adjustment, or located on another surface than the other looks of the same point
    excluded: str = ""


def _plane_offset(x: NDArray, q: NDArray) -> tuple[NDArray, NDArray]:
    fit = fit_plane(len(x), x.sum(axis=0), x.T @ x)
    d = float(fit.normal @ (fit.centroid - q))  # lidar plane minus survey, along the normal
    return d * fit.normal, fit.normal


def control_separations(
    data: AdjustmentData,
    layout: Layout,
    theta: NDArray[np.float64],
    calibration: dict,
    trajectory: LocalTrajectory,
    removed: AbstractSet[int] = frozenset(),
    tolerance: float = 0.05,
) -> list[Separation]:
    """Every look at every control and check point; ``removed``: control indices the adjustment
    dropped as outliers."""
    if len(data.look_control) == 0:
        return []
    sensor_of_file = np.array([layout.sensors.index(s) for s in data.file_sensor], dtype=np.int64)
    pts = PointSet.build(
        data.control_r, data.control_t, sensor_of_file[data.control_file], trajectory, layout.spline
    )
    after, _, _ = point_rows(layout, theta, pts, calibration, derivatives=False)
    out = []
    for lk in range(len(data.look_control)):
        c = int(data.look_control[lk])
        sel = data.control_look == lk
        q = data.control_local[c]
        kind = str(data.control_kind[c])
        if kind == "plane":
            b, normal = _plane_offset(data.control_xyz[sel], q)
            a, _ = _plane_offset(after[sel], q)
        else:
            normal = data.look_normal[lk]
            b = data.look_centre[lk] - q
            a = b + (after[sel] - data.control_xyz[sel]).mean(axis=0)
        role = str(data.control_role[c])
        out.append(
            Separation(
                c,
                str(data.control_ids[c]),
                role,
                kind,
                int(data.look_file[lk]),
                float(data.look_time[lk]),
                normal,
                b,
                a,
                role == "control" and c not in removed,
                "removed by the adjustment as an outlier" if c in removed else "",
            )
        )
    return _exclude_other_surfaces(out, tolerance)


def _exclude_other_surfaces(seps: list[Separation], tolerance: float) -> list[Separation]:
    """Set aside the looks at a point that disagree with its other looks by more than
    ``tolerance`` [m] ([adjust] look_tolerance) after the adjustment. The evidence is the looks' disagreement with each
    other, which does not depend on the surveyed value: with three looks or more, the looks off
    their median (they found another surface next to a point on a plane, or another bright
    patch than the target); with two, both (which one is right cannot be told)."""
    from dataclasses import replace

    by: dict[int, list[int]] = {}
    for i, s in enumerate(seps):
        if not s.excluded:
            by.setdefault(s.control, []).append(i)
    out = list(seps)
    for idx in by.values():
        if len(idx) < 2:
            continue
        first = seps[idx[0]]
        if first.kind == "plane":  # along the normal: what a point on a plane measures
            d = np.array([[seps[i].after @ seps[i].normal] for i in idx])
        else:
            d = np.array([seps[i].after for i in idx])
        if len(idx) == 2:
            gap = float(np.linalg.norm(d[0] - d[1]))
            if gap > tolerance:
                for i in idx:
                    out[i] = replace(
                        seps[i],
                        excluded=f"its two looks disagree by {100 * gap:.1f} cm: one of "
                        "them found another surface or another bright patch",
                    )
            continue
        med = np.median(d, axis=0)
        for i, v in zip(idx, d, strict=True):
            off = float(np.linalg.norm(v - med))
            if off > tolerance:
                what = (
                    "another surface"
                    if first.kind == "plane"
                    else "another bright patch than the target"
                )
                out[i] = replace(
                    seps[i],
                    excluded=f"{what}: {100 * off:.1f} cm off the other looks of {seps[i].id}",
                )
    return out


def signed_separation(s: Separation, when: str) -> float:
    """A look's separation [m] ``before`` or ``after``: along the normal for a point on a plane
    (lidar minus survey), the 3-D distance for a target."""
    d = getattr(s, when)
    if s.kind == "plane":
        return float(d @ s.normal)
    return float(np.linalg.norm(d))


def separation_stats(seps: Sequence[Separation], role: str) -> dict[str, float]:
    """The looks of one role that are not set aside: their number, the points they see, and the
    RMS, mean, smallest and largest separation [m] (signed, :func:`signed_separation`) and the
    largest 3-D one, before and after; and how many looks are set aside (``excluded``)."""
    sel = [s for s in seps if s.role == role and not s.excluded]
    out: dict[str, float] = {}
    for when in ("before", "after"):
        v = np.array([signed_separation(s, when) for s in sel])
        d = np.array([np.linalg.norm(getattr(s, when)) for s in sel])
        out[f"rms_{when}"] = float(np.sqrt(np.mean(v**2))) if v.size else float("nan")
        out[f"mean_{when}"] = float(v.mean()) if v.size else float("nan")
        out[f"min_{when}"] = float(v.min()) if v.size else float("nan")
        out[f"max_{when}"] = float(v.max()) if v.size else float("nan")
        out[f"max_abs_{when}"] = float(d.max()) if d.size else float("nan")
    out["looks"] = float(len(sel))
    out["points"] = float(len({s.control for s in sel}))
    out["excluded"] = float(sum(s.role == role and bool(s.excluded) for s in seps))
    return out
