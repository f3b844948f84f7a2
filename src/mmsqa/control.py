"""Control in the lidar data (section 3.2 of the paper): the lidar plane around each control point
on a planar surface, and the centre of each target, in every pass and sensor that sees them.

* A **point on a plane**: the lidar points within ``control_radius`` of the surveyed point; the
  plane with the most points within 1.5 cm (a small RANSAC, then a least-squares refit of its
  inliers) is the lidar plane around it. Its offset from the surveyed point is the separation
  that the adjustment removes and the report shows.
* A **target**: the lidar points within ``target_radius``; the host plane as above, then the bright
  points on it (intensity above the midpoint between the host's median and the brightest points):
  their centroid, on the plane, is the target's centre, scanned at their mean time.

A control point is *seen* by a file when at least ``control_min_points`` points (targets: 5
bright points) support the fit and the fit is thinner than 1.5 cm; otherwise it is *seen badly*
and reported, as are control points that no file sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .config import PlanesConfig
from .planes.extract import FileScan, PlaneFit, fit_plane

__all__ = ["ControlObservation", "locate_control", "fit_plane_robust"]

INLIER = 0.015  #: [m]
MIN_BRIGHT = 5


@dataclass
class ControlObservation:
    """One control point as one file (pass and sensor) sees it."""

    control: int  #: index into the mission's control set
    file: int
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


def fit_plane_robust(
    xyz: NDArray[np.float64], seed: int = 0, tries: int = 60
) -> tuple[PlaneFit, NDArray[np.bool_]]:
    """The plane with the most points within ``INLIER``, refitted to them; and the inlier mask."""
    rng = np.random.default_rng(seed)
    best = np.zeros(len(xyz), bool)
    for _ in range(tries):
        a, b, c = xyz[rng.choice(len(xyz), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-6:
            continue
        inl = np.abs((xyz - a) @ (n / norm)) < INLIER
        if inl.sum() > best.sum():
            best = inl
    for _ in range(2):  # refine on the inliers
        pts = xyz[best]
        fit = fit_plane(len(pts), pts.sum(0), pts.T @ pts)
        best = np.abs((xyz - fit.centroid) @ fit.normal) < INLIER
    pts = xyz[best]
    return fit_plane(len(pts), pts.sum(0), pts.T @ pts), best


def _spread(t: NDArray, k: int) -> NDArray[np.int64]:
    order = np.argsort(t, kind="stable")
    return order[np.linspace(0, len(order) - 1, min(k, len(order))).astype(np.int64)]


def _observe(
    c: int, kind: str, surveyed: NDArray, scan: FileScan, cfg: PlanesConfig
) -> ControlObservation | None:
    nc = scan.near_control.get(c)
    if nc is None:
        return None
    xyz, t, r, intensity, _ = nc.arrays()
    radius = cfg.control_radius if kind == "plane" else cfg.target_radius
    near = np.linalg.norm(xyz - surveyed, axis=1) <= radius
    xyz, t, r, intensity = xyz[near], t[near], r[near], intensity[near]
    empty = dict(points=int(near.sum()), thickness=np.nan, normal=np.full(3, np.nan), centroid=np.full(3, np.nan),
                 separation=np.full(3, np.nan), time=float(t.mean()) if t.size else np.nan)  # fmt: skip
    if len(xyz) < max(cfg.control_min_points, 3):
        return ControlObservation(
            c, scan.file, kind, False, f"only {len(xyz)} lidar points around it", **empty
        )
    fit, inl = fit_plane_robust(xyz, seed=c)
    n_in = int(inl.sum())
    if n_in < cfg.control_min_points or fit.thickness > INLIER:
        return ControlObservation(c, scan.file, kind, False, f"no clear plane ({n_in} points, RMS "
                                  f"{fit.thickness * 1000:.1f} mm)", **empty)  # fmt: skip
    if kind == "plane":
        dist = float(fit.normal @ (surveyed - fit.centroid))
        pick = np.flatnonzero(inl)[_spread(t[inl], cfg.samples_per_patch)]
        return ControlObservation(c, scan.file, kind, True, "", n_in, fit.thickness, fit.normal, fit.centroid,
                                  -dist * fit.normal, float(t[inl].mean()), xyz[pick], t[pick], r[pick])  # fmt: skip
    host = intensity[inl]
    level = 0.5 * (np.median(host) + np.percentile(host, 98))
    bright = inl & (intensity > level)
    if bright.sum() < MIN_BRIGHT or np.median(host) >= level:
        return ControlObservation(c, scan.file, kind, False, f"no bright target found ({int(bright.sum())} bright points)",
                                  **{**empty, "points": n_in})  # fmt: skip
    centre = xyz[bright].mean(axis=0)
    centre -= fit.normal * (fit.normal @ (centre - fit.centroid))  # onto the plane
    pick = np.flatnonzero(bright)[_spread(t[bright], cfg.samples_per_patch)]
    return ControlObservation(c, scan.file, kind, True, "", int(bright.sum()), fit.thickness, fit.normal, centre,
                              centre - surveyed, float(t[bright].mean()), xyz[pick], t[pick], r[pick])  # fmt: skip


def locate_control(
    control_local: NDArray[np.float64], kinds: list[str], scans: list[FileScan], cfg: PlanesConfig
) -> list[ControlObservation]:
    """Every control point in every file that has lidar points around it."""
    out = []
    for c, (surveyed, kind) in enumerate(zip(control_local, kinds, strict=True)):
        for scan in scans:
            obs = _observe(c, kind, surveyed, scan, cfg)
            if obs is not None:
                out.append(obs)
    return out
