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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import log_ndtr

from ..project.settings import PlanesConfig
from .fit import PlaneFit, fit_plane, plane_basis

__all__ = ["ControlObservation", "NearControl", "gather_near", "locate_control", "fit_plane_robust"]

INLIER = 0.015  #: [m] the default of [planes] control_inlier
NEAR = 0.3  #: [m] a control point's plane is the one with most points this close to it, along the plane
MIN_BRIGHT = 7  #: fewer bright points place the centre no better than 5 cm
#: a target's bright points stand out of their host surface: their median intensity lies at
#: least this many robust sigmas (1.4826 MAD of the host's intensities) above the host's median.
#: Measured on the small simulated mission: 9 to 34 on the real discs, 0.7 to 3.8 on a road
#: with no target (its own intensity varies by 5 %, so a few of its points are always "bright")
CONTRAST = 6.0
#: the disc explains the points better than no target at all: the likelihood-ratio statistic G
#: of "bright" against "inside the located disc" (2 x 2 table, chi-square with one degree of
#: freedom under "no target") exceeds this ...
EVIDENCE = 25.0
#: ... and most points inside the located disc are bright (a disc hidden under dirt is not)
INSIDE_BRIGHT = 0.6
SECTORS = 8  #: a target counts as fully scanned if its host surface shows on every side ...
LOOK_GAP = 1.0  #: [s]
RING = 0.35  #: ... within this distance of the disc's edge [m]
#: how sharply a point's brightness tells inside the disc from outside: its in-plane noise and
#: the beam footprint [m]
EDGE_SIGMA = 0.005
COARSE_STEP, FINE_STEP = 0.005, 0.002  #: grids of candidate target centres [m]


@dataclass
class NearControl:
    """Lidar points of one file around one control point (for :mod:`mmsqa.planes.control`)."""

    xyz: list = field(default_factory=list)  #: local [m]
    t: list = field(default_factory=list)  #: [s]
    r: list = field(default_factory=list)  #: scanner vectors [m]
    intensity: list = field(default_factory=list)
    index: list = field(default_factory=list)

    def arrays(self) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        if not self.xyz:
            z = np.zeros((0, 3))
            return z, np.zeros(0), z, np.zeros(0), np.zeros(0, np.int64)
        return (
            np.concatenate(self.xyz),
            np.concatenate(self.t),
            np.concatenate(self.r),
            np.concatenate(self.intensity),
            np.concatenate(self.index),
        )


def gather_near(
    near: dict[int, NearControl],
    tree: Any,
    reach: float,
    local: NDArray,
    t: NDArray,
    r: NDArray | Callable[[NDArray[np.int64]], NDArray],
    intensity: NDArray,
    index: NDArray,
) -> None:
    """Add the points of one chunk within ``reach`` [m] of a control point (``tree``: a cKDTree
    of the control in the local frame) to ``near``, by control point. ``r``: the scanner
    vectors of the chunk's points, or a function that gives those of the points at the
    indices it is handed (the few near control)."""
    candidates = _near_control(np.asarray(tree.data), reach, local)
    dist, which = tree.query(local[candidates], distance_upper_bound=reach)
    found = np.isfinite(dist)
    hit, which = candidates[found], which[found]
    for c in np.unique(which):
        sel = hit[which == c]
        nc = near.setdefault(int(c), NearControl())
        nc.xyz.append(local[sel])
        nc.t.append(t[sel])
        nc.r.append(r(sel) if callable(r) else r[sel])
        nc.intensity.append(np.asarray(intensity[sel], np.float64))
        nc.index.append(index[sel])


def _near_control(control: NDArray, reach: float, local: NDArray) -> NDArray[np.int64]:
    """The indices of the points ``local`` in the squares of side ``reach`` around a control
    point's (its own and the eight beside it): all that can lie within ``reach`` of one, found
    on a grid over the chunk before the tree is asked about the few (a chunk holds a million
    points, a control point's reach a few hundred)."""
    from ..compiled.cells import near_squares

    if len(local) == 0 or len(control) == 0:
        return np.zeros(0, np.int64)
    near, gridded = near_squares(
        np.asarray(local, np.float64), np.asarray(control, np.float64), float(reach)
    )
    return near if gridded else np.arange(len(local))  # scattered points: the tree alone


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
    from ..compiled.ransac import best_plane_try, choose_triples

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


def _surrounded(dark: NDArray, normal: NDArray, radius: float) -> int:
    """On how many of ``SECTORS`` sides around a target's centre the host surface was scanned
    just outside the disc. A target at the edge of the scanned strip, or half hidden, shows only
    part of its disc, and the centroid of its bright points is then off by up to its radius."""
    u, v = plane_basis(normal)
    a, b = dark @ u, dark @ v
    ring = np.hypot(a, b) < radius + RING
    sector = np.floor((np.arctan2(b[ring], a[ring]) + np.pi) / (2 * np.pi) * SECTORS).astype(int)
    return int(np.unique(np.clip(sector, 0, SECTORS - 1)).size)


def _posterior(
    loglik: NDArray, cells: NDArray, step: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The mean and covariance of a target's centre from the log-likelihood over candidate
    centres ``cells``, and the box of the finer grid that follows (5 sigma, or 4 steps)."""
    w = np.exp(loglik - loglik.max())
    w /= w.sum()
    c = w @ cells
    cov = (cells - c).T @ ((cells - c) * w[:, None])
    reach = np.maximum(5.0 * np.sqrt(np.diag(cov)), 4.0 * step)
    return c, cov, c - reach, c + reach


def _disc_centre(
    bright: NDArray, dark: NDArray, start: NDArray, normal: NDArray, radius: float
) -> tuple[NDArray, NDArray]:
    """The centre of a disc of known ``radius`` in the plane through ``start``, and its 2x2
    covariance in the plane's (u, v) basis.

    Every bright point says the centre lies within ``radius`` of it, every dark point near the
    disc that it lies further away; each to within ``EDGE_SIGMA``. The centre is the mean of that
    likelihood over a grid of candidate centres, its covariance the spread. With the few points a
    mobile scanner puts on a disc (7 to 30), this cuts the error of a circle fitted to the edge
    by a third (24/12/21 to 16/10/15 mm RMS E/N/U over 98 simulated looks) and gives every look
    its own precision (the errors divided by it have an RMS of 0.9 to 1.06). A coarse grid over the whole disc finds the likely region, a fine one resolves
    it."""
    u, v = plane_basis(normal)
    basis = np.column_stack([u, v])
    b2, d2 = (bright - start) @ basis, (dark - start) @ basis
    d2 = d2[np.hypot(*d2.T) < 1.6 * radius + 0.05]  # further ones cannot touch a candidate's edge
    lo, hi = np.full(2, -0.6 * radius), np.full(2, 0.6 * radius)
    for step in (COARSE_STEP, FINE_STEP):
        axes = [np.arange(a, b + 0.5 * step, step) for a, b in zip(lo, hi, strict=True)]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
        c, cov, lo, hi = _posterior(_disc_loglik(b2, d2, cells, radius), cells, step)
    return start + basis @ c, cov


def _disc_loglik(bright: NDArray, dark: NDArray, cells: NDArray, radius: float) -> NDArray:
    """The log-likelihood of every candidate centre ``cells`` (M, 2) of a disc of ``radius``
    from the ``bright`` points inside it and the ``dark`` ones outside (P, 2), in the plane
    (compiled: :mod:`mmsqa.compiled.likelihood`, the numpy steps' numbers)."""
    from ..compiled.likelihood import disc_loglik, log_ndtr_address

    if address := log_ndtr_address():
        return disc_loglik(
            address, _rows(bright), _rows(dark), _rows(cells), float(radius), EDGE_SIGMA
        )
    inside = log_ndtr((radius - _distances(bright, cells)) / EDGE_SIGMA)
    outside = log_ndtr((_distances(dark, cells) - radius) / EDGE_SIGMA)
    return _added(inside, outside, len(cells))


def _square_loglik(
    bright: NDArray, dark: NDArray, cells: NDArray, half: float, angle: float
) -> NDArray:
    """As :func:`_disc_loglik` for a square of half side ``half`` turned by ``angle`` [rad]."""
    from ..compiled.likelihood import log_ndtr_address, square_loglik

    if address := log_ndtr_address():
        return square_loglik(
            address,
            _rows(bright),
            _rows(dark),
            _rows(cells),
            float(half),
            float(np.cos(angle)),
            float(np.sin(angle)),
            EDGE_SIGMA,
        )
    inside = log_ndtr(_square_margin(bright, cells, half, angle) / EDGE_SIGMA)
    outside = log_ndtr(-_square_margin(dark, cells, half, angle) / EDGE_SIGMA)
    return _added(inside, outside, len(cells))


def _rows(a: NDArray) -> NDArray[np.float64]:
    return np.ascontiguousarray(a, np.float64)


def _distances(points: NDArray, cells: NDArray) -> NDArray:
    """(P, M) distances of the points (P, 2) from every candidate centre (M, 2) [m]."""
    return np.hypot(points[:, None, 0] - cells[None, :, 0], points[:, None, 1] - cells[None, :, 1])


def _added(inside: NDArray, outside: NDArray, m: int) -> NDArray:
    """The log-likelihood over the candidates: the points' terms (rows) added one by one, in
    the points' order (the terms are worked out for all points at once; the sum keeps its
    order, and so its last bits)."""
    loglik = np.zeros(m)
    for row in inside:
        loglik += row
    for row in outside:
        loglik += row
    return loglik


def _square_margin(p: NDArray, cells: NDArray, half: float, angle: float) -> NDArray:
    """How far inside a square of half side ``half`` turned by ``angle`` [rad] in the plane the
    points ``p`` (P, 2) lie, for every candidate centre ``cells`` (M, 2) [m]: (P, M); negative
    outside."""
    ca, sa = np.cos(angle), np.sin(angle)
    dx, dy = p[:, None, 0] - cells[None, :, 0], p[:, None, 1] - cells[None, :, 1]
    a, b = dx * ca + dy * sa, -dx * sa + dy * ca
    return half - np.maximum(np.abs(a), np.abs(b))


def _square_centre(
    bright: NDArray, dark: NDArray, start: NDArray, normal: NDArray, side: float
) -> tuple[NDArray, NDArray, float]:
    """The centre of a square of known ``side`` (and unknown turn in its plane) through
    ``start``, its 2x2 covariance in the plane's (u, v) basis, and its turn [rad]: as
    :func:`_disc_centre`, each bright point inside the square and each dark one outside to
    within ``EDGE_SIGMA``, over candidate centres and turns (every 5 degrees of the 90 a
    square repeats over, then every degree around the likeliest); the centre's mean and spread
    are taken at the likeliest turn."""
    u, v = plane_basis(normal)
    basis = np.column_stack([u, v])
    half = 0.5 * side
    b2, d2 = (bright - start) @ basis, (dark - start) @ basis
    d2 = d2[np.hypot(*d2.T) < 1.6 * half * np.sqrt(2.0) + 0.05]
    lo, hi = np.full(2, -0.6 * half), np.full(2, 0.6 * half)
    angles = np.radians(np.arange(0.0, 90.0, 5.0))
    for step, spacing in ((COARSE_STEP, 5.0), (FINE_STEP, 1.0)):
        axes = [np.arange(a, b + 0.5 * step, step) for a, b in zip(lo, hi, strict=True)]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
        best: tuple[float, float, NDArray] | None = None
        for angle in angles:
            loglik = _square_loglik(b2, d2, cells, half, angle)
            if best is None or loglik.max() > best[0]:
                best = (float(loglik.max()), float(angle), loglik)
        assert best is not None
        _, turn, loglik = best
        c, cov, lo, hi = _posterior(loglik, cells, step)
        angles = turn + np.radians(np.arange(-spacing + 1.0, spacing, 1.0))
    return start + basis @ c, cov, turn


def _contrast(bright: NDArray, host: NDArray) -> float:
    """How far the bright points' median intensity lies above the host's, in robust sigmas of
    the host's intensity (at least one intensity unit)."""
    med = float(np.median(host))
    spread = max(1.4826 * float(np.median(np.abs(host - med))), 1.0)
    return (float(np.median(bright)) - med) / spread


def _disc_evidence(
    rel: NDArray,
    bright: NDArray[np.bool_],
    normal: NDArray,
    radius: float,
    square: float | None = None,
) -> tuple[float, float]:
    """Does a disc of ``radius`` at the located centre (a square of half side ``radius`` turned
    by ``square`` [rad], if given) explain which points are bright? The points ``rel``
    (relative to the centre) are classed inside or outside the target (in the plane); the
    likelihood-ratio statistic G = 2 sum O ln(O / E) of the 2 x 2 table of inside against
    bright tests "brightness has nothing to do with the target" (no target). Returns G and the
    share of the points inside the target that are bright."""
    u, v = plane_basis(normal)
    if square is None:
        inside = np.hypot(rel @ u, rel @ v) <= radius
    else:
        rel2 = -np.column_stack([rel @ u, rel @ v])
        inside = _square_margin(np.zeros((1, 2)), rel2, radius, square)[0] >= 0
    table = np.array(
        [
            [np.sum(inside & bright), np.sum(inside & ~bright)],
            [np.sum(~inside & bright), np.sum(~inside & ~bright)],
        ],
        dtype=np.float64,
    )
    expected = (
        table.sum(axis=1, keepdims=True) * table.sum(axis=0, keepdims=True) / max(table.sum(), 1.0)
    )
    seen = table > 0
    g = 2.0 * float(np.sum(table[seen] * np.log(table[seen] / expected[seen])))
    share = float(table[0, 0] / max(table[0].sum(), 1.0))
    return g, share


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
