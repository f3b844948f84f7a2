"""The planes stage's task for one file: read it in chunks, extract its planar patches tile by
tile, locate the control in it, and leave the patches' samples in a store beside the outputs
(only the few selected as tie planes are read back into the main process).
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
from ..core.georeference import scanner_vectors
from ..io.atomic import atomic_path
from ..io.las import LasSource
from ..project.checks import check_accuracy_covers_times
from ..project.mission import Mission, task_mission
from ..qa.cells import CellsPlan, CellSums, FileCells, pass_groups, require_split
from ..runtime.pointstream import corrected_local, correction_shift_of, stream_points
from ..segmentation.bins import StreamPasses, TimeBins, pass_of
from .control import ControlObservation, NearControl, gather_near, locate_control
from .extract import CellThickness, Patch, Tile, TileBuffer, extract_patches
from .scangeometry import SAMPLE, ScanGeometry
from .settings import PlanesConfig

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
    """Extract the patches of one file and locate the control in it (a worker-process task).
    With ``job.store``, the patches' samples go to a store there (:func:`store_samples`)."""
    from scipy.spatial import cKDTree

    mission = task_mission(job.project)
    k = job.file
    sensor, path = mission.all_files()[k]
    cfg = job.config or mission.config.planes
    tiles: dict[int, TileBuffer] = {}  # by pass: two passes in one file never share a tile
    thickness = CellThickness()
    geometry = ScanGeometry(sensor)
    patches: list[Patch] = []
    coarse: list[Patch] = []
    ctrl_local = mission.control_local()
    tree = cKDTree(ctrl_local) if len(ctrl_local) else None
    near: dict[int, dict[int, NearControl]] = {}  # by pass, then control point
    reach = max(cfg.control_radius, cfg.target_radius)
    offset = 0

    # the intervals not known yet: the times binned for them, the file split at its own gaps
    bins = TimeBins.of(mission, job.laser_gap) if job.laser_gap > 0 else None
    stream = StreamPasses(job.laser_gap) if job.laser_gap > 0 else None
    swath = None if job.cells is None else CellSums(job.cells.frame)
    split = "" if job.cells is None else job.cells.split
    if split:
        with LasSource.open(path, only=("z",), threads=False) as src:
            require_split(src, split)

    def extract(tile: Tile) -> None:
        patches.extend(extract_patches(k, *tile, cfg, thickness))
        if job.coarse is not None:
            coarse.extend(extract_patches(k, *tile, job.coarse))

    # as delivered, the scanner vectors are needed of few points (the patches' samples, the
    # points near control, every SAMPLE-th for the scan geometry): worked out for those alone.
    # A corrected round needs them all, to correct the points and to take the samples back
    everyone = job.corrections is not None
    # what the scan reads of the points: x, y, z, time, intensity (the targets), the split
    only = ("intensity", split) if split else ("intensity",)
    # the copy is written by the first of the file's sensors (a file of several scanners is
    # scanned once for each); with it, every dimension is decoded
    copy = mission.decoded_copy(job.decoded, path) if job.decoded else None
    keep = [p for _, p in mission.all_files()].index(path) == k
    for batch in stream_points(
        mission,
        sensor,
        path,
        workers=job.threads,
        scanner=everyone,
        only=only,
        decoded=copy,
        keep=keep,
    ):
        n = len(batch.time)
        index = np.arange(offset, offset + n)
        offset += n
        geometry.add(batch.scanner_at(slice(None, None, SAMPLE)), mission.calibration, sampled=True)
        local = batch.local
        if job.corrections is not None:
            local = corrected_local(
                mission, sensor, batch.time, local, job.corrections, batch.scanner
            )
        if bins is not None and stream is not None:
            if n:  # the accuracy file must cover the lasers' times: said at the first chunk
                check_accuracy_covers_times(
                    mission, float(batch.time.min()), float(batch.time.max()), Path(path).name
                )
            bins.add(batch.time)
            passes = stream.of(batch.time)
        else:
            passes = pass_of(job.intervals, batch.time)
        if swath is not None:
            by_time = passes if job.intervals or stream is not None else None
            swath.add(batch.xyz, pass_groups(batch.points, split, by_time, k + 1))
        # one pass in the chunk, as most are: no sort of its every point
        seen = passes[:1] if passes.size and passes.min() == passes.max() else np.unique(passes)
        intensity = np.asarray(batch.points.intensity)
        for p in seen:
            sel = slice(None) if seen.size == 1 else np.flatnonzero(passes == p)
            t = batch.time[sel]
            # no vectors: a tile's points carry none, its patches' samples get theirs below
            r = batch.scanner[sel] if everyone else np.empty((len(t), 0))
            for tile in tiles.setdefault(int(p), TileBuffer(cfg)).add(local[sel], t, r, index[sel]):
                extract(tile)
            if tree is not None:
                # the pass's i-th point is the batch's sel[i] (itself where the batch is one pass)
                at = None if isinstance(sel, slice) else sel
                vectors = (
                    r
                    if everyone
                    else (lambda i, at=at, b=batch: b.scanner_at(i if at is None else at[i]))
                )
                gather_near(
                    near.setdefault(int(p), {}),
                    tree,
                    reach,
                    local[sel],
                    t,
                    vectors,
                    intensity[sel],
                    index[sel],
                )
    for buffer in tiles.values():
        for tile in buffer.flush():
            extract(tile)
    if not everyone:  # the samples' vectors, from the delivered points they are
        traj, calib = mission.local_trajectory, mission.calibration[sensor]
        for patch in patches + coarse:
            patch.sample_r = scanner_vectors(traj, calib, patch.sample_t, patch.sample_xyz)
    ctrl = mission.control
    kinds = [] if ctrl is None else list(ctrl.kind)
    shapes = (
        []
        if ctrl is None
        else [
            (ctrl.target_shape(i, cfg.target_shape), ctrl.target_size(i, cfg.target_size))
            for i in range(len(ctrl))
        ]
    )
    looks = [
        o for p in sorted(near) for o in locate_control(ctrl_local, kinds, near[p], k, cfg, shapes)
    ]
    if job.corrections is not None:  # back to the delivered coordinates the adjustment starts from
        for p in patches + coarse:
            p.sample_xyz = _delivered(
                mission, sensor, p.sample_t, p.sample_xyz, p.sample_r, job.corrections
            )
        looks = [_delivered_look(mission, sensor, o, job.corrections) for o in looks]
    for p in patches + coarse:  # each plane fitted here (cached with the patch): the main
        p.plane  # noqa: B018  process matches tens of thousands of patches
    if job.store:
        store_samples(patches, sample_store(Path(job.store), k))
        store_samples(coarse, sample_store(Path(job.store), k, "coarse"))
    cells = [] if swath is None or job.cells is None else swath.cells(k, sensor, job.cells.config)
    return FileScan(
        k,
        sensor,
        str(path),
        offset,
        patches,
        looks,
        thickness,
        geometry,
        coarse,
        tuple(sorted(tiles)),
        cells,
        bins,
        () if stream is None else tuple(stream.starts),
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
