"""The swath separation's cells gathered as a read streams a file's points: the sums by pass,
chunk by chunk, and the smooth cells kept of them (:mod:`mmsqa.qa.cells`)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..io.las import LasSource, xyz_of
from .cells import _PACK, FOOTPRINT_CELL, CellsPlan, FileCells, GridFrame, _smooth, _Sums
from .settings import SeparationConfig

if TYPE_CHECKING:
    from ..runtime.reading import Chunk

__all__ = ["CellSums", "CellGatherer", "file_cells", "pass_groups", "require_split"]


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

    if split and split not in src.header.point_format.dimension_names:
        raise InputError(
            src.path,
            f"has no {split} dimension to tell its passes apart (point format "
            f"{src.header.point_format.id})",
            'Set [separation] passes = "file" (one pass per file) or "point_source_id"',
        )


class CellGatherer:
    """The read engine's consumer (:mod:`mmsqa.runtime.reading`) that gathers a file's cells
    of the points as delivered, by pass: ``plan.split``'s value, or with ``by_time`` the
    read's passes (the laser-on intervals, or the file's own), else the file's number + 1."""

    def __init__(self, plan: CellsPlan, path: str | Path, file: int, by_time: bool) -> None:
        if plan.split:
            with LasSource.open(path, only=("z",), threads=False) as src:
                require_split(src, plan.split)
        self.plan, self.file, self.by_time = plan, file, by_time
        self.sums = CellSums(plan.frame)

    def take(self, chunk: Chunk) -> None:
        by_time = chunk.passes if self.by_time else None
        points = chunk.batch.points
        self.sums.add(chunk.batch.xyz, pass_groups(points, self.plan.split, by_time, self.file + 1))

    def cells(self, sensor: str) -> list[FileCells]:
        """The smooth cells of the file's points, by pass (its sums let go)."""
        return self.sums.cells(self.file, sensor, self.plan.config)
