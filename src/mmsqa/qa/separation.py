"""Swath separation: how far the passes (and the sensors) lie apart on smooth surfaces.

The relative accuracy a contract asks for is measured where two passes see the same smooth
surface, cell by cell (the USGS Lidar Base Specification's swath-separation images; mobile data
need finer bands, and facades as well as the ground):

* The points of every file are binned into cubic cells of ``[separation] cell`` metres in the
  files' CRS, easting, northing and height converted to metres (the CRS must be projected: a
  separation is a length; a conformal projection scales it by its scale factor, 1e-4 of
  centimetres). Per file and cell the count, sums and sums of outer products are accumulated
  chunk by chunk (no file is held whole), relative to the cell's corner for precision.
* A cell of a file is **smooth** where it has ``min_points`` points that spread in two
  directions (no scan line) and lie within ``max_rms`` of their plane (the planarity mask that
  keeps vegetation, edges and corners out); its plane takes the points of its two neighbours
  along the normal too, so that a surface on a cell boundary is not cut in its noise.
* Where two files of different passes (a *pass pair*), or two sensors of one pass (a *sensor
  pair*), are both smooth in a cell and their normals agree within ``max_angle``, the
  **separation** is the second file's centroid minus the first's along their mean normal,
  which points up for the ground and towards +east (else +north) for a facade: a signed
  length [m] whose in-plane part (other scan patterns) is projected out. A normal within
  ``ground_angle`` of vertical is **ground** (its separation is the height difference whose RMS
  over the cells is the USGS RMSDz), within ``ground_angle`` of horizontal a **facade**; cells
  in between (ramps, roofs) count for neither.
* The images (GeoTIFF in the project CRS, float32 metres, nodata ``NODATA`` as the USGS asks)
  hold per map pixel the largest absolute separation over every pair and cell in its column:
  the worst a user would see there.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..project.settings import SeparationConfig

__all__ = [
    "FileCells",
    "GridFrame",
    "PairStats",
    "SeparationImages",
    "SeparationResult",
    "file_cells",
    "grid_frame",
    "separations",
    "NODATA",
    "CLASSES",
]

log = logging.getLogger(__name__)

NODATA = -999999.0  #: the GeoTIFFs' nodata (the USGS Lidar Base Specification's)
CLASSES = ("ground", "facade")
BITS = 21  #: bits per axis of a cell key: 2 million cells along each axis
MAX_PIXELS = 25_000_000  #: larger images are coarsened by whole cells
PAD = 2.0  #: [m] the grid reaches this far beyond the files' extent
FOOTPRINT_CELL = 5.0  #: [m] the map cells a pass's footprint (for its density) is counted in
_PACK = np.int64(1 << BITS)


@dataclass(frozen=True)
class GridFrame:
    """The cell grid all files share: its corner and cell in metres, and the CRS units."""

    origin: NDArray[np.float64]  #: (3,) corner [m]: easting, northing, height
    cell: float  #: [m]
    xy_to_metre: float  #: one horizontal CRS unit in metres
    z_to_metre: float  #: one height unit in metres
    size: NDArray[np.int64]  #: (3,) cells along each axis
    unit: str = "metre"  #: the CRS's horizontal unit

    def keys(self, xyz_m: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Each point's cell key and its position relative to the cell's corner [m]."""
        from ..compiled.cells import grid_keys

        # floor((x - origin) / cell), clipped to the grid; x - origin - ijk cell (compiled)
        xyz = np.ascontiguousarray(xyz_m, np.float64)
        return grid_keys(xyz, self.origin, self.cell, self.size, int(_PACK))


def grid_frame(
    mins: NDArray[np.float64],
    maxs: NDArray[np.float64],
    cfg: SeparationConfig,
    crs: Any,
    z_to_metre: float,
) -> GridFrame:
    """The grid over the files' extent (``mins``, ``maxs`` in CRS units), for the projected
    pyproj ``crs``; a ValueError where the CRS is not projected or the extent too large."""
    if not crs.is_projected:
        raise ValueError(f"the point CRS ({crs.name}) is not projected: a separation is a length")
    units = [a for a in crs.axis_info[:2] if a.unit_conversion_factor]
    xy = float(units[0].unit_conversion_factor) if units else 1.0
    scale = np.array([xy, xy, z_to_metre])
    # padded: corrected points may lie decimetres beyond the files' extent
    origin = np.floor((mins * scale - PAD) / cfg.cell) * cfg.cell
    size = np.ceil((maxs * scale + PAD - origin) / cfg.cell).astype(np.int64) + 1
    if np.any(size >= 1 << BITS):
        raise ValueError(
            f"the files span {size * cfg.cell} m: more than {1 << BITS} cells of {cfg.cell} m"
        )
    return GridFrame(
        origin, cfg.cell, xy, z_to_metre, size, units[0].unit_name if units else "metre"
    )


class _Sums:
    """Per occupied cell: count, sums and sums of outer products (xx, xy, xz, yy, yz, zz) of the
    points relative to the cell's corner, added chunk by chunk: a chunk's points are summed per
    cell on their own, in their order, and then added to what the chunks before gave (old +
    part: the numbers of merging the chunks' sums by sorting their keys). The cells are found by
    a hash table kept from chunk to chunk (:func:`mmsqa.compiled.cells.chunk_cells`); ``keys``,
    ``cnt``, ``s`` and ``ss`` give them sorted by key; :meth:`close` lets the table go."""

    START = 16384  #: room for this many cells (and a chunk's cells) at first, doubled as they come

    def __init__(self) -> None:
        self._m = 0  # cells so far
        self._chunks = 0
        self._sorted: tuple[NDArray[Any], ...] | None = None
        self._closed = False
        self._ids = np.zeros(0, np.int64)  # each cell's key
        self._stamp = np.zeros(0, np.int32)  # the chunk that last touched it
        self._local = np.zeros(0, np.int32)  # its index among that chunk's cells
        self._cnt, self._s, self._ss = np.zeros(0), np.zeros((0, 3)), np.zeros((0, 6))
        self._room(self.START)
        # a chunk's cells (their ids) and their sums, by that index
        self._touched, self._pc = np.zeros(self.START, np.int32), np.zeros(self.START)
        self._ps, self._pss = np.zeros((self.START, 3)), np.zeros((self.START, 6))

    def _room(self, size: int) -> None:
        """Room for ``size`` cells (the first ``_m`` kept), and the hash table rebuilt."""
        from ..compiled.cells import rehash

        m = self._m
        self._ids, self._stamp = _grown(self._ids, size, m, 0), _grown(self._stamp, size, m, -1)
        self._local, self._cnt = _grown(self._local, size, m, 0), _grown(self._cnt, size, m, 0.0)
        self._s, self._ss = _grown(self._s, size, m, 0.0), _grown(self._ss, size, m, 0.0)
        self._table = np.full(2 * size, -1, np.int64)  # at most half full
        rehash(self._ids, m, self._table)

    def add(self, keys: NDArray[np.int64], rel: NDArray[np.float64]) -> None:
        from ..compiled.cells import add_parts, chunk_cells

        assert not self._closed, "the sums were closed: no chunk adds to them"
        keys, rel = np.ascontiguousarray(keys, np.int64), np.ascontiguousarray(rel)
        chunk, self._chunks = self._chunks, self._chunks + 1
        t, done = 0, 0
        while True:  # the chunk's own sums per cell, in one pass (compiled)
            t, self._m, done = chunk_cells(
                keys,
                rel,
                done,
                t,
                self._table,
                self._ids,
                self._m,
                self._stamp,
                self._local,
                self._touched,
                chunk,
                self._pc,
                self._ps,
                self._pss,
            )
            if done == keys.size:
                break
            if self._m == self._ids.size:
                self._room(2 * self._ids.size)
            if t == self._pc.size:  # the chunk's cells so far kept
                size = 2 * t
                self._touched, self._pc = (
                    _grown(self._touched, size, t, 0),
                    _grown(self._pc, size, t, 0.0),
                )
                self._ps, self._pss = (
                    _grown(self._ps, size, t, 0.0),
                    _grown(self._pss, size, t, 0.0),
                )
        add_parts(self._touched, t, self._pc, self._ps, self._pss, self._cnt, self._s, self._ss)
        self._sorted = None

    def close(self) -> None:
        """No more chunks: the sums sorted by key kept, the hash table and its arrays let go."""
        self._by_key()
        self._closed = True
        for name in (
            "_ids",
            "_stamp",
            "_local",
            "_cnt",
            "_s",
            "_ss",
            "_touched",
            "_pc",
            "_ps",
            "_pss",
            "_table",
        ):
            setattr(self, name, getattr(self, name)[:0].copy())

    def _by_key(self) -> tuple[NDArray[Any], ...]:
        if self._sorted is None:
            m = self._m
            order = np.argsort(self._ids[:m])
            self._sorted = tuple(
                np.take(a[:m], order, axis=0) for a in (self._ids, self._cnt, self._s, self._ss)
            )
        return self._sorted

    @property
    def keys(self) -> NDArray[np.int64]:
        return self._by_key()[0]

    @property
    def cnt(self) -> NDArray[np.float64]:
        return self._by_key()[1]

    @property
    def s(self) -> NDArray[np.float64]:
        return self._by_key()[2]

    @property
    def ss(self) -> NDArray[np.float64]:
        return self._by_key()[3]


def _grown(old: NDArray[Any], size: int, keep: int, fill: float) -> NDArray[Any]:
    """``old`` with room for ``size`` rows, its first ``keep`` rows kept, the rest ``fill``."""
    out = np.full((size, *old.shape[1:]), fill, old.dtype)
    out[:keep] = old[:keep]
    return out


_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


@dataclass(frozen=True)
class FileCells:
    """The smooth cells of one file: key, points, centroid (metres from the grid's corner),
    unit normal (up for the ground, towards +east or +north for a facade), RMS about the plane."""

    file: int
    sensor: str
    pass_number: int
    keys: NDArray[np.int64]
    count: NDArray[np.float64]
    centroid: NDArray[np.float64]
    normal: NDArray[np.float64]
    rms: NDArray[np.float64]
    owned: NDArray[np.bool_]  #: the cells that own their surface (:func:`_smooth`)
    points: int  #: every point read
    footprint: float = 0.0  #: [m2] the map cells of about ``FOOTPRINT_CELL`` holding a point

    @property
    def density(self) -> float:
        """Points per square metre of the footprint."""
        return self.points / self.footprint if self.footprint else 0.0


def _fit(
    cnt: NDArray[np.float64], s: NDArray[np.float64], ss: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Centroid (m, 3), eigenvalues (m, 3) ascending and eigenvectors (m, 3, 3) of the sums
    (compiled Jacobi rotations: :mod:`mmsqa.compiled.eigen`, a third of LAPACK's time)."""
    from ..compiled.eigen import symmetric_eigh

    c = s / cnt[:, None]
    second = ss / cnt[:, None]
    cov = np.empty((cnt.size, 3, 3))
    for k, (a, b) in enumerate(_PAIRS):
        cov[:, a, b] = cov[:, b, a] = second[:, k] - c[:, a] * c[:, b]
    w, v = symmetric_eigh(cov)
    return c, w, v


def _smooth(sums: _Sums, frame: GridFrame, cfg: SeparationConfig) -> tuple[NDArray[Any], ...]:
    """The smooth cells: each cell's plane is fitted to its points and those of its two
    neighbours along the grid axis nearest its normal, so that a surface lying on a cell
    boundary is not cut (a cut keeps one side of its noise and moves the centroid by up to the
    noise). A cell *owns* the surface when that centroid lies inside it; a surface is counted
    in the cell that owns it."""
    own = sums.cnt >= 3
    keys, cnt, s, ss = sums.keys[own], sums.cnt[own], sums.s[own], sums.ss[own]
    _, _, v = _fit(cnt, s, ss)
    axis = np.argmax(np.abs(v[:, :, 0]), axis=1)
    step = np.array([_PACK * _PACK, _PACK, 1], np.int64)[axis]
    pc, ps, pss = cnt.copy(), s.copy(), ss.copy()
    for sign in (-1, 1):
        nk = keys + sign * step
        at = np.clip(np.searchsorted(keys, nk), 0, keys.size - 1)
        has = keys[at] == nk
        at, rows = at[has], np.flatnonzero(has)
        # the neighbour's sums moved into this cell's corner frame: p + o, o = sign * cell * e
        o = np.zeros((rows.size, 3))
        o[np.arange(rows.size), axis[rows]] = sign * frame.cell
        n_, s_, ss_ = cnt[at], s[at], ss[at]
        pc[rows] += n_
        ps[rows] += s_ + n_[:, None] * o
        for k, (a, b) in enumerate(_PAIRS):
            pss[rows, k] += (
                ss_[:, k] + s_[:, a] * o[:, b] + o[:, a] * s_[:, b] + n_ * o[:, a] * o[:, b]
            )
    ok = pc >= cfg.min_points
    c, w, v = _fit(pc[ok], ps[ok], pss[ok])
    rms = np.sqrt(np.maximum(w[:, 0], 0.0))
    spread = np.sqrt(np.maximum(w[:, 1], 0.0)) > 0.15 * frame.cell
    good = spread & (rms <= cfg.max_rms)
    normal = v[good, :, 0]
    normal = normal * _orientation(normal)[:, None]
    keys, c = keys[ok][good], c[good]
    along = c[np.arange(c.shape[0]), axis[ok][good]]
    owned = (along >= 0.0) & (along < frame.cell)
    ijk = np.column_stack([keys // (_PACK * _PACK), (keys // _PACK) % _PACK, keys % _PACK])
    return keys, pc[ok][good], c + ijk * frame.cell, normal, rms[good], owned


def _orientation(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """+1 or -1 per normal: up where it has an up component of note, else towards +east, else
    +north (a facade facing north or south)."""
    ref = np.where(
        np.abs(normal[:, 2]) > 0.1,
        normal[:, 2],
        np.where(np.abs(normal[:, 0]) > 0.1, normal[:, 0], normal[:, 1]),
    )
    return np.where(ref < 0, -1.0, 1.0)


class CellsPlan(NamedTuple):
    """What a stage that reads the files gathers for the swath separation on the side."""

    frame: GridFrame
    config: SeparationConfig
    #: the LAS dimension that tells passes apart within a file; "": the laser-on intervals
    split: str = ""


class CellSums:
    """The cell sums of one file's points by pass, as its chunks stream by (where it is read:
    the planes stage's scan for the points as delivered, apply for the corrected ones, or
    :func:`file_cells`); :meth:`cells` keeps the smooth ones."""

    def __init__(self, frame: GridFrame) -> None:
        self.frame = frame
        self.sums: dict[int, _Sums] = {}
        self.counts: dict[int, int] = {}
        scale = np.array([frame.xy_to_metre, frame.xy_to_metre, frame.z_to_metre])
        #: CRS units to metres; None: the CRS is in metres already (no copy of every chunk)
        self.scale = None if np.all(scale == 1.0) else scale

    def add(self, xyz: NDArray[np.float64], passes: NDArray[np.int64]) -> None:
        """Points ``xyz`` (N, 3) in CRS units and the pass of each (-1: leave it out)."""
        keys, rel = self.frame.keys(xyz if self.scale is None else xyz * self.scale)
        if passes.size and passes[0] >= 0 and passes.min() == passes.max() == passes[0]:
            # one pass, as most chunks are: no selection (a copy of every key and point)
            self.sums.setdefault(int(passes[0]), _Sums()).add(keys, rel)
            self.counts[int(passes[0])] = self.counts.get(int(passes[0]), 0) + passes.size
            return
        for g in np.unique(passes[passes >= 0]):
            sel = passes == g
            self.sums.setdefault(int(g), _Sums()).add(keys[sel], rel[sel])
            self.counts[int(g)] = self.counts.get(int(g), 0) + int(sel.sum())

    def cells(self, file: int, sensor: str, cfg: SeparationConfig) -> list[FileCells]:
        out = []
        frame = self.frame
        for g in sorted(self.sums):
            self.sums[g].close()  # its hash table let go before the planes are fitted
            # the footprint on a coarser grid: on sparse data every occupied cell holds one point
            col = self.sums[g].keys // _PACK
            step = max(1, round(FOOTPRINT_CELL / frame.cell))
            coarse = (col // _PACK // step) * _PACK + (col % _PACK) // step
            footprint = np.unique(coarse).size * (step * frame.cell) ** 2
            keys, count, centroid, normal, rms, owned = _smooth(self.sums[g], frame, cfg)
            out.append(
                FileCells(
                    file,
                    sensor,
                    g,
                    keys,
                    count,
                    centroid,
                    normal,
                    rms,
                    owned,
                    self.counts[g],
                    float(footprint),
                )
            )
        return out


def pass_groups(
    points: Any, split: str, by_time: NDArray[np.int64] | None, pass_number: int
) -> NDArray[np.int64]:
    """The pass of each of ``points`` (a LAS record) for the swath separation: its ``split``
    dimension (a LAS one that numbers the passes), else ``by_time`` (the laser-on interval of
    each point), else ``pass_number`` for all."""
    if split:
        return np.asarray(points[split], np.int64)
    if by_time is not None:
        return by_time
    return np.full(len(points), pass_number, np.int64)


def file_cells(
    path: Path,
    file: int,
    sensor: str,
    pass_number: int,
    frame: GridFrame,
    cfg: SeparationConfig,
    split: str = "",
    group: Callable[[Any, Any], NDArray[np.int64]] | None = None,
) -> list[FileCells]:
    """Stream ``path`` in chunks and keep its smooth cells: one set for the file as pass
    ``pass_number``, or with ``split`` (a LAS dimension: ``point_source_id``,
    ``scanner_channel``) one per value of it, the value being the pass; or with ``group``
    (source, chunk) -> the pass of each point (read with its GPS time; -1: leave it out)."""
    from ..io.las import LasSource, xyz_of

    sums = CellSums(frame)
    # the scanner channel comes with x and y in LAS 1.4 LAZ (its XY_RETURNS_CHANNEL layer)
    only: tuple[str, ...] = ("z", "point_source_id") if split == "point_source_id" else ("z",)
    if group is not None:
        only += ("gps_time",)
    with LasSource.open(path, only=only, threads=False) as src:
        require_split(src, split)
        for chunk in src.chunks():
            passes = (
                pass_groups(chunk, split, None, pass_number) if group is None else group(src, chunk)
            )
            sums.add(xyz_of(chunk), passes)
    return sums.cells(file, sensor, cfg)


def require_split(src: Any, split: str) -> None:
    """An error when ``split`` (a LAS dimension that tells passes apart) is not in the file."""
    from ..errors import InputError

    if split and split not in src.header.point_format.dimension_names:
        raise InputError(
            src.path,
            f"has no {split} dimension to tell its passes apart (point format "
            f"{src.header.point_format.id})",
            'Set [separation] passes = "file" (one pass per file) or "point_source_id"',
        )


@dataclass(frozen=True)
class PairStats:
    """The separation of one pass pair (or sensor pair) on one class of surface [m]."""

    group: str  #: "pass pair" or "sensor pair"
    pair: str  #: "1-2" or "S1-S2"
    surface: str  #: "ground" or "facade"
    cells: int
    rms: float  #: RMS of the separations (RMSDz on the ground)
    mean: float
    max_abs: float

    def row(self, when: str) -> dict[str, Any]:
        return {
            "when": when,
            "group": self.group,
            "pair": self.pair,
            "surface": self.surface,
            "cells": self.cells,
            "rms_m": self.rms,
            "mean_m": self.mean,
            "max_abs_m": self.max_abs,
        }


@dataclass(frozen=True)
class SeparationImages:
    """Per class, the largest absolute separation per map pixel [m] (NaN: none), north up."""

    images: dict[str, NDArray[np.float32]]
    west: float  #: the images' west and north edges [CRS units]
    north: float
    pixel: float  #: [CRS units]
    unit: str = "metre"  #: the CRS's horizontal unit


@dataclass(frozen=True)
class SeparationResult:
    """One state of the data (before or after the adjustment)."""

    when: str
    pairs: tuple[PairStats, ...]
    images: SeparationImages
    files: int
    points: int
    passes: tuple[str, ...] = ()  #: every pass (and sensor) measured, e.g. "7326 (S1)"
    #: points per square metre of the sparsest pass's footprint (a cell of ``cell`` metres
    #: holds min_points where it is above min_points / cell^2)
    density: float = float("nan")


def _pair_name(a: FileCells, b: FileCells) -> tuple[str, str] | None:
    if a.pass_number != b.pass_number and a.pass_number > 0 and b.pass_number > 0:
        p, q = sorted((a.pass_number, b.pass_number))
        return "pass pair", f"{p}-{q}"
    if a.sensor != b.sensor:
        s, t = sorted((a.sensor, b.sensor))
        return "sensor pair", f"{s}-{t}"
    return None


def separations(
    cells: Sequence[FileCells], frame: GridFrame, cfg: SeparationConfig, when: str, threads: int = 1
) -> SeparationResult:
    """The separations of every pair of files that share smooth cells, their statistics per
    pass pair and sensor pair and surface, and the images; the pairs on ``threads`` threads."""
    cos_max = math.cos(math.radians(cfg.max_angle))
    up = math.cos(math.radians(cfg.ground_angle))
    side = math.sin(math.radians(cfg.ground_angle))
    found: dict[tuple[str, str, str], list[NDArray[np.float64]]] = {}
    columns: dict[str, list[tuple[NDArray[np.int64], NDArray[np.float64]]]] = {
        c: [] for c in CLASSES
    }
    from ..compiled.swath import pair_separations

    owned = [_Owned.of(c) for c in cells]  # once per file, not per pair
    file_pairs = [
        (i, j, name)
        for i, a in enumerate(cells)
        for j, b in enumerate(cells[i + 1 :], i + 1)
        if (name := _pair_name(a, b)) is not None
    ]

    def of_pair(p: tuple[int, int, tuple[str, str]]) -> tuple[NDArray[Any], ...]:
        # the owners of one surface in both, their normals' agreement and the distance between
        # their planes, cell by cell (compiled, without the GIL: pairs side by side on threads)
        (i, j, _), a, b = p, cells[p[0]], cells[p[1]]
        oa, ob = owned[i], owned[j]
        return pair_separations(
            oa.rows,
            oa.keys,
            oa.step,
            a.normal,
            a.centroid,
            ob.rows,
            ob.keys,
            b.normal,
            b.centroid,
            cos_max,
            up,
            side,
        )

    measured = _in_order(of_pair, file_pairs, threads)
    for (i, _, name), (ia, d, kind) in zip(file_pairs, measured, strict=True):
        for k, surface in enumerate(CLASSES):
            sel = kind == k
            if sel.any():
                found.setdefault((*name, surface), []).append(d[sel])
                columns[surface].append((cells[i].keys[ia[sel]] // _PACK, np.abs(d[sel])))
    pairs = []
    for (group, pair, surface), parts in sorted(found.items()):
        d = np.concatenate(parts)
        pairs.append(
            PairStats(
                group,
                pair,
                surface,
                int(d.size),
                float(np.sqrt(np.mean(d**2))),
                float(np.mean(d)),
                float(np.max(np.abs(d))),
            )
        )
    passes = tuple(f"{c.pass_number} ({c.sensor})" for c in cells)
    density = min((c.density for c in cells), default=float("nan"))
    return SeparationResult(
        when,
        tuple(pairs),
        _images(columns, frame),
        len({c.file for c in cells}),
        sum(c.points for c in cells),
        passes,
        density,
    )


def _in_order(fn: Callable[[Any], Any], items: Sequence[Any], threads: int) -> Iterator[Any]:
    """``fn(item)`` of each of ``items``, in order, on ``threads`` threads (here with one), at
    most a few ahead of the one handed on (the results wait in memory)."""
    if threads <= 1 or len(items) < 2:
        yield from map(fn, items)
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(threads) as pool:
        ahead: deque[Any] = deque()
        for item in items:
            ahead.append(pool.submit(fn, item))
            if len(ahead) > 2 * threads:
                yield ahead.popleft().result()
        while ahead:
            yield ahead.popleft().result()


class _Owned(NamedTuple):
    """The cells of one file that own their surface: their indices, keys, and the key step to
    the neighbour along the axis nearest each one's normal (a separation can carry a surface
    across a cell boundary: the other file's cell there owns it then)."""

    rows: NDArray[np.int64]
    keys: NDArray[np.int64]
    step: NDArray[np.int64]

    @classmethod
    def of(cls, c: FileCells) -> _Owned:
        rows = np.flatnonzero(c.owned)
        axis = np.argmax(np.abs(c.normal[rows]), axis=1)
        return cls(rows, c.keys[rows], np.array([_PACK * _PACK, _PACK, 1], np.int64)[axis])


def _images(
    columns: dict[str, list[tuple[NDArray[np.int64], NDArray[np.float64]]]], frame: GridFrame
) -> SeparationImages:
    nx, ny = int(frame.size[0]), int(frame.size[1])
    step = max(1, math.ceil(math.sqrt(nx * ny / MAX_PIXELS)))  # coarsen a very large extent
    wx, wy = -(-nx // step), -(-ny // step)
    images = {}
    for surface, parts in columns.items():
        img = np.full(wx * wy, -np.inf, np.float32)
        if parts:
            col = np.concatenate([p[0] for p in parts])
            val = np.concatenate([p[1] for p in parts]).astype(np.float32)
            i, j = col // _PACK // step, col % _PACK // step
            np.maximum.at(img, (wy - 1 - j) * wx + i, val)  # row 0 is the north edge
        img[~np.isfinite(img)] = np.nan
        images[surface] = img.reshape(wy, wx)
    pixel = step * frame.cell / frame.xy_to_metre
    west = frame.origin[0] / frame.xy_to_metre
    north = frame.origin[1] / frame.xy_to_metre + wy * pixel
    return SeparationImages(images, float(west), float(north), float(pixel), frame.unit)


def write_geotiff(
    target: Path, image: NDArray[np.float32], images: SeparationImages, crs_wkt: str
) -> Path:
    """One image as a float32 GeoTIFF in the project CRS, nodata ``NODATA``, written
    atomically."""
    import rasterio
    from rasterio.transform import Affine

    from ..io.atomic import atomic_path

    data = np.where(np.isfinite(image), image, NODATA).astype(np.float32)
    # north up: x = west + col * pixel, y = north - row * pixel
    transform = Affine(images.pixel, 0.0, images.west, 0.0, -images.pixel, images.north)
    with atomic_path(target) as tmp:
        with rasterio.open(
            tmp,
            "w",
            driver="GTiff",
            height=data.shape[0],
            width=data.shape[1],
            count=1,
            dtype="float32",
            crs=rasterio.crs.CRS.from_wkt(crs_wkt),
            transform=transform,
            nodata=NODATA,
            compress="deflate",
            tiled=data.shape[0] >= 256 and data.shape[1] >= 256,
        ) as dst:
            dst.write(data, 1)
            dst.update_tags(units="m", what="largest absolute separation between passes")
    return target
