"""The planes stage's task for one file: its one read (:mod:`mmsqa.runtime.reading`) feeds the
time bins, the tile extractor, the control locator, the scan geometry and the swath
separation's cells; the patches' samples wait in a store beside the outputs (only the few
selected as tie planes are read back into the main process).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..adjustment.corrections import Corrections
from ..io.atomic import atomic_path
from ..project.mission import Mission, task_mission
from ..qa.cells import CellsPlan, FileCells
from ..qa.gather import CellGatherer
from ..runtime.pointstream import correction_shift_of
from ..runtime.reading import read_once
from ..segmentation.bins import KnownPasses, StreamPasses, TimeBins
from ..segmentation.stage import BinTimes
from .control import ControlLocator, ControlObservation
from .extract import CellThickness, Patch
from .scangeometry import ScanGeometry
from .settings import PlanesConfig
from .tiles import PatchExtractor

__all__ = ["ScanJob", "FileScan", "scan_file", "store_samples", "load_samples", "sample_store"]


@dataclass(frozen=True)
class ScanJob:
    """One file of one mission to scan (what goes to a worker: paths and an index only)."""

    project: str  #: the mission's project file
    file: int  #: index of the file in ``Mission.all_files()``
    store: str = ""  #: folder of the sample store; empty: the samples stay in the patches
    config: PlanesConfig | None = None  #: the settings; None: the mission's [planes]
    #: also extract the patches of a coarse round with these settings (:mod:`mmsqa.adjustment.rounds`)
    coarse: PlanesConfig | None = None
    #: extract on the geometry these corrections give (a later round); None: as delivered. The
    #: samples handed on keep the delivered coordinates: the adjustment starts from those
    corrections: Corrections | None = None
    #: the laser-on intervals (start, end) [s]: a file's points in different intervals are
    #: different passes, never fitted together (none: the file is one pass)
    intervals: tuple[tuple[float, float], ...] = ()
    #: also gather the swath separation's cells of the points as delivered (read once)
    cells: CellsPlan | None = None
    #: [s] the laser gap, when the laser-on intervals are not known yet: the file's point
    #: times are binned for them (``FileScan.bins``) in the same read; 0: they are not
    laser_gap: float = 0.0
    #: the folder of the files' decoded copies (:mod:`mmsqa.io.decoded`): the file is read
    #: from its copy, or its copy written as it is read; empty: the file is decoded
    decoded: str = ""
    #: threads for decoding and the blocks of points (more than one only for a task that runs
    #: in the main process: :meth:`mmsqa.runtime.executors.LocalExecutor.threads_for`)
    threads: int = 1
    #: the file's path, for messages (what a worker that died was working on)
    name: str = ""


def store_samples(patches: list[Patch], path: Path) -> None:
    """Write the samples of ``patches`` (one file's) to ``path`` and drop them from the patches,
    all but their times: only the few selected as tie planes are needed again
    (:func:`load_samples`), and a mission's patches would otherwise fill the main process."""

    start = 0
    for p in patches:
        p.stored = (start, start + len(p.sample_t))
        start = p.stored[1]
    arrays: dict[str, NDArray[Any]] = {
        name: np.concatenate([getattr(p, name) for p in patches]) if patches else empty
        for name, empty in (
            ("sample_xyz", np.zeros((0, 3))),
            ("sample_r", np.zeros((0, 3))),
            ("sample_index", np.zeros(0, np.int64)),
        )
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(
            fh,
            sample_xyz=arrays["sample_xyz"],
            sample_r=arrays["sample_r"],
            sample_index=arrays["sample_index"],
        )
    for p in patches:  # fresh empty arrays: a view would keep the whole store alive
        p.sample_xyz, p.sample_r, p.sample_index = (np.zeros_like(arrays[n][:0]) for n in arrays)


def load_samples(
    patches: list[Patch], folder: Path, kind: str = "", stores: Sequence[int] | None = None
) -> None:
    """Put back the samples of ``patches`` that :func:`store_samples` wrote into ``folder``, one
    file's store read at a time; ``stores``: the file (store) of each ``Patch.file`` when those
    are sources (a pass of a file: :func:`mmsqa.planes.stage.extract_tie_planes`), the same numbers by
    default."""
    by_file: dict[int, list[Patch]] = {}
    for p in patches:
        if p.stored is not None:
            by_file.setdefault(p.file if stores is None else stores[p.file], []).append(p)
    for k, members in sorted(by_file.items()):
        with np.load(sample_store(folder, k, kind)) as z:
            arrays = {n: z[n] for n in ("sample_xyz", "sample_r", "sample_index")}
        for p in members:
            assert p.stored is not None
            a, b = p.stored
            p.sample_xyz, p.sample_r, p.sample_index = (arrays[n][a:b].copy() for n in arrays)
            p.stored = None


def sample_store(folder: Path, file: int, kind: str = "") -> Path:
    """The store of a file's patches' samples; ``kind`` "coarse": of its coarse patches."""
    return Path(folder) / f"file-{file:05d}{'-' + kind if kind else ''}.npz"


@dataclass
class FileScan:
    """What one file contributes: its patches and its looks at the control points (located where
    the file was read, so that the points around them never leave the worker)."""

    file: int
    sensor: str
    path: str
    points: int
    patches: list[Patch]
    control: list[ControlObservation]  #: every look at a control point in this file
    thickness: CellThickness = field(default_factory=CellThickness)  #: how thick its cells are
    geometry: ScanGeometry | None = (
        None  #: do its points fit its scanner (:mod:`mmsqa.planes.scangeometry`)
    )
    coarse: list[Patch] = field(default_factory=list)  #: its patches for a coarse round
    #: the passes (laser-on intervals, 1-based; 0: outside them) its points fall in
    passes: tuple[int, ...] = ()
    #: its smooth cells for the swath separation, by pass (with ``ScanJob.cells``)
    cells: list[FileCells] = field(default_factory=list)
    #: its point times binned for the laser-on intervals (with ``ScanJob.laser_gap``)
    bins: TimeBins | None = None
    #: [s] the earliest time of each of its own passes (with ``ScanJob.laser_gap``: then its
    #: ``passes`` and its cells' are these, 1-based, until the intervals number them)
    own_starts: tuple[float, ...] = ()


def scan_file(job: ScanJob) -> FileScan:
    """Read one file once (a worker-process task: :func:`mmsqa.runtime.reading.read_once`) for
    its consumers: the time bins where the laser-on intervals are not known yet, its patches,
    its looks at the control, its scan geometry and its cells for the swath separation. With
    ``job.store``, the patches' samples go to a store there (:func:`store_samples`)."""

    mission = task_mission(job.project)
    k = job.file
    sensor, path = mission.all_files()[k]
    cfg = job.config or mission.config.planes
    # the intervals not known yet: the times binned for them, the file split at its own gaps
    bins = BinTimes(mission, job.laser_gap, Path(path).name) if job.laser_gap > 0 else None
    own = StreamPasses(job.laser_gap) if job.laser_gap > 0 else None
    geometry = ScanGeometry(sensor, calibration=mission.calibration)
    patches = PatchExtractor(k, cfg, job.coarse)
    control = ControlLocator(mission, k, cfg)
    by_time = bool(job.intervals) or own is not None
    cells = None if job.cells is None else CellGatherer(job.cells, path, k, by_time)
    consumers = [c for c in (geometry, bins, cells, patches, control) if c is not None]

    # as delivered, the scanner vectors are needed of few points (the patches' samples, the
    # points near control, every SAMPLE-th for the scan geometry): worked out for those alone.
    # A corrected round needs them all, to correct the points and to take the samples back
    split = "" if job.cells is None else job.cells.split
    # what the scan reads of the points: x, y, z, time, intensity (the targets), the split
    only = ("intensity", split) if split else ("intensity",)
    # the copy is written by the first of the file's sensors (a file of several scanners is
    # scanned once for each); with it, every dimension is decoded
    copy = mission.decoded_copy(job.decoded, path) if job.decoded else None
    keep = [p for _, p in mission.all_files()].index(path) == k
    points = read_once(
        mission,
        sensor,
        path,
        consumers,
        own or KnownPasses(job.intervals),
        corrections=job.corrections,
        only=only,
        decoded=copy,
        keep=keep,
        threads=job.threads,
    )
    delivered = job.corrections is None
    patches.finish(mission.local_trajectory, mission.calibration[sensor] if delivered else None)
    found, coarse = patches.patches, patches.coarse
    looks = control.looks()
    if job.corrections is not None:  # back to the delivered coordinates the adjustment starts from
        for p in found + coarse:
            p.sample_xyz = _delivered(
                mission, sensor, p.sample_t, p.sample_xyz, p.sample_r, job.corrections
            )
        looks = [_delivered_look(mission, sensor, o, job.corrections) for o in looks]
    for p in found + coarse:  # each plane fitted here (cached with the patch): the main
        p.plane  # noqa: B018  process matches tens of thousands of patches
    if job.store:
        store_samples(found, sample_store(Path(job.store), k))
        store_samples(coarse, sample_store(Path(job.store), k, "coarse"))
    return FileScan(
        k,
        sensor,
        str(path),
        points,
        found,
        looks,
        patches.thickness,
        geometry,
        coarse,
        patches.passes,
        [] if cells is None else cells.cells(sensor),
        None if bins is None else bins.bins,
        () if own is None else tuple(own.starts),
    )


def _delivered(
    mission: Mission,
    sensor: str,
    t: NDArray[np.float64],
    xyz: NDArray[np.float64],
    r: NDArray[np.float64],
    corrections: Corrections,
) -> NDArray[np.float64]:
    """Corrected points back where they were delivered: the corrections' shift taken off (the
    shift depends on the point only through the scanner vector and, with attitude corrections,
    through a rotation of micro-radians: one step is exact to micrometres)."""
    if len(t) == 0:
        return xyz
    return xyz - correction_shift_of(mission, sensor, t, xyz, corrections, r)


def _delivered_look(
    mission: Mission, sensor: str, o: ControlObservation, corrections: Corrections
) -> ControlObservation:
    """A look located on the corrected geometry, in the delivered coordinates: its points back,
    its centre and separation moved by their mean shift."""
    if not o.seen or len(o.sample_t) == 0:
        return o
    back = _delivered(mission, sensor, o.sample_t, o.sample_xyz, o.sample_r, corrections)
    move = (back - o.sample_xyz).mean(axis=0)
    along = move if o.kind == "target" else o.normal * (o.normal @ move)  # a plane: its offset
    return dataclasses.replace(
        o, sample_xyz=back, centroid=o.centroid + move, separation=o.separation + along
    )
