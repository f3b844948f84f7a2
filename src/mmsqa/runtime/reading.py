"""The read engine: a file read once, each chunk handed to every consumer that asks for its
points.

A run reads each file twice: once here, for everything the adjustment and the QA need of the
points as delivered, and once in apply, which corrects and writes them
(:mod:`mmsqa.apply.correct`). The consumers of the first read live in their stages' packages:

* :class:`mmsqa.segmentation.stage.BinTimes`: the point times binned for the laser-on intervals
  (section 3.2's segmentation is made of them);
* :class:`mmsqa.planes.extract.PatchExtractor`: the planar patches, tile by tile (section 3.1);
* :class:`mmsqa.planes.control.ControlLocator`: the points near each control point (section 3.2);
* :class:`mmsqa.planes.scangeometry.ScanGeometry`: do the points fit their scanner;
* :class:`mmsqa.qa.gather.CellGatherer`: the swath separation's cells (the QA).

The engine streams the chunks (:func:`mmsqa.runtime.pointstream.stream_points`), moves them onto
the geometry a later round's corrections give where it is asked to, numbers each point's pass
once for all consumers (by the laser-on intervals, or as the file's own passes where the
intervals are not known yet), and never holds more than one chunk.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..adjustment.corrections import Corrections
from ..project.mission import Mission
from .pointstream import PointBatch, corrected_local, stream_points

__all__ = ["Chunk", "Consumer", "Passes", "read_once"]

#: the scanner vectors of some of a chunk's points: an array, or a function of their indices
Vectors = NDArray[np.float64] | Callable[[NDArray[np.int64]], NDArray[np.float64]]


class Passes(Protocol):
    """What numbers the points' passes as the chunks stream by, in time order."""

    def of(self, t: NDArray[np.float64]) -> NDArray[np.int64]:
        """The pass (1-based; 0: outside every one) of each time [s] of the next chunk."""
        ...


@dataclass
class Chunk:
    """One chunk of a file as every consumer sees it."""

    batch: PointBatch  #: the points as read, their times and delivered local coordinates
    #: (N, 3) [m] local ENU: as delivered, or on the geometry the read's corrections give
    local: NDArray[np.float64]
    index: NDArray[np.int64]  #: (N,) the points' numbers in the file (0-based, in read order)
    passes: NDArray[np.int64]  #: (N,) the pass of each point (:class:`Passes`)
    #: the scanner vectors of every point were worked out with the chunk (a corrected read);
    #: otherwise a consumer asks for those of the few points it keeps (:meth:`vectors`)
    everyone: bool

    @cached_property
    def groups(self) -> list[tuple[int, slice | NDArray[np.int64]]]:
        """Each pass in the chunk and the selection of its points: one pass and all of them, as
        most chunks are (no sort of every point), else the indices of each."""
        p = self.passes
        if p.size and p.min() == p.max():
            return [(int(p[0]), slice(None))]
        return [(int(g), np.flatnonzero(p == g)) for g in np.unique(p)]

    def vectors(self, sel: slice | NDArray[np.int64]) -> Vectors:
        """The scanner vectors of the points ``sel``: all of them where the chunk has them,
        else a function that works out those of the ``i``-th points of ``sel`` on demand."""
        if self.everyone:
            return self.batch.scanner[sel]
        at = None if isinstance(sel, slice) else sel
        batch = self.batch
        return lambda i: batch.scanner_at(i if at is None else at[i])


class Consumer(Protocol):
    """A stage's part in the read: what it takes of every chunk."""

    def take(self, chunk: Chunk) -> None: ...


def read_once(
    mission: Mission,
    sensor: str,
    path: str | Path,
    consumers: Sequence[Consumer],
    passes: Passes,
    corrections: Corrections | None = None,
    only: tuple[str, ...] = (),
    decoded: Path | None = None,
    keep: bool = False,
    threads: int = 1,
) -> int:
    """Read the points of ``sensor`` in ``path`` once and hand every chunk to each of
    ``consumers``, in their order; returns the number of points read. ``corrections``: the
    chunks' local coordinates on the geometry they give (every point's scanner vector is
    then worked out with the chunk); ``only``, ``decoded``, ``keep``, ``threads``: as
    :func:`mmsqa.runtime.pointstream.stream_points` takes them (``threads`` its workers)."""
    everyone = corrections is not None
    offset = 0
    for batch in stream_points(
        mission,
        sensor,
        Path(path),
        workers=threads,
        scanner=everyone,
        only=only,
        decoded=decoded,
        keep=keep,
    ):
        n = len(batch.time)
        local = batch.local
        if corrections is not None:
            local = corrected_local(mission, sensor, batch.time, local, corrections, batch.scanner)
        index = np.arange(offset, offset + n)
        offset += n
        chunk = Chunk(batch, local, index, passes.of(batch.time), everyone)
        for consumer in consumers:
            consumer.take(chunk)
    return offset
