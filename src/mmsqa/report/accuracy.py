"""The accuracy figures a surveyor reports, from the separations between lidar data and control.

Check points (never in the adjustment) give the independent statistics, after the ASPRS
Positional Accuracy Standards for Digital Geospatial Data, Edition 2 (2023):

* accuracy is stated as RMSE, no 95 % figures: ``RMSE_H`` horizontal (radial,
  ``sqrt(RMSE_x^2 + RMSE_y^2)``), ``RMSE_V`` vertical, ``RMSE_3D = sqrt(RMSE_H^2 + RMSE_V^2)``;
* the checkpoints' own survey accuracy counts in the product's accuracy, combined in quadrature
  with the RMSE found against them (Edition 2's summary of changes, item 3; the notes in
  ``shared/reference/accuracy-standards.md``): ``RMSE_H = sqrt(RMSE_H1^2 + RMSE_Hfc^2)``, with
  ``RMSE_H1`` measured against the checkpoints and ``RMSE_Hfc`` the checkpoints' survey RMSE
  (``sqrt(2)`` times the per-axis survey sigma), and likewise vertically;
* at least 30 checkpoints for a product accuracy assessment.

What each kind of check point measures: a target all three components; a point on a
horizontal plane the vertical; a point on a vertical plane the horizontal component along the
plane's normal only, which enters ``RMSE_H`` as ``sqrt(2)`` times its RMS (isotropic horizontal
errors assumed). Targets and plane points are also reported apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..adjustment.check import Separation
from ..adjustment.result import PlaneOutcome, rms

__all__ = ["accuracy", "pass_pair_residuals"]

WHEN: tuple[Literal["before"], Literal["after"]] = ("before", "after")


def _components(
    sel: Sequence[Separation], when: str
) -> tuple[list[float], list[float], list[float], list[float]]:
    """The measured components [m] of the looks: target x, y and z, and plane points' horizontal
    (along a vertical plane's normal) and vertical (a horizontal plane's) components. Points on
    sloped planes measure a mix and are left out."""
    xy: list[float] = []
    z: list[float] = []
    h1: list[float] = []
    zp: list[float] = []
    for s in sel:
        d = getattr(s, when)
        if s.kind == "target":
            xy += [float(d[0]), float(d[1])]
            z.append(float(d[2]))
        elif abs(s.normal[2]) > 0.9:
            zp.append(float(d[2]))
        elif abs(s.normal[2]) < 0.2:
            h1.append(float(np.hypot(d[0], d[1]) * np.sign(d[:2] @ s.normal[:2])))
    return xy, z, h1, zp


def _figures(
    horizontal: list[float],
    vertical: list[float],
    h_points: set[int],
    v_points: set[int],
    sigma: NDArray[np.float64],
) -> dict[str, float]:
    """RMSE_H and RMSE_V measured, the checkpoints' survey RMSE, and combined (Edition 2)."""
    h1 = float(np.sqrt(2.0) * rms(horizontal)) if horizontal else float("nan")
    v1 = rms(vertical)
    hfc = float(np.sqrt(2.0) * rms(sigma[sorted(h_points), 0])) if h_points else float("nan")
    vfc = rms(sigma[sorted(v_points), 1]) if v_points else float("nan")
    h, v = float(np.hypot(h1, hfc)), float(np.hypot(v1, vfc))
    return {
        "rmse_h": h,
        "rmse_h_measured": h1,
        "rmse_h_survey": hfc,
        "points_h": float(len(h_points)),
        "rmse_v": v,
        "rmse_v_measured": v1,
        "rmse_v_survey": vfc,
        "points_v": float(len(v_points)),
        "mean_v": float(np.mean(vertical)) if vertical else float("nan"),
        "rmse_3d": float(np.hypot(h, v)),
    }


def accuracy(
    seps: Sequence[Separation],
    when: str,
    role: str,
    survey_sigma: NDArray[np.float64],
    all_looks: bool = False,
) -> dict[str, Any]:
    """Edition 2 accuracy [m] of the looks of one role, ``before`` or ``after`` the adjustment:
    over all check points that measure each component, and for targets and plane points apart.
    ``survey_sigma``: (C, 2) horizontal (per axis) and vertical survey sigma of every control
    point. Looks set aside leave the figures unless ``all_looks``."""
    sel = [s for s in seps if s.role == role and (all_looks or not s.excluded)]
    tg = [s for s in sel if s.kind == "target"]
    pl = [s for s in sel if s.kind == "plane"]
    xy, z, h1, zp = _components(sel, when)
    hp = {s.control for s in tg} | {s.control for s in pl if abs(s.normal[2]) < 0.2}
    vp = {s.control for s in tg} | {s.control for s in pl if abs(s.normal[2]) > 0.9}
    out: dict[str, Any] = {
        "points": float(len({s.control for s in sel})),
        "looks": float(len(sel)),
        **_figures(xy + h1, z + zp, hp, vp, survey_sigma),
    }
    txy, tz, _, _ = _components(tg, when)
    t_points = {s.control for s in tg}
    out["targets"] = {
        "points": float(len(t_points)),
        "looks": float(len(tg)),
        "rmse_x": rms(txy[0::2]),
        "rmse_y": rms(txy[1::2]),
        **_figures(txy, tz, t_points, t_points, survey_sigma),
    }
    _, _, ph, pz = _components(pl, when)
    out["planes"] = {
        "points": float(len({s.control for s in pl})),
        "looks": float(len(pl)),
        **_figures(ph, pz, hp - t_points, vp - t_points, survey_sigma),
    }
    return out


def pass_pair_residuals(
    ties: Sequence[PlaneOutcome], file_pass: NDArray[np.int64], file_sensor: NDArray[np.str_]
) -> list[dict[str, object]]:
    """Disagreement between passes and between sensors on the tie planes, before and after: for
    every tie plane and every two files that see it, the difference of their patches' mean
    offsets from the plane; its RMS per pass pair and per sensor pair [m]."""
    acc: dict[tuple[str, str], dict[str, list[float]]] = {}
    passes, sensors = [int(p) for p in file_pass], [str(s) for s in file_sensor]
    named: dict[tuple[int, int], list[tuple[str, str]]] = {}  # the groups of a file pair

    def groups(f1: int, f2: int) -> list[tuple[str, str]]:
        if (f1, f2) not in named:
            p1, p2 = sorted((passes[f1], passes[f2]))
            s1, s2 = sorted((sensors[f1], sensors[f2]))
            named[f1, f2] = [("pass pair", f"{p1}-{p2}")] if p1 != p2 else []
            named[f1, f2].append(("sensor pair", f"{s1}-{s2}"))
        return named[f1, f2]

    for when in WHEN:
        for tie in ties:
            means = tie.file_means(when)
            for f1, f2 in combinations(sorted(means), 2):
                d = means[f1] - means[f2]
                for pair_group in groups(f1, f2):
                    acc.setdefault(pair_group, {}).setdefault(when, []).append(d)
    rows: list[dict[str, object]] = []
    for (group, key), diffs in sorted(acc.items()):
        rows.append(
            {
                "group": group,
                "pair": key,
                "tie_planes": len(diffs.get("after", [])),
                "rms_before_m": rms(diffs.get("before", [])),
                "rms_after_m": rms(diffs.get("after", [])),
            }
        )
    return rows
