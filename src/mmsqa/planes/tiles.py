"""The tile extractor: a file's points collected tile by tile as a read streams them, and the
planar patches of each tile extracted once the vehicle has left it (the read engine's consumer:
:mod:`mmsqa.runtime.reading`)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..compiled.cells import grouped_order, tile_keys, unique_inverse
from ..core.georeference import SensorCalibration, scanner_vectors
from ..core.local_trajectory import LocalTrajectory
from .extract import CellThickness, Patch, Tile, extract_patches
from .settings import PlanesConfig

if TYPE_CHECKING:
    from ..runtime.reading import Chunk

__all__ = ["TileBuffer", "PatchExtractor"]


class TileBuffer:
    """Collects a file's points per tile and hands a tile over once the vehicle has left it, or
    once it holds ``tile_points`` points (then the rest of the visit makes a tile of its own, as
    a second visit would)."""

    def __init__(self, cfg: PlanesConfig) -> None:
        self.cfg = cfg
        self.parts: dict[tuple[int, int], list[Tile]] = {}
        self.last: dict[tuple[int, int], float] = {}
        self.count: dict[tuple[int, int], int] = {}

    def add(self, xyz: NDArray, t: NDArray, r: NDArray, index: NDArray) -> Iterator[Tile]:
        """Add a chunk; yield (xyz, t, r, index) of every tile that is complete now."""
        size = self.cfg.tile_size
        # floor(x / size) * 1_000_003 + floor(y / size), compiled (the same numbers)
        key = tile_keys(np.asarray(xyz, np.float64), size, 1_000_003)
        # the points tile by tile, the tiles in key order, the points in theirs (a stable sort
        # by key: compiled, by a hash table of the keys and counting)
        uk, inv = unique_inverse(key)
        order, bounds = grouped_order(inv, uk.size)
        for i in range(len(uk)):
            sel = order[bounds[i] : bounds[i + 1]]
            first = xyz[sel[0]]  # the tile's indices, from its first point
            k = (int(np.floor(first[0] / size)), int(np.floor(first[1] / size)))
            # rows gathered by take: the same numbers as xyz[sel], 4x faster for (N, 3)
            self.parts.setdefault(k, []).append(
                (np.take(xyz, sel, axis=0), t[sel], np.take(r, sel, axis=0), index[sel])
            )
            self.last[k] = float(t[sel].max())
            self.count[k] = self.count.get(k, 0) + sel.size
        now = float(t.max()) if t.size else 0.0
        done = [
            k
            for k, last in self.last.items()
            if now - last > self.cfg.tile_idle or self.count[k] >= self.cfg.tile_points
        ]
        for k in done:
            yield self._pop(k)

    def flush(self) -> Iterator[Tile]:
        for k in list(self.parts):
            yield self._pop(k)

    def _pop(self, k: tuple[int, int]) -> Tile:
        parts = self.parts.pop(k)
        self.last.pop(k)
        self.count.pop(k)
        return (
            np.concatenate([p[0] for p in parts]),
            np.concatenate([p[1] for p in parts]),
            np.concatenate([p[2] for p in parts]),
            np.concatenate([p[3] for p in parts]),
        )


class PatchExtractor:
    """The read engine's consumer that extracts a file's planar patches: its points collected
    per pass and tile (two passes in one file never share a tile), each tile's patches
    extracted once it is complete (:func:`mmsqa.planes.extract.extract_patches`), and the
    coarse round's patches of the same tiles where ``coarse`` settings are given."""

    def __init__(self, file: int, cfg: PlanesConfig, coarse: PlanesConfig | None = None) -> None:
        self.file, self.cfg, self.coarse_cfg = file, cfg, coarse
        self.tiles: dict[int, TileBuffer] = {}  # by pass
        self.thickness = CellThickness()
        self.patches: list[Patch] = []
        self.coarse: list[Patch] = []

    def take(self, chunk: Chunk) -> None:
        for p, sel in chunk.groups:
            # no vectors as delivered: a tile's points carry none, its patches' samples get
            # theirs when the read is done (:meth:`finish`)
            t = chunk.batch.time[sel]
            r = chunk.batch.scanner[sel] if chunk.everyone else np.empty((len(t), 0))
            buffer = self.tiles.setdefault(p, TileBuffer(self.cfg))
            for tile in buffer.add(chunk.local[sel], t, r, chunk.index[sel]):
                self._extract(tile)

    def finish(self, trajectory: LocalTrajectory, calibration: SensorCalibration | None) -> None:
        """The last tiles' patches; with ``calibration`` (a read as delivered), the samples'
        scanner vectors worked out from the delivered points they are."""
        for buffer in self.tiles.values():
            for tile in buffer.flush():
                self._extract(tile)
        if calibration is not None:
            for patch in self.patches + self.coarse:
                patch.sample_r = scanner_vectors(
                    trajectory, calibration, patch.sample_t, patch.sample_xyz
                )

    @property
    def passes(self) -> tuple[int, ...]:
        """The passes the file's points fell in (1-based; 0: outside every one)."""
        return tuple(sorted(self.tiles))

    def _extract(self, tile: Tile) -> None:
        self.patches.extend(extract_patches(self.file, *tile, self.cfg, self.thickness))
        if self.coarse_cfg is not None:
            self.coarse.extend(extract_patches(self.file, *tile, self.coarse_cfg))
