"""Control in the lidar data (section 3.2 of the paper): the lidar plane around each control point
on a planar surface, and the centre of each target, in every pass and sensor that sees them.

* A **point on a plane**: the lidar points within ``control_radius`` of the surveyed point; the
  plane with the most points within ``control_inlier`` (1.5 cm for a survey-grade scanner) (a small RANSAC, then a least-squares refit of its
  inliers) is the lidar plane around it. Its offset from the surveyed point is the separation
  that the adjustment removes and the report shows.
* A **target**: the lidar points within ``target_radius``; the host plane as above, then the bright
  points on it (intensity above the midpoint between the host's median and the brightest points).
  The centre of the disc of the known ``target_size`` that best separates them from the dark
  points around them, on the plane, is the target's centre, scanned at the bright points' mean
  time; the spread of that fit is its covariance. A target whose host surface was not scanned
  all round it (at the edge of the strip, partly hidden) is seen badly: only part of its disc is
  there.

A control point is *seen* by a file when at least ``control_min_points`` points (targets: 7
bright points) support the fit and the fit is thinner than ``control_inlier``; otherwise it is *seen badly*
and reported, as are control points that no file sees.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..compiled.ransac import best_plane_try, choose_triples
from .fit import PlaneFit, fit_plane, plane_basis
from .near import NearControl, gather_near
from .settings import PlanesConfig
from .targets import (
    CONTRAST,
    EVIDENCE,
    INSIDE_BRIGHT,
    MIN_BRIGHT,
    SECTORS,
    _contrast,
    _disc_centre,
    _disc_evidence,
    _square_centre,
    _surrounded,
)

if TYPE_CHECKING:
    from ..project.mission import Mission
    from ..runtime.reading import Chunk

__all__ = ["ControlObservation", "ControlLocator", "locate_control", "fit_plane_robust"]

INLIER = 0.015  #: [m] the default of [planes] control_inlier
NEAR = 0.3  #: [m] a control point's plane is the one with most points this close to it, along the plane
LOOK_GAP = 1.0  #: [s]


@dataclass
class ControlObservation:
    """One control point as one file (pass and sensor) sees it."""

    control: int  #: index into the mission's control set
    file: int  #: its source (the full run: ``TiePlanesResult.files``; strips: the file)
    kind: str  #: "plane" or "target"
    seen: bool
    problem: str  #: why not seen, or ""
    points: int  #: points supporting the fit
    thickness: float  #: RMS of the supporting points from their plane [m]
    normal: NDArray[np.float64]  #: (3,) lidar plane normal
    centroid: NDArray[np.float64]  #: (3,) lidar plane centroid (target: the located centre) [m]
    separation: NDArray[np.float64]  #: (3,) lidar minus surveyed [m]: along the normal for planes
    time: float  #: mean scan time [s]
    sample_xyz: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    sample_t: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros(0))
    sample_r: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    #: (3, 3) covariance of a target's located centre [m^2] (NaN for planes)
    covariance: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.full((3, 3), np.nan)
    )


def fit_plane_robust(
    xyz: NDArray[np.float64],
    seed: int = 0,
    tries: int = 60,
    through: NDArray[np.float64] | None = None,
    reach: float = np.inf,
    inlier: float = INLIER,
) -> tuple[PlaneFit, NDArray[np.bool_]]:
    """The plane with the most points within ``inlier`` [m], refitted to them; and the inlier
    mask.

    With ``through``, only planes passing within ``reach`` of that point count, and a plane is
    scored by its support right at the point (within ``NEAR`` along the plane): a control point
    lies on its plane, and the wall behind a point on the ground, or the road beside a point on
    the sidewalk, may have more points in all."""

    # the tries' points: numpy's choice of three, drawn from the generator's raw stream in one
    # pass (compiled: the same triples; five 32-bit draws a try, and the rare rejection)
    raw = np.random.default_rng(seed).bit_generator.random_raw(3 * tries + 16)
    triples, drawn = choose_triples(raw.view(np.uint32), len(xyz), tries)
    if not drawn:
        rng = np.random.default_rng(seed)
        triples = np.array([rng.choice(len(xyz), 3, replace=False) for _ in range(tries)], np.int64)
    # the surface the point is on, not the larger one beside it (the road beside a point on
    # the sidewalk, the wall behind a point on the ground): with ``through``, a try scores its
    # support right at the point, within NEAR of it along the plane (compiled: every try
    # against every point in one loop)
    at = np.full(3, np.nan) if through is None else np.asarray(through, np.float64)
    best = best_plane_try(
        np.ascontiguousarray(xyz, np.float64),
        triples.reshape(-1, 3),
        at,
        float(reach),
        float(inlier),
        NEAR,
    )
    if best.sum() < 3:
        return fit_plane(len(xyz), xyz.sum(0), xyz.T @ xyz), np.zeros(len(xyz), bool)
    for _ in range(2):  # refine on the inliers
        pts = xyz[best]
        fit = fit_plane(len(pts), pts.sum(0), pts.T @ pts)
        best = np.abs((xyz - fit.centroid) @ fit.normal) < inlier
    pts = xyz[best]
    fit = fit_plane(len(pts), pts.sum(0), pts.T @ pts)
    if through is not None and abs(fit.normal @ (through - fit.centroid)) > reach:
        return fit, np.zeros(len(xyz), bool)  # refined onto another surface: no clear plane
    return fit, best


def _second_surface(
    xyz: NDArray,
    inl: NDArray[np.bool_],
    fit: PlaneFit,
    surveyed: NDArray,
    seed: int,
    cfg: PlanesConfig,
) -> float | None:
    """The distance [m] to a second surface parallel to ``fit`` that the lidar shows at the
    control point as well (within ``NEAR`` of it along the plane, with at least a third of the
    first one's support there), or None. Evidence that does not depend on the surveyed height:
    where a step or a curb runs through a point's neighbourhood, the plane the lidar offers may
    be the other one."""
    rel = xyz - surveyed
    along = rel - np.outer(rel @ fit.normal, fit.normal)
    at = np.einsum("ij,ij->i", along, along) < NEAR**2
    rest = ~inl & at
    if rest.sum() < cfg.control_min_points:
        return None
    second, inl2 = fit_plane_robust(
        xyz[rest],
        seed=seed + 1,
        through=surveyed,
        reach=cfg.match_distance,
        inlier=cfg.control_inlier,
    )
    if inl2.sum() < max(cfg.control_min_points, (inl & at).sum() / 3):
        return None
    if abs(second.normal @ fit.normal) < np.cos(np.radians(5.0)):
        return None  # not parallel: an edge, not a step
    gap = abs(float(fit.normal @ (second.centroid - fit.centroid)))
    return gap if gap > 2 * cfg.control_inlier else None


def _spread(t: NDArray, k: int) -> NDArray[np.int64]:
    order = np.argsort(t, kind="stable")
    return order[np.linspace(0, len(order) - 1, min(k, len(order))).astype(np.int64)]


def _looks(t: NDArray) -> list[NDArray[np.int64]]:
    """The points of one control point in one file, split where the scan times jump by more than
    ``LOOK_GAP``: a scanner may see a point twice in one file (a facade target from two places),
    with different trajectory errors each time, so every look is its own observation."""
    order = np.argsort(t, kind="stable")
    cut = np.flatnonzero(np.diff(t[order]) > LOOK_GAP) + 1
    return np.split(order, cut)


def _observe(
    c: int,
    kind: str,
    surveyed: NDArray,
    file: int,
    points: tuple,
    cfg: PlanesConfig,
    shape: tuple[str, float] = ("disc", 0.0),
) -> ControlObservation:
    """One look at control point ``c``; a target's ``shape``: "disc" or "square" and its size
    (diameter or side) [m]."""
    xyz, t, r, intensity = points
    radius = cfg.control_radius if kind == "plane" else cfg.target_radius
    near = np.linalg.norm(xyz - surveyed, axis=1) <= radius
    xyz, t, r, intensity = xyz[near], t[near], r[near], intensity[near]
    empty: dict[str, Any] = dict(
        points=int(near.sum()),
        thickness=np.nan,
        normal=np.full(3, np.nan),
        centroid=np.full(3, np.nan),
        separation=np.full(3, np.nan),
        time=float(t.mean()) if t.size else np.nan,
    )
    if len(xyz) < max(cfg.control_min_points, 3):
        return ControlObservation(
            c, file, kind, False, f"only {len(xyz)} lidar points around it", **empty
        )
    fit, inl = fit_plane_robust(
        xyz, seed=c, through=surveyed, reach=cfg.match_distance, inlier=cfg.control_inlier
    )
    n_in = int(inl.sum())
    if n_in < cfg.control_min_points or fit.thickness > cfg.control_inlier:
        return ControlObservation(
            c,
            file,
            kind,
            False,
            f"no clear plane ({n_in} points, RMS {fit.thickness * 1000:.1f} mm)",
            **empty,
        )
    if kind == "plane":
        other = _second_surface(xyz, inl, fit, surveyed, c, cfg)
        if other is not None:
            return ControlObservation(
                c,
                file,
                kind,
                False,
                f"two surfaces at the point, {100 * other:.1f} cm apart (a curb, "
                "a step): which one was surveyed cannot be told from the data",
                **{**empty, "points": n_in},
            )
        dist = float(fit.normal @ (surveyed - fit.centroid))
        pick = np.flatnonzero(inl)[_spread(t[inl], cfg.samples_per_patch)]
        return ControlObservation(
            c,
            file,
            kind,
            True,
            "",
            n_in,
            fit.thickness,
            fit.normal,
            fit.centroid,
            -dist * fit.normal,
            float(t[inl].mean()),
            xyz[pick],
            t[pick],
            r[pick],
        )
    host = intensity[inl]
    level = 0.5 * (np.median(host) + np.percentile(host, 98))
    bright = inl & (intensity > level)
    if np.median(host) >= level or bright.sum() == 0:
        return ControlObservation(
            c, file, kind, False, "no bright target on the plane", **{**empty, "points": n_in}
        )
    contrast = _contrast(intensity[bright], intensity[inl & ~bright])  # against the dark rest
    if contrast < CONTRAST:
        return ControlObservation(
            c,
            file,
            kind,
            False,
            f"no target stands out of its host surface: the bright points "
            f"are {contrast:.1f} robust sigma above its intensity, {CONTRAST:g} needed",
            **{**empty, "points": n_in},
        )
    if bright.sum() < MIN_BRIGHT:
        return ControlObservation(
            c,
            file,
            kind,
            False,
            f"too few points on the target ({int(bright.sum())} bright, {MIN_BRIGHT} needed)",
            **{**empty, "points": n_in},
        )
    centre = xyz[bright].mean(axis=0)
    centre -= fit.normal * (fit.normal @ (centre - fit.centroid))  # onto the plane
    form, size = shape[0], shape[1] or cfg.target_size
    reach = 0.5 * size * (np.sqrt(2.0) if form == "square" else 1.0)  # to its furthest edge
    sides = _surrounded(xyz[inl & ~bright] - centre, fit.normal, reach)
    if sides < SECTORS:
        return ControlObservation(
            c,
            file,
            kind,
            False,
            f"target only partly scanned (host surface on {sides} of {SECTORS} sides)",
            **{**empty, "points": n_in},
        )
    turn = None
    if form == "square":
        centre, cov2, turn = _square_centre(
            xyz[bright], xyz[inl & ~bright], centre, fit.normal, size
        )
    else:
        centre, cov2 = _disc_centre(xyz[bright], xyz[inl & ~bright], centre, fit.normal, 0.5 * size)
    g, share = _disc_evidence(xyz[inl] - centre, bright[inl], fit.normal, 0.5 * size, turn)
    if g < EVIDENCE or share < INSIDE_BRIGHT:
        return ControlObservation(
            c,
            file,
            kind,
            False,
            f"the bright points do not form the target's {form} (likelihood "
            f"ratio {g:.0f}, {EVIDENCE:g} needed; {share:.0%} of the {form} bright, "
            f"{INSIDE_BRIGHT:.0%} needed)",
            **{**empty, "points": n_in},
        )
    basis = np.column_stack(plane_basis(fit.normal))
    # along the normal the centre is as good as the host plane's offset
    cov = basis @ cov2 @ basis.T + np.outer(fit.normal, fit.normal) * fit.thickness**2 / n_in
    pick = np.flatnonzero(bright)[_spread(t[bright], cfg.samples_per_patch)]
    return ControlObservation(
        c,
        file,
        kind,
        True,
        "",
        int(bright.sum()),
        fit.thickness,
        fit.normal,
        centre,
        centre - surveyed,
        float(t[bright].mean()),
        xyz[pick],
        t[pick],
        r[pick],
        cov,
    )


def locate_control(
    control_local: NDArray[np.float64],
    kinds: list[str],
    near: dict[int, NearControl],
    file: int,
    cfg: PlanesConfig,
    shapes: Sequence[tuple[str, float]] | None = None,
) -> list[ControlObservation]:
    """Every control point that file ``file`` has lidar points around (``near``: control index ->
    those points), in every look, ordered by control point; run where the file is read.
    ``shapes``: every control point's target shape and size (the config's by default)."""
    out = []
    for c in sorted(near):
        xyz, t, r, intensity, _ = near[c].arrays()
        shape = (cfg.target_shape, cfg.target_size) if shapes is None else shapes[c]
        for look in _looks(t):
            points = (xyz[look], t[look], r[look], intensity[look])
            out.append(_observe(c, kinds[c], control_local[c], file, points, cfg, shape))
    return out


class ControlLocator:
    """The read engine's consumer that locates the control in a file: the points within reach
    of each control point gathered per pass as the chunks stream by (:func:`gather_near`; they
    never leave the worker), then every look at each fitted (:meth:`looks`)."""

    def __init__(self, mission: Mission, file: int, cfg: PlanesConfig) -> None:
        from scipy.spatial import cKDTree

        self.file, self.cfg = file, cfg
        self.local = mission.control_local()
        self.tree = cKDTree(self.local) if len(self.local) else None
        self.reach = max(cfg.control_radius, cfg.target_radius)
        self.near: dict[int, dict[int, NearControl]] = {}  # by pass, then control point
        ctrl = mission.control
        self.kinds = [] if ctrl is None else list(ctrl.kind)
        self.shapes = (
            []
            if ctrl is None
            else [
                (ctrl.target_shape(i, cfg.target_shape), ctrl.target_size(i, cfg.target_size))
                for i in range(len(ctrl))
            ]
        )

    def take(self, chunk: Chunk) -> None:
        if self.tree is None:
            return
        intensity = np.asarray(chunk.batch.points.intensity)
        for p, sel in chunk.groups:
            gather_near(
                self.near.setdefault(p, {}),
                self.tree,
                self.reach,
                chunk.local[sel],
                chunk.batch.time[sel],
                chunk.vectors(sel),
                intensity[sel],
                chunk.index[sel],
            )

    def looks(self) -> list[ControlObservation]:
        """Every look at a control point in the file, pass by pass."""
        return [
            o
            for p in sorted(self.near)
            for o in locate_control(
                self.local, self.kinds, self.near[p], self.file, self.cfg, self.shapes
            )
        ]
