"""Planar patches per sensor and pass: tile by tile, chunk by chunk, in bounded memory.

Within a tile the points are binned into cubic cells of ``cell_size``. A cell whose points are
planar (thin: RMS off the fitted plane below ``cell_thickness``; spread in two directions, not a
line) is a planar cell. Planar cells grow into regions over their 26-neighbours while the cell's
normal stays within ``max_angle`` of the region's normal and its centroid within
``region_distance`` of the region's plane; the region's plane is refitted from all its points as
it grows. A region with enough points and cells becomes a patch. Vegetation (volume scatter),
poles (lines), cars (curved) and cell-sized clutter never form planar regions of that size.

Each patch keeps sufficient statistics (point count, sums and second moments) to refit its
plane, the centroids of its cells (its footprint) and an evenly-timed sample of its points with
their scanner-frame vectors for the adjustment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..compiled.cells import binned_sums, cell_keys, grouped_order
from ..compiled.eigen import symmetric_eigh
from ..compiled.regions import finish_regions, grow_regions
from ..core.cellgrid import column_min, occupied
from .fit import PlaneFit, fit_plane
from .settings import PlanesConfig

__all__ = [
    "Patch",
    "extract_patches",
    "Tile",
    "CellThickness",
    "CellMoments",
    "cell_moments",
]

#: the points of one tile: local (N, 3) [m], times (N,) [s], scanner vectors (N, 3) [m] and
#: their indices in the file (N,)
Tile = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]


@dataclass(eq=False)  # a patch is itself: compared by identity
class Patch:
    """A planar region found in one file (one pass of one sensor)."""

    #: index of its file in the mission's list where it is extracted; after the planes stage's
    #: scan, of its source (one pass of one sensor in a file: ``TiePlanesResult.files``)
    file: int
    n: int
    s: NDArray[np.float64]  #: (3,) sum of points [m]
    ss: NDArray[np.float64]  #: (3, 3) sum of outer products [m^2]
    cells: NDArray[np.float64]  #: (k, 3) centroids of its cells [m]
    t_min: float
    t_max: float
    #: samples for the adjustment: (m, 3) local [m], (m,) time [s], (m, 3) scanner vector [m],
    #: (m,) index of the point among its sensor's points in its file
    sample_xyz: NDArray[np.float64] = field(repr=False)
    sample_t: NDArray[np.float64] = field(repr=False)
    sample_r: NDArray[np.float64] = field(repr=False)
    sample_index: NDArray[np.int64] = field(repr=False)

    @cached_property
    def plane(self) -> PlaneFit:
        """The plane of its sums (fitted once: matching and selection ask for it often)."""
        return fit_plane(self.n, self.s, self.ss)

    cell_area: float = 1.0  #: area of one cell face [m^2]
    #: where the samples (all but their times) are in its file's sample store while they are not
    #: held here (:func:`store_samples`)
    stored: tuple[int, int] | None = None

    @property
    def area(self) -> float:
        """Approximate area [m^2]: the number of its cells times a cell face."""
        return float(len(self.cells)) * self.cell_area


def _cell_stats(
    xyz: NDArray, origin: NDArray, inv: NDArray, m: int
) -> tuple[NDArray, NDArray, NDArray]:
    """Count, sums and sums of outer products (m, 3, 3) of the points ``xyz - origin`` per
    cell (compiled: :func:`mmsqa.compiled.cells.binned_sums`)."""

    cnt, s, six = binned_sums(inv, m, xyz, origin)
    ss = np.empty((m, 3, 3))
    for k, (a, b) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
        ss[:, a, b] = ss[:, b, a] = six[:, k]
    return cnt, s, ss


class CellMoments(NamedTuple):
    """Points binned into cubic cells: every cell's sums, and the plane of those with enough
    points (``ok``): centroid, eigenvalues ``w`` (ascending) and eigenvectors ``v`` of the
    covariance, RMS about the plane, and whether it spreads in two directions (no line)."""

    origin: NDArray[np.float64]  #: (3,) corner of the cell grid [m]
    dims: NDArray[np.int64]  #: (3,) grid size, padded by one cell on each side
    ukeys: NDArray[np.int64]  #: (m,) flat keys of the occupied cells
    inv: NDArray[np.int64]  #: (N,) every point's cell
    cnt: NDArray[np.float64]  #: (m,) points per cell
    s: NDArray[np.float64]  #: (m, 3) sums of the points, relative to origin
    ss: NDArray[np.float64]  #: (m, 3, 3) sums of outer products
    ok: NDArray[np.bool_]  #: (m,) cells with min_points or more
    centroid: NDArray[np.float64]  #: (k, 3) of the ok cells, relative to origin
    w: NDArray[np.float64]  #: (k, 3)
    v: NDArray[np.float64]  #: (k, 3, 3)
    rms: NDArray[np.float64]  #: (k,) RMS of the points about the cell's plane [m]
    spread: NDArray[np.bool_]  #: (k,) spread in two directions: more than 0.15 cell sizes


def cell_moments(xyz: NDArray[np.float64], size: float, min_points: int) -> CellMoments:
    """Bin ``xyz`` (N, 3) [m] into cells of ``size`` and fit each cell's plane."""
    origin = column_min(xyz)
    flat, dims = cell_keys(xyz, origin, size)  # compiled, the same keys as numpy's steps gave
    ukeys, inv = occupied(flat, int(dims.prod()))
    m = ukeys.size
    cnt, s, ss = _cell_stats(xyz, origin, inv, m)
    ok = cnt >= min_points
    c = s[ok] / cnt[ok, None]
    cov = ss[ok] / cnt[ok, None, None] - c[:, :, None] * c[:, None, :]
    # Jacobi rotations, compiled (a third of LAPACK's time for 3 x 3 matrices; the eigenvalues
    # to 1e-16 of the largest, the normals to 1e-15, either way round: they are used up to sign)
    w, v = symmetric_eigh(cov)
    spread = np.sqrt(np.maximum(w[:, 1], 0)) > 0.15 * size  # spread in two directions: no line
    rms = np.sqrt(np.maximum(w[:, 0], 0))
    return CellMoments(origin, dims, ukeys, inv, cnt, s, ss, ok, c, w, v, rms, spread)


def extract_patches(
    file_index: int,
    xyz: NDArray[np.float64],
    t: NDArray[np.float64],
    r: NDArray[np.float64],
    index: NDArray[np.int64],
    cfg: PlanesConfig,
    thickness: CellThickness | None = None,
) -> list[Patch]:
    """Planar patches among the points of one tile of one file; ``thickness`` counts how thick
    the tile's cells are (what a stage that finds nothing reports)."""
    if len(xyz) < cfg.min_points:
        return []
    size = cfg.cell_size
    cm = cell_moments(xyz, size, cfg.min_cell_points)
    origin, dims, ukeys, inv, cnt, s, ss = cm.origin, cm.dims, cm.ukeys, cm.inv, cm.cnt, cm.s, cm.ss
    ok, c, w, v, spread = cm.ok, cm.centroid, cm.w, cm.v, cm.spread
    m = ukeys.size
    if thickness is not None:
        thickness.add(cm.rms[spread])
    planar = (cm.rms < cfg.cell_thickness) & spread
    cells = np.flatnonzero(ok)[planar]
    if cells.size == 0:
        return []
    normals = np.ascontiguousarray(v[planar][:, :, 0])
    centroid = c[planar]
    order = np.argsort(w[planar][:, 0])  # grow from the thinnest cells
    first_nbr, nbrs = _planar_neighbours(ukeys[cells], dims)
    cos_max = np.cos(np.radians(cfg.max_angle))
    # the growing loop, compiled (mmsqa.compiled.regions: the same decisions, number by number)
    region, joined, starts = grow_regions(
        order, first_nbr, nbrs, normals, centroid, cells, cnt, s, ss, cos_max, cfg.region_distance
    )
    cell_region = np.full(m, -1)
    cell_region[cells] = region
    # the points region by region, in their order (a stable sort by counting, compiled)
    by_region, first = grouped_order(cell_region[inv], starts.size - 1)
    # each region trimmed, its plane fitted to its points, those close to it kept, their sums
    # and an evenly-timed sample of them: compiled (mmsqa.compiled.regions.finish_regions)
    found, n_pts, sums, outer, t_min, t_max, kept, kept_at, picks, pick_at = finish_regions(
        joined,
        starts,
        cells,
        cnt,
        s,
        ss,
        normals,
        centroid,
        by_region,
        first,
        inv,
        xyz,
        t,
        cfg.min_cells,
        np.cos(np.radians(cfg.max_angle / 3.0)),
        0.5 * cfg.region_distance,
        cfg.min_points,
        cfg.max_thickness,
        cfg.samples_per_patch,
    )
    patches = []
    for i in range(found.size):
        pick = picks[pick_at[i] : pick_at[i + 1]]
        patches.append(
            Patch(
                file=file_index,
                n=int(n_pts[i]),
                s=sums[i].copy(),
                ss=outer[i].copy(),
                cells=centroid[kept[kept_at[i] : kept_at[i + 1]]] + origin,
                t_min=float(t_min[i]),
                t_max=float(t_max[i]),
                sample_xyz=xyz[pick],
                sample_t=t[pick],
                sample_r=r[pick],
                sample_index=index[pick],
                cell_area=size * size,
            )
        )
    return patches


def _planar_neighbours(
    keys: NDArray[np.int64], dims: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The planar cells among the 26 neighbours of each planar cell (``keys``: their flat keys,
    ascending, on a grid of ``dims`` padded by one cell), in the order of the offsets
    (dx, dy, dz) from (-1, -1, -1) to (1, 1, 1): cell ``i``'s are
    ``nbrs[first[i]:first[i + 1]]``. Found for all cells at once, not by a lookup per
    neighbour in the growing loop."""
    offsets = np.array(
        [
            dx * dims[1] * dims[2] + dy * dims[2] + dz
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            for dz in (-1, 0, 1)
            if dx or dy or dz
        ],
        np.int64,
    )
    wanted = keys[:, None] + offsets[None, :]
    at = np.minimum(np.searchsorted(keys, wanted), keys.size - 1)
    found = keys[at] == wanted
    first = np.concatenate([[0], np.cumsum(found.sum(axis=1))])
    return first, at[found]  # row-major: each cell's in offset order


#: bin edges of :class:`CellThickness` [m]
THICKNESS_BINS = np.geomspace(1e-4, 1.0, 81)


@dataclass
class CellThickness:
    """How thick the cells of a file are: a histogram of the RMS of their points about their
    plane [m] (cells spread in two directions), in logarithmic bins from 0.1 mm to 1 m; added
    up over tiles and files, its quantiles say what the data hold against ``cell_thickness``."""

    counts: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(len(THICKNESS_BINS) + 1, np.int64)
    )

    def add(self, rms: NDArray[np.float64]) -> None:
        self.counts += np.bincount(np.searchsorted(THICKNESS_BINS, rms), minlength=len(self.counts))

    def merged(self, other: CellThickness) -> CellThickness:
        return CellThickness(self.counts + other.counts)

    @property
    def cells(self) -> int:
        return int(self.counts.sum())

    def quantile(self, q: float) -> float:
        """The thickness [m] below which a share ``q`` of the cells lie (the bin's upper edge)."""
        if self.cells == 0:
            return float("nan")
        k = int(np.searchsorted(np.cumsum(self.counts), q * self.cells))
        return float(THICKNESS_BINS[min(k, len(THICKNESS_BINS) - 1)])
