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

from ..compiled.swath import pair_separations
from ..io.atomic import atomic_path
from .cells import _PACK, CLASSES, FileCells, GridFrame
from .settings import SeparationConfig

__all__ = [
    "PairStats",
    "SeparationImages",
    "SeparationResult",
    "separations",
    "NODATA",
]

log = logging.getLogger(__name__)

NODATA = -999999.0  #: the GeoTIFFs' nodata (the USGS Lidar Base Specification's)
MAX_PIXELS = 25_000_000  #: larger images are coarsened by whole cells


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
