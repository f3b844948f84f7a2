"""The swath separation's cells: a file's points binned into cells on a grid over the mission,
summed as the points stream by, and the smooth ones (ground and facades) fitted with a plane."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..compiled.cells import add_parts, chunk_cells, grid_keys, rehash
from ..compiled.eigen import symmetric_eigh
from .settings import SeparationConfig

__all__ = [
    "BITS",
    "CLASSES",
    "CellsPlan",
    "FOOTPRINT_CELL",
    "FileCells",
    "GridFrame",
    "PAD",
    "grid_frame",
]


CLASSES = ("ground", "facade")


BITS = 21  #: bits per axis of a cell key: 2 million cells along each axis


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

        m = self._m
        self._ids, self._stamp = _grown(self._ids, size, m, 0), _grown(self._stamp, size, m, -1)
        self._local, self._cnt = _grown(self._local, size, m, 0), _grown(self._cnt, size, m, 0.0)
        self._s, self._ss = _grown(self._s, size, m, 0.0), _grown(self._ss, size, m, 0.0)
        self._table = np.full(2 * size, -1, np.int64)  # at most half full
        rehash(self._ids, m, self._table)

    def add(self, keys: NDArray[np.int64], rel: NDArray[np.float64]) -> None:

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
