"""The adjustment's robust rounds: the observations that do not fit (points far from their plane,
planes whose passes disagree, control looks off their plane) found by their normalised residuals
and set aside with the reason, and the variance components of the observation groups."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from .data import AdjustmentData
from .result import Removal
from .settings import AdjustConfig
from .solve import (
    Iteration,
    Normals,
    Problem,
    TargetLook,
    solve,
)
from .sparse import Factor
from .variance import Components, estimate_components

__all__ = []

log = logging.getLogger(__name__)


def with_variance_components(
    prob: Problem, theta: NDArray[np.float64], ne: Normals, cfg: AdjustConfig
) -> tuple[NDArray[np.float64], Normals, Components | None, list[Iteration]]:
    """Estimate the variance components and solve again with them, until they change by less
    than 5 % (:mod:`mmsqa.adjustment.variance`); the robust rounds' removals stand."""
    components, iterations = None, []
    for _ in range(cfg.variance_iterations):
        comp = estimate_components(
            prob, ne, Factor(ne.matrix).covariance(prob.layout.calibration_index)
        )
        if comp is None:
            break
        components = comp
        old = np.array([prob.noise_sigma or prob.point_sigma, prob.patch_sigma])
        prob.noise_sigma, prob.patch_sigma = max(comp.point, 1e-5), comp.patch
        log.info(
            "variance components: point %.2f mm, patch %.2f mm (%.0f and %.0f degrees of freedom)",
            1000 * comp.point,
            1000 * comp.patch,
            comp.point_dof,
            comp.patch_dof,
        )
        theta, ne, its, _ = solve(prob, theta, cfg.max_iterations, cfg.tolerance)
        iterations += its
        new = np.array([prob.noise_sigma, prob.patch_sigma])
        if np.all(np.abs(new - old) <= 0.05 * np.maximum(old, 1e-4)):
            break
    return theta, ne, components, iterations


def robust_sigma(v: NDArray[np.float64]) -> float:
    if v.size == 0:
        return 0.0
    return float(1.4826 * np.median(np.abs(v - np.median(v))))


def remove_outliers(
    prob: Problem, ne: Normals, data: AdjustmentData, cfg: AdjustConfig, rnd: int
) -> list[Removal]:
    """Find and remove the outliers at the present solution."""
    removed: list[Removal] = []
    thr = cfg.outlier_threshold
    ties = [
        (g, s)
        for g, s in zip(prob.planes, ne.planes, strict=True)
        if s is not None and g.control < 0
    ]
    if ties:
        all_res = np.concatenate([s.residual for _, s in ties])
        scale = max(robust_sigma(all_res), 0.3 * prob.point_sigma)
        # patch means: one per tie plane and file
        means = []
        for g, s in ties:
            files = g.file[g.active]
            for f in np.unique(files):
                means.append((g, f, float(s.residual[files == f].mean())))
        spread = max(robust_sigma(np.array([m for _, _, m in means])), 0.3 * prob.point_sigma)
        worst: dict[int, tuple[float, int]] = {}
        for g, f, m in means:
            if abs(m) > thr * spread and abs(m) > cfg.patch_floor * prob.point_sigma:
                if abs(m) > worst.get(id(g), (0.0, -1))[0]:
                    worst[id(g)] = (abs(m), int(f))
        # a plane whose points scatter far more than the others': two surfaces taken as one
        rms = np.array([np.sqrt(np.mean(s.residual**2)) for _, s in ties])
        typical = float(np.median(rms))
        for (g, _), r in zip(ties, rms, strict=True):
            thick = (
                r > cfg.thick_plane_ratio * typical and r > cfg.thick_plane_floor * prob.point_sigma
            )
            if thick and id(g) not in worst:
                g.removed = True
                removed.append(
                    Removal(
                        "tie plane",
                        g.label,
                        f"its points scatter {r * 1000:.1f} mm about the plane, "
                        f"{r / typical:.1f} times the typical {typical * 1000:.1f} mm: "
                        "two surfaces matched as one",
                        rnd,
                    )
                )
        for g, _ in ties:
            if id(g) in worst:
                m, f = worst[id(g)]
                g.removed = True
                sensor = data.file_sensor[f]
                removed.append(
                    Removal(
                        "tie plane",
                        g.label,
                        f"its patch in pass {data.file_pass[f]} of {sensor} lies "
                        f"{m * 1000:.1f} mm off the plane of the others ({m / spread:.1f} robust "
                        "sigma): a wrong match or a surface that moved",
                        rnd,
                    )
                )
        n_points, n_planes = 0, 0
        for g, s in ties:
            if g.removed:
                continue
            idx = np.flatnonzero(g.active)
            bad = np.abs(s.residual) > thr * scale
            if bad.any() and (~bad).sum() >= 4:
                g.active[idx[bad]] = False
                n_points += int(bad.sum())
                n_planes += 1
        if n_points:
            removed.append(
                Removal(
                    "tie points",
                    f"{n_points} points of {n_planes} tie planes",
                    f"further than {thr:g} robust sigma ({thr * scale * 1000:.1f} mm) from their plane",
                    rnd,
                )
            )
    # control planes: a look (file) whose points lie off the plane of the other looks found
    # another surface near the control point (the sidewalk beside a point on the road)
    for g, st in zip(prob.planes, ne.planes, strict=True):
        if g.control < 0 or st is None or g.removed:
            continue
        files = g.file[g.active]
        idx = np.flatnonzero(g.active)
        for f in np.unique(files):
            m = float(st.residual[files == f].mean())
            if abs(m) > cfg.patch_floor * prob.point_sigma and (files != f).sum() >= 4:
                g.active[idx[files == f]] = False
                removed.append(
                    Removal(
                        "control look",
                        f"{g.label}, the look of pass {data.file_pass[f]} of {data.file_sensor[f]}",
                        f"its points lie {m * 1000:+.1f} mm off the plane of the other looks: "
                        "another surface near the control point",
                        rnd,
                    )
                )
    # control: the worst standardized residual, one control point per round
    z: list[tuple[float, int, str]] = []
    for g, st in zip(prob.planes, ne.planes, strict=True):
        if g.control >= 0 and st is not None and not g.removed:
            assert g.survey_sigma is not None
            sig = np.hypot(
                np.hypot(*st.normal[:2]) * g.survey_sigma[0], st.normal[2] * g.survey_sigma[1]
            )
            z.append(
                (
                    abs(st.survey_residual) / sig,
                    g.control,
                    f"the surveyed point lies {st.survey_residual * 1000:+.1f} mm off its lidar plane",
                )
            )
    by_target: dict[int, list[tuple[TargetLook, np.ndarray]]] = {}
    for tl, r in zip(prob.targets, ne.targets, strict=True):
        if r is not None:
            by_target.setdefault(tl.control, []).append((tl, r))
    for c, items in by_target.items():
        zz = np.array([np.abs(tl.whiten @ r).max() for tl, r in items])
        sep = np.median([np.linalg.norm(r) for _, r in items])
        z.append(
            (
                float(np.median(zz)),
                c,
                f"its lidar centre lies {sep * 1000:.1f} mm from the surveyed position "
                f"(median of {len(items)} looks)",
            )
        )
    if z:
        score, c, why = max(z)
        if score > thr:
            cid = data.control_ids[c]
            for g in prob.planes:
                if g.control == c:
                    g.removed = True
            for tl in prob.targets:
                if tl.control == c:
                    tl.removed = True
            removed.append(
                Removal(
                    "control",
                    f"control {cid}",
                    f"{why} ({score:.1f} sigma): a bad survey, a moved or misidentified point",
                    rnd,
                )
            )
    return removed
