"""Gauss-Newton on the normal equations, with the plane parameters eliminated plane by plane.

Observations and their a-priori sigmas:

* every sampled point i of tie plane j: ``n_j . (x_i - c_j) + d_j = 0``, sigma ``point_sigma``;
  the points of one patch (one file's points of the plane: one pass of one sensor, seen within a
  second or two) share an error of sigma ``patch_sigma`` besides (the trajectory at that instant,
  the scanner's local bias, the patch's own flatness), so their covariance is
  ``point_sigma^2 I + patch_sigma^2 1 1^T`` and its inverse
  ``(I - c 1 1^T) / point_sigma^2`` with ``c = patch_sigma^2 / (point_sigma^2 + m patch_sigma^2)``
  for m points: a patch of many points weighs at most ``1 / patch_sigma^2`` in its offset;
* a control point q on a plane: the lidar points around it in every look form one plane, and
  ``n . (q - c) + d = 0`` with the survey sigma along the normal;
* a target: the lidar centre of each look, moved as its bright points move, equals the surveyed
  position (three equations), with the covariance of the look's disc fit plus ``target_sigma^2``
  plus ``looks`` times the survey's, so that the survey error, common to all looks, counts once;
* the priors: every parameter near zero, the trajectory as its accuracy file says
  (:class:`mmsqa.adjustment.model.Layout`, :func:`mmsqa.adjustment.prior.trajectory_prior`).

Each plane is re-fitted to its corrected points at every iteration; its three parameters (two
tilts of the normal and the offset, about that fit) are solved with the global ones and
eliminated by their 3x3 Schur complement, so the reduced system holds only the global parameters
and is a sum over planes. It is stored sparse and factored sparse (:mod:`mmsqa.adjustment.sparse`):
its size grows with the length of the mission, not with its square.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from ..compiled.cells import unique_inverse
from ..compiled.normals import plane_normals
from ..compiled.partials import mean_columns
from ..core.georeference import SensorCalibration
from ..core.local_trajectory import Pose
from .model import Layout, PointSet, point_rows, time_blocks
from .sparse import Factor

__all__ = ["Problem", "PlaneGroup", "TargetLook", "PlaneResidual", "BlockMap", "Beside"]
__all__ += ["solve", "Iteration", "evaluate", "normal_equations", "Scores"]

log = logging.getLogger(__name__)

#: points per block of planes evaluated at once (as fast as 50,000, less memory in flight)
BLOCK = 20_000
#: points from which the blocks are formed on several processes
PARALLEL_FROM = 200_000


@dataclass
class PlaneGroup:
    """One plane and its points: a tie plane, or the lidar plane around a control point."""

    label: str  #: "tie 12" or "control P004"
    points: PointSet
    file: NDArray[np.int64]  #: (m,) file of each point
    active: NDArray[np.bool_]  #: (m,) points still in the adjustment
    control: int = -1  #: index of the control point, -1 for a tie plane
    survey: NDArray[np.float64] | None = None  #: surveyed point (3,) of a control plane
    survey_sigma: NDArray[np.float64] | None = None  #: (2,) horizontal, vertical [m]
    removed: bool = False
    #: where ``points`` lie in the problem's ``shared`` points (they are a view of them)
    span: tuple[int, int] | None = None


@dataclass
class TargetLook:
    """One look at a target: its located centre and the bright points it came from."""

    control: int
    file: int
    centre: NDArray[np.float64]  #: (3,) located centre, as delivered
    delivered: NDArray[np.float64]  #: (m, 3) the bright points as delivered
    points: PointSet
    survey: NDArray[np.float64]  #: (3,)
    #: (3, 3) whitening: ``whiten @ (centre - survey)`` has unit covariance
    whiten: NDArray[np.float64]
    removed: bool = False


#: how the blocks of planes are mapped: ``map(fn, indices)`` returns ``[fn(i) for i in
#: indices]``, in order, run in this process or in processes forked at the call, which inherit
#: the problem (only an index goes out): :func:`mmsqa.runtime.parallel.process_map`
BlockMap = Callable[[Callable[[int], Any], Sequence[int]], list[Any]]
#: ``beside(fn)``: ``fn`` run in this process the next time a :data:`BlockMap`'s forked
#: processes work and it only waits for them; returns the call that gives its value (run then
#: if no processes gave it the time): :func:`mmsqa.runtime.parallel.while_workers_run`
Beside = Callable[[Callable[[], Any]], Callable[[], Any]]


@dataclass
class Problem:
    """The solver's working state: the robust rounds switch planes, points and looks off in it."""

    layout: Layout
    calibration: dict[str, SensorCalibration]  #: sensor name -> nominal calibration
    planes: list[PlaneGroup]
    targets: list[TargetLook]
    point_sigma: float  #: [m] the a-priori point sigma: the robust tests' unit
    patch_sigma: float = 0.0  #: [m] of the error the points of one patch share; 0: none
    #: [m] of a point's own error, as the variance components estimate it; 0: point_sigma
    noise_sigma: float = 0.0
    #: maps the blocks of a large problem (:data:`BlockMap`); None: one after another, here
    map: BlockMap | None = None
    workers: int = 1  #: how many processes ``map`` uses (recorded with the result)
    #: the points of all tie planes, plane after plane; each plane's points are a view of them
    shared: PointSet | None = None


@dataclass(frozen=True)
class Iteration:
    number: int
    cost: float  #: weighted sum of squared residuals, priors included
    max_step: float  #: largest parameter change in units of its a-priori sigma


@dataclass(frozen=True)
class PlaneResidual:
    """The state of one plane at given parameters."""

    normal: NDArray[np.float64]  #: (3,) unit, local frame
    centroid: NDArray[np.float64]  #: (3,) [m]
    residual: NDArray[np.float64]  #: (m,) of the active points [m]
    survey_residual: float = np.nan  #: surveyed point off the plane, along the normal [m]


@dataclass
class Normals:
    """The reduced normal equations and what comes with them."""

    matrix: sp.csr_matrix  #: (G, G) sparse, priors included
    data: sp.csr_matrix | None  #: (G, G) sparse, the observations alone (when asked for)
    rhs: NDArray[np.float64]  #: (G,) J^T W f
    cost: float
    observations: int
    plane_unknowns: int
    planes: list[PlaneResidual | None] = field(default_factory=list)
    targets: list[NDArray[np.float64] | None] = field(default_factory=list)  #: residual (3,)
    scores: list[Scores] = field(default_factory=list)  #: every group's (when asked for)


#: a group's part of the normal equations: its parameter indices, its reduced matrix and vector
#: (plane parameters eliminated) and its matrix before elimination
Contribution = tuple[NDArray[Any], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
#: parts summed: the normal-equation matrix, the observations-only one (or None), the right-hand side
Assembled = tuple[sp.csr_matrix, "sp.csr_matrix | None", NDArray[np.float64]]
#: the plane indices of a block, their points in one PointSet, and where each plane's start
Block = tuple[list[int], PointSet, NDArray[np.int64]]
#: per point: the point (N, 3), its parameter indices (N, K) and derivatives (N, 3, K)
Rows = tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]
#: one plane's cost, observations and state
PlaneState = tuple[int, float, int, "PlaneResidual | None"]
#: a group's reduced vector in parts that add up to it, per cluster (nc,) of its observations
#: (time blocks; a surveyed point -1 - its plane's index): the columns (k,), the parts (nc, k)
Scores = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]
BlockResult = tuple[list[PlaneState], "Assembled | None", list[Scores]]  #: :func:`_block_normals`


def _assemble(parts: list[Contribution], size: int, data: bool) -> Assembled:
    """The sum of observation groups' parts as sparse matrices: ``parts`` holds, per group, its
    parameter indices, its reduced matrix (plane parameters eliminated) and vector, and its
    matrix before elimination; returns the normal-equation part, the observations-only part
    (None unless ``data``) and the right-hand side. Index ``size`` (a fixed parameter) is
    dropped. Duplicates are summed in the order of ``parts``, so the result does not depend on
    who computed them."""
    rhs = np.zeros(size + 1)
    if not parts:
        empty = sp.csr_matrix((size, size))
        return empty, empty.copy() if data else None, rhs[:size]
    rows = np.concatenate([np.repeat(p[0], p[0].size) for p in parts])
    cols = np.concatenate([np.tile(p[0], p[0].size) for p in parts])
    keep = (rows < size) & (cols < size)
    rows, cols = rows[keep], cols[keep]
    reduced = np.concatenate([p[1].ravel() for p in parts])[keep]
    for uniq, _, vec, _ in parts:
        rhs[uniq] += vec
    shape = (size, size)
    full = None
    if data:
        full = np.concatenate([p[3].ravel() for p in parts])[keep]
        full = sp.csr_matrix((full, (rows, cols)), shape=shape)
    return sp.csr_matrix((reduced, (rows, cols)), shape=shape), full, rhs[:size]


def _blocks(prob: Problem) -> list[Block]:
    """The planes in blocks of about ``BLOCK`` points, each block's points in one PointSet, so
    that equation (2) and its derivatives are evaluated for many planes at once; built once."""
    cached = getattr(prob, "_blocks", None)
    if cached is not None:
        return cached
    blocks, current, size = [], [], 0
    for i, g in enumerate(prob.planes):
        current.append(i)
        size += len(g.points.t)
        if size >= BLOCK or i == len(prob.planes) - 1:
            spans = [prob.planes[k].span for k in current]
            sets = [prob.planes[k].points for k in current]
            known = [s for s in spans if s is not None]
            if (
                prob.shared is not None
                and len(known) == len(spans)
                and all(a[1] == b[0] for a, b in zip(known[:-1], known[1:], strict=True))
            ):  # consecutive views of the shared points: a view of them, not a copy
                pts = prob.shared.subset(slice(known[0][0], known[-1][1]))
            else:
                pts = PointSet(
                    np.concatenate([p.r for p in sets]),
                    np.concatenate([p.t for p in sets]),
                    np.concatenate([p.sensor for p in sets]),
                    Pose(
                        np.concatenate([p.pose.position for p in sets]),
                        np.concatenate([p.pose.rotation for p in sets]),
                    ),
                    np.concatenate([p.cols for p in sets]),
                    np.concatenate([p.weights for p in sets]),
                    np.concatenate([p.velocity for p in sets]),
                    np.concatenate([p.rate for p in sets]),
                )
            offsets = np.concatenate([[0], np.cumsum([len(p.t) for p in sets])])
            blocks.append((current, pts, offsets))
            current, size = [], 0
    prob._blocks = blocks  # type: ignore[attr-defined]
    return blocks


def _plane_normals(
    prob: Problem, g: PlaneGroup, rows: Rows, cluster: NDArray[np.int64] | None = None
) -> tuple[float, int, PlaneResidual | None, Contribution | None, Scores | None]:
    """Plane ``g``'s cost, observations, residuals and reduced contribution to the normal
    equations (its parameter indices, reduced matrix and vector, and unreduced matrix).
    ``rows``: the points, parameter indices and derivatives of all of its points. Compiled
    (:func:`mmsqa.compiled.normals.plane_normals`: the products over each point's nonzeros).
    With each point's ``cluster``, also the vector's parts per cluster (:data:`Scores`; the
    surveyed point's cluster -1)."""

    idx = np.flatnonzero(g.active)
    x, cols, jac = (np.take(a, idx, axis=0) for a in rows)  # a[idx], gathered faster
    own = prob.noise_sigma or prob.point_sigma
    survey = np.full(3, np.nan) if g.survey is None else np.asarray(g.survey, np.float64)
    sigma = np.zeros(2) if g.survey_sigma is None else np.asarray(g.survey_sigma, np.float64)
    if g.survey is not None:
        assert g.survey_sigma is not None, "a control plane carries its survey sigma"
    out = plane_normals(
        np.ascontiguousarray(x),
        np.ascontiguousarray(cols),
        np.ascontiguousarray(jac),
        np.ascontiguousarray(g.file[idx], dtype=np.int64),
        survey,
        sigma,
        1.0 / own**2,
        own**2,
        prob.patch_sigma**2,
        np.zeros(0, np.int64) if cluster is None else np.ascontiguousarray(cluster[idx]),
    )
    solved, cost, nobs, unit, centroid, residual, offset, uniq, reduced, vector, full = out[:11]
    if not solved:
        return 0.0, 0, None, None, None
    scores = None
    if cluster is not None:  # the surveyed point's part last, in cluster -1
        ids, values = out[11], out[12]
        if g.survey is not None:
            ids, values = np.append(ids, -1), np.vstack([values, out[13]])
        scores = (ids, uniq, values)
    return (
        float(cost),
        int(nobs),
        PlaneResidual(unit, centroid, residual, float(offset)),
        (uniq, reduced, vector, full),
        scores,
    )


def _block_normals(
    prob: Problem, theta: NDArray[np.float64], block: Block, data: bool, length: float = 0.0
) -> BlockResult:
    """The planes of one block: [(plane index, cost, observations, state)], the block's part
    of the normal equations (:func:`_assemble`) and, for time blocks of ``length`` [s] (0:
    none), its planes' :data:`Scores`."""
    members, pts, offsets = block
    if all(prob.planes[k].removed for k in members):
        return [], None, []
    x, cols, jac = point_rows(prob.layout, theta, pts, prob.calibration)
    # only the columns some point uses: the groups held fixed (attitude by default) drop out
    used = np.flatnonzero((cols < prob.layout.size).any(axis=0))
    cols, jac = np.take(cols, used, axis=1), np.take(jac, used, axis=2)  # [:, used], faster
    cluster = time_blocks(pts.t, length) if length > 0 else None
    out, parts, scores = [], [], []
    for j, k in enumerate(members):
        g = prob.planes[k]
        if g.removed or g.active.sum() < 4:
            continue
        sl = slice(offsets[j], offsets[j + 1])
        rows = (x[sl], cols[sl], jac[sl])
        cost, nobs, state, contribution, score = _plane_normals(
            prob, g, rows, None if cluster is None else cluster[sl]
        )
        out.append((k, cost, nobs, state))
        if contribution is not None:
            parts.append(contribution)
        if score is not None:
            scores.append((np.where(score[0] == -1, -1 - k, score[0]), *score[1:]))
    return out, _assemble(parts, prob.layout.size, data), scores


#: the problem, parameters, ``data`` and ``length`` of the call whose forked workers form blocks
_FORKED: tuple[Problem, NDArray[np.float64], bool, float] | None = None


def _forked_block(i: int) -> BlockResult:
    prob, theta, data, length = _FORKED  # type: ignore[misc]
    return _block_normals(prob, theta, _blocks(prob)[i], data, length)


def forms_in_processes(prob: Problem) -> bool:
    """Does ``prob`` form its normal equations on forked processes (``map``, and a problem
    large enough to gain from them)."""
    blocks = _blocks(prob)
    return (
        prob.map is not None
        and len(blocks) >= 2
        and sum(len(pts.t) for _, pts, _ in blocks) >= PARALLEL_FROM
    )


def _block_results(
    prob: Problem, theta: NDArray[np.float64], data: bool, length: float = 0.0
) -> list[BlockResult]:
    """:func:`_block_normals` of every block, in block order: through ``prob.map`` for a large
    problem (forked processes inherit it as it is now, only the block's index goes out; threads
    would hold the GIL through the many small NumPy calls per plane), here otherwise."""
    global _FORKED
    blocks = _blocks(prob)
    if prob.map is None or not forms_in_processes(prob):
        return [_block_normals(prob, theta, b, data, length) for b in blocks]
    _FORKED = (prob, theta, data, length)
    try:
        return prob.map(_forked_block, range(len(blocks)))
    finally:
        _FORKED = None


def _target_normals(
    prob: Problem, tl: TargetLook, theta: NDArray[np.float64]
) -> tuple[float, int, NDArray[np.float64], Contribution]:
    """One look's cost, observations, residual (3,) and part of the normal equations."""
    x, cols, jac = point_rows(prob.layout, theta, tl.points, prob.calibration)
    centre = tl.centre + (x - tl.delivered).mean(axis=0)
    r = centre - tl.survey
    uniq, inv = unique_inverse(np.ascontiguousarray(cols).ravel())  # np.unique's, compiled
    m = len(x)
    # d centre / d theta: np.add.at of each column's derivatives / m in turn, compiled
    jc = mean_columns(
        np.ascontiguousarray(inv.reshape(m, -1)), np.ascontiguousarray(jac), uniq.size
    )
    jw, rw = tl.whiten @ jc, tl.whiten @ r
    block = jw.T @ jw
    return float(rw @ rw), 3, r, (uniq, block, jw.T @ rw, block)


def _add(
    n_mat: sp.csr_matrix, d_mat: sp.csr_matrix | None, rhs: NDArray[np.float64], part: Assembled
) -> Assembled:
    return n_mat + part[0], None if d_mat is None else d_mat + part[1], rhs + part[2]


def normal_equations(
    prob: Problem, theta: NDArray[np.float64], data: bool = False, scores: float = 0.0
) -> Normals:
    """The reduced normal equations at ``theta``; with ``data``, also the observations-only
    matrix (for the diagnostics), else ``Normals.data`` is None; with ``scores``, the planes'
    and the looks' :data:`Scores` per time block of that length [s]."""
    size = prob.layout.size
    n_mat = sp.csr_matrix((size, size))
    d_mat = sp.csr_matrix((size, size)) if data else None
    rhs = np.zeros(size)
    cost, nobs, unknown = 0.0, 0, 0
    plane_states: list = [None] * len(prob.planes)
    scored: list[Scores] = []
    # the blocks are independent: computed in parallel, added up in their order, so that the sum
    # does not depend on the number of workers
    with threadpool_limits(limits=1, user_api="blas"):
        for planes, part, score in _block_results(prob, theta, data, scores):
            scored += score
            for k, c, o, state in planes:
                cost += c
                nobs += o
                unknown += 3 if state is not None else 0
                plane_states[k] = state
            if part is not None:
                n_mat, d_mat, rhs = _add(n_mat, d_mat, rhs, part)
    target_states: list[NDArray[np.float64] | None] = []
    parts: list[Contribution] = []
    for tl in prob.targets:
        if tl.removed:
            target_states.append(None)
            continue
        c, o, r, look = _target_normals(prob, tl, theta)
        cost += c
        nobs += o
        target_states.append(r)
        parts.append(look)
        if scores > 0:  # a look in the block of its points' median time
            at = time_blocks(np.array([np.median(tl.points.t)]), scores)
            scored.append((at, look[0], look[2][None]))
    if parts:
        n_mat, d_mat, rhs = _add(n_mat, d_mat, rhs, _assemble(parts, size, data))
    prior = prob.layout.prior
    n_mat = n_mat + prior
    held = prior @ theta
    rhs = rhs + held
    cost += float(theta @ held)
    nobs += size
    return Normals(n_mat, d_mat, rhs, cost, nobs, unknown, plane_states, target_states, scored)


def solve(
    prob: Problem,
    theta: NDArray[np.float64],
    max_iterations: int,
    tolerance: float,
) -> tuple[NDArray[np.float64], Normals, list[Iteration], bool]:
    """Gauss-Newton from ``theta`` until no parameter would move by more than ``tolerance`` of
    its a-priori sigma. Returns the parameters, the normal equations at them, the iterations
    and whether it converged. Converged, the parameters are those whose step is below the
    tolerance (that step not taken): their normal equations are at hand, not formed again."""
    history: list[Iteration] = []
    theta = theta.copy()
    for it in range(1, max_iterations + 1):
        ne = normal_equations(prob, theta, data=True)
        step = -Factor(ne.matrix).solve(ne.rhs)
        size = float(np.max(np.abs(step) / prob.layout.sigma)) if step.size else 0.0
        history.append(Iteration(it, ne.cost, size))
        log.info("iteration %d: cost %.6g, largest step %.3g sigma", it, ne.cost, size)
        if size < tolerance:
            return theta, ne, history, True
        theta += step
    return theta, normal_equations(prob, theta, data=True), history, False


def evaluate(prob: Problem, theta: NDArray[np.float64]) -> Normals:
    """The residuals of every observation at ``theta`` (no solving)."""
    return normal_equations(prob, theta)
