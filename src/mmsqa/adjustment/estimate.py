"""The whole adjustment: build the problem from the planes stage's samples, solve, remove
outliers round by round, and work out the precision and the diagnostics.

Robustness. After each solve the residuals are tested, and what fails is removed before the
next solve; every removal is listed with its reason:

* a **tie plane** whose patches (one per file) do not agree after the adjustment: the mean
  residual of some patch lies more than ``outlier_threshold`` robust sigmas (and more than
  ``patch_floor`` point sigmas) off the plane. A wrong match, or an object that moved between
  passes;
* a **tie plane** whose residual RMS is more than ``thick_plane_ratio`` times the typical one
  (and more than ``thick_plane_floor`` point sigmas): two surfaces (a wall and its recess, the
  road and a curb top) taken as one;
* single **points** further than ``outlier_threshold`` robust sigmas from their plane;
* the **control point** (plane or target) with the largest standardized residual, if it exceeds
  ``outlier_threshold``, one per round, as in data snooping, so that one bad point does not
  drag good ones out with it.

Check points never enter the adjustment; :mod:`mmsqa.adjustment.check` measures them before and after.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..core.georeference import SensorCalibration
from ..core.local_trajectory import LocalTrajectory
from ..core.trajectory import TrajectoryAccuracy
from ..segmentation.segments import Segmentation
from .check import control_separations
from .corrections import Corrections
from .data import AdjustmentData
from .diagnose import diagnose, unmodelled_latency
from .model import Layout, PointSet
from .result import AdjustmentResult, PlaneOutcome, Removal, TargetOutcome
from .robust import remove_outliers, with_variance_components
from .sandwich import robust_factors
from .settings import AdjustConfig
from .solve import (
    Beside,
    BlockMap,
    Iteration,
    Normals,
    PlaneGroup,
    Problem,
    TargetLook,
    evaluate,
    forms_in_processes,
    solve,
)
from .sparse import Factor
from .spline import TrajectorySpline

__all__ = ["adjust_block", "build_problem"]

log = logging.getLogger(__name__)

LOOK_SIGMAS = (
    10.0  #: looks at a control point disagree beyond this many point sigmas (or look_tolerance)
)
# [adjust] thick_plane_ratio, thick_plane_floor and patch_floor: the floors keep a real plane
# that the corrections fit less well (at a fast-changing GNSS error) in the adjustment; two
# surfaces a few centimetres apart are then not told apart.


POINT_SIGMA_FACTOR = 2.0  #: the point sigma is at least this many times the measured noise


def point_sigma(floor: float, noise: NDArray[np.float64]) -> float:
    """The a-priori point sigma [m]: its setting ``floor`` or what the noisiest sensor's measured
    ``noise`` [m] (:mod:`mmsqa.planes.noise`; 0: not measured) needs, whichever is larger."""
    good = noise[np.isfinite(noise) & (noise > 0)]
    return max(floor, POINT_SIGMA_FACTOR * float(good.max())) if good.size else floor


def build_problem(
    data: AdjustmentData,
    segmentation: Segmentation,
    trajectory: LocalTrajectory,
    accuracy: TrajectoryAccuracy | None,
    calibration: Mapping[str, SensorCalibration],
    cfg: AdjustConfig,
    map: BlockMap | None = None,
    workers: int = 1,
) -> Problem:
    """The adjustment's working state: the parameter layout and priors, every tie plane and
    control plane with its points, every target look."""

    spline = TrajectorySpline.from_segmentation(segmentation)
    sensors = tuple(sorted(set(data.file_sensor.tolist())))
    layout = Layout.build(sensors, spline, cfg, accuracy)
    traj = trajectory
    sensor_of_file = np.array([sensors.index(s) for s in data.file_sensor], dtype=np.int64)
    nominal = {s: calibration[s] for s in sensors}
    planes: list[PlaneGroup] = []
    order = np.argsort(data.tie_plane, kind="stable")
    ids, start = np.unique(data.tie_plane[order], return_index=True)
    bounds = [*start, len(order)]
    # plane after plane, so that each plane's points (and a block of planes) are views of them
    shared = PointSet.build(
        data.tie_r[order], data.tie_t[order], sensor_of_file[data.tie_file[order]], traj, spline
    )
    for k, pid in enumerate(ids):
        span = slice(bounds[k], bounds[k + 1])
        planes.append(
            PlaneGroup(
                f"tie plane {pid}",
                shared.subset(span),
                data.tie_file[order[span]],
                np.ones(span.stop - span.start, bool),
                span=(int(span.start), int(span.stop)),
            )
        )
    targets: list[TargetLook] = []
    used = data.control_role == "control"
    pts_all = PointSet.build(
        data.control_r, data.control_t, sensor_of_file[data.control_file], traj, spline
    )
    looks_per_control = np.bincount(data.look_control, minlength=len(data.control_ids))
    for c in np.flatnonzero(used):
        looks = np.flatnonzero(data.look_control == c)
        if looks.size == 0:
            continue
        cid = data.control_ids[c]
        if data.control_kind[c] == "plane":
            sel = np.flatnonzero(np.isin(data.control_look, looks))
            planes.append(
                PlaneGroup(
                    f"control {cid}",
                    pts_all.subset(sel),
                    data.control_file[sel],
                    np.ones(sel.size, bool),
                    int(c),
                    data.control_local[c],
                    data.control_sigma[c],
                )
            )
            continue
        sh, sv = data.control_sigma[c]
        # the survey error is shared by all looks: each look carries it `looks` times, so that
        # together they count it once
        survey = looks_per_control[c] * np.diag([sh, sh, sv]) ** 2
        for lk in looks:
            sel = np.flatnonzero(data.control_look == lk)
            cov = data.look_covariance[lk] + cfg.target_sigma**2 * np.eye(3) + survey
            whiten = np.linalg.inv(np.linalg.cholesky(cov))
            targets.append(
                TargetLook(
                    int(c),
                    int(data.look_file[lk]),
                    data.look_centre[lk],
                    data.control_xyz[sel],
                    pts_all.subset(sel),
                    data.control_local[c],
                    whiten,
                )
            )
    return Problem(
        layout,
        nominal,
        planes,
        targets,
        cfg.point_sigma,
        cfg.patch_sigma,
        0.0,
        map,
        workers if map else 1,
        shared,
    )


def adjust_block(
    data: AdjustmentData,
    segmentation: Segmentation,
    trajectory: LocalTrajectory,
    accuracy: TrajectoryAccuracy | None,
    calibration: Mapping[str, SensorCalibration],
    cfg: AdjustConfig,
    map: BlockMap | None = None,
    workers: int = 1,
    beside: Beside | None = None,
) -> AdjustmentResult:
    """Estimate the corrections from the tie planes and control of ``data``: the trajectory in
    the local frame, its accuracy (None: the config's sigmas) and the nominal calibration the
    points were georeferenced with. ``map`` forms the normal equations of a large problem
    (:data:`mmsqa.adjustment.solve.BlockMap`, on ``workers`` processes); ``beside`` measures
    the control and check points in this process while its processes form the last two
    (:data:`mmsqa.adjustment.solve.Beside`). The result depends on neither."""

    # the point sigma: the setting, or what the noisiest sensor's measured noise needs
    cfg = dataclasses.replace(cfg, point_sigma=point_sigma(cfg.point_sigma, data.file_noise))
    prob = build_problem(data, segmentation, trajectory, accuracy, calibration, cfg, map, workers)
    theta = np.zeros(prob.layout.size)
    removed: list[Removal] = []
    iterations: list[Iteration] = []
    for rnd in range(1, cfg.max_rounds + 1):
        theta, ne, its, converged = solve(prob, theta, cfg.max_iterations, cfg.tolerance)
        iterations += its
        found = remove_outliers(prob, ne, data, cfg, rnd)
        log.info("round %d: %d iterations, %d removals", rnd, len(its), len(found))
        removed += found
        # stray points alone do not call for another round of testing, only for a final solve
        if not any(r.kind != "tie points" for r in found):
            break
    if found:
        theta, ne, its, converged = solve(prob, theta, cfg.max_iterations, cfg.tolerance)
        iterations += its
    components = None
    if cfg.variance_components:
        theta, ne, components, more = with_variance_components(prob, theta, ne, cfg)
        iterations += more
        converged = converged and (not more or more[-1].max_step < cfg.tolerance)
    redundancy = ne.observations - ne.plane_unknowns - prob.layout.size
    sigma0 = float(np.sqrt(ne.cost / max(redundancy, 1)))
    inv = Factor(ne.matrix).covariance(prob.layout.calibration_index)
    # the a-posteriori covariance, but never below the a-priori one: sigma0 is set by the tie
    # points, which far outnumber the control, and a sigma0 below 1 (points less noisy than the
    # a-priori point sigma) says nothing about the survey sigmas that fix the datum
    covariance = inv.scaled(max(sigma0, 1.0) ** 2)
    factors = None
    if cfg.robust_precision:  # widened where the residuals say more than the model
        factors = robust_factors(prob, theta, inv, max(sigma0, 1.0), cfg.robust_block)
        covariance = covariance.inflated(prob.layout.calibration_index, factors)
    warnings = diagnose(prob, ne, segmentation)
    # the looks at the control and check points, measured here while forked processes form
    # the last two normal equations (where they do)
    measure = lambda: tuple(_separations(prob, data, theta, trajectory, cfg))  # noqa: E731
    separations = beside(measure) if beside is not None else measure
    latency, before = _after_solving(prob, theta, cfg, accuracy, max(sigma0, 1.0))
    warnings += latency
    if not converged:
        warnings.insert(0, f"the adjustment did not converge in {cfg.max_iterations} iterations")
    return AdjustmentResult(
        layout=prob.layout,
        theta=theta,
        covariance=covariance,
        sigma0=sigma0,
        redundancy=redundancy,
        converged=converged,
        iterations=tuple(iterations),
        removed=tuple(removed),
        warnings=tuple(warnings),
        point_sigma=prob.point_sigma,
        workers=prob.workers,
        planes=_plane_outcomes(prob, before, ne),
        targets=tuple(
            TargetOutcome(t.control, t.file, t.removed, b, a)
            for t, b, a in zip(prob.targets, before.targets, ne.targets, strict=True)
        ),
        separations=separations(),
        corrections=Corrections.from_result(prob.layout, theta, covariance),
        data=data,
        calibration=dict(prob.calibration),
        config=cfg,
        variance=components,
        precision_factors=factors,
    )


#: the two formations after the solution, while ``prob.map``'s forked processes run them (only
#: an index goes out: :func:`_after_solving`)
_AFTER: tuple[Callable[[], object], ...] = ()


def _after_task(i: int) -> object:
    return _AFTER[i]()


def _after_solving(
    prob: Problem,
    theta: NDArray[np.float64],
    cfg: AdjustConfig,
    accuracy: TrajectoryAccuracy | None,
    scale: float,
) -> tuple[list[str], Normals]:
    """The latency probe's warnings (:func:`mmsqa.adjustment.diagnose.unmodelled_latency`) and
    the residuals as delivered (``theta`` 0): two formations of the normal equations, each whole
    in one process, side by side through the problem's ``map`` where it forms its blocks on
    forked processes (a formation's blocks gain little from a second process, two formations
    a second core); the same numbers as one after the other."""
    global _AFTER

    whole = dataclasses.replace(prob, map=None)
    whole._blocks = getattr(prob, "_blocks", None)  # type: ignore[attr-defined]
    tasks = (
        lambda: unmodelled_latency(whole, theta, cfg, accuracy, scale),
        lambda: evaluate(whole, np.zeros(prob.layout.size)),
    )
    if prob.map is None or not forms_in_processes(prob):
        return tasks[0](), tasks[1]()
    _AFTER = tasks
    try:
        found, delivered = prob.map(_after_task, [0, 1])
    finally:
        _AFTER = ()
    return found, delivered


def _plane_outcomes(prob: Problem, before: Normals, after: Normals) -> tuple[PlaneOutcome, ...]:
    return tuple(
        PlaneOutcome(g.label, g.control, g.removed, g.file[g.active], b, a)
        for g, b, a in zip(prob.planes, before.planes, after.planes, strict=True)
    )


def _separations(
    prob: Problem,
    data: AdjustmentData,
    theta: np.ndarray,
    trajectory: LocalTrajectory,
    cfg: AdjustConfig,
) -> list:
    """Every look at every control and check point, before and after; the control points the
    adjustment removed as outliers are set aside."""
    removed = {g.control for g in prob.planes if g.removed and g.control >= 0}
    removed |= {t.control for t in prob.targets if t.removed}
    tolerance = max(cfg.look_tolerance, LOOK_SIGMAS * prob.point_sigma)
    return control_separations(
        data, prob.layout, theta, prob.calibration, trajectory, removed, tolerance
    )
