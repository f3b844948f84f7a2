"""The planes stage (section 3.1): planes extracted per sensor and pass, matched into tie
planes and selected, and the control located in every look. One read of the files
(:func:`scan_mission`), whose time bins also give the laser-on intervals where they are not
known yet (the segmentation is made of them), then the matching (:func:`tie_planes_of`)."""

from __future__ import annotations

import dataclasses
import logging
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import reduce
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..adjustment.corrections import Corrections
from ..adjustment.data import AdjustmentData
from ..adjustment.settings import CoarseConfig
from ..planes.coarse import coarse_planes_config
from ..planes.control import ControlObservation
from ..planes.extract import CellThickness
from ..planes.match import TiePlane, match_patches
from ..planes.noise import (
    NoiseJob,
    SensorNoise,
    derived_config,
    matching_config,
    probe_file,
    sensor_noise,
)
from ..planes.scan import ScanJob, load_samples, scan_file
from ..planes.select import select_tie_planes
from ..project.mission import Mission, share_mission
from ..qa.cells import CellsPlan, FileCells
from ..runtime.executing import executing, threads_for
from ..runtime.executors import Executor
from ..runtime.parallel import default_workers, process_map
from ..segmentation.bins import TimeBins, pass_of
from ..segmentation.segments import Segmentation, segment_mission
from .settings import PlanesConfig

if TYPE_CHECKING:
    from ..planes.scan import FileScan, ScanJob

__all__ = [
    "SourceFile",
    "TiePlanesResult",
    "measure_noise",
    "CoarseTies",
    "Scanned",
    "scan_mission",
    "tie_planes_of",
    "extract_tie_planes",
]

log = logging.getLogger(__name__)


class SourceFile(NamedTuple):
    """One source: a file, and of its points those of one sensor in one laser-on interval (pass,
    1-based; 0 if none). A file of one pass of one sensor is one source."""

    sensor: str
    path: str
    pass_number: int


@dataclass(frozen=True)
class TiePlanesResult:
    """Planes per sensor and pass, matched into tie planes and selected; the control located in
    every look (section 3.1)."""

    ties: tuple[TiePlane, ...]  #: the selected tie planes, best first
    candidates: int  #: tie planes found before selection
    ambiguous: int  #: groups of patches dropped because they did not agree on one plane
    patches: int  #: patches extracted in all files
    control: tuple[ControlObservation, ...]  #: every look at a control point, by point, then file
    unseen: tuple[str, ...]  #: ids of control points that no file sees well
    #: every source: one pass of one sensor in a file (a file per source, usually); the
    #: ``file`` of the patches and looks indexes these
    files: tuple[SourceFile, ...]
    points: int  #: points read in all files
    samples: AdjustmentData  #: the adjustment's input
    config: PlanesConfig  #: the settings it was made with
    thickness: CellThickness  #: how thick the cells of all files are (what the data hold)
    #: per file: do its points fit its scanner's scan plane (:mod:`mmsqa.planes.scangeometry`)
    geometry: tuple[dict[str, object], ...] = ()
    noise: tuple[SensorNoise, ...] = ()  #: every sensor's measured noise (the thresholds' source)
    corrections: Corrections | None = None  #: the geometry it was extracted on; None: delivered
    coarse: CoarseTies | None = None  #: the coarse round's tie planes, when asked for
    #: the smooth cells of every file as delivered, for the swath separation (gathered in the
    #: same read; empty when it is off, or extracted on corrected geometry)
    cells: tuple[FileCells, ...] = ()
    #: the segmentation it was selected with
    segmentation: Segmentation | None = None


def _sources(
    scans: list[FileScan], intervals: Sequence[tuple[float, float]]
) -> tuple[list[SourceFile], list[int]]:
    """The sources of the scans: one per pass of each file (most files are one pass), in file
    order, and the file (sample store) of each. Renumbers the patches' and looks' ``file`` to
    their source, so that two passes in one file are two looks at a surface, as two files are."""

    files: list[SourceFile] = []
    stores: list[int] = []
    for s in scans:
        index = {}
        for n in s.passes or (0,):
            index[n] = len(files)
            files.append(SourceFile(s.sensor, s.path, n))
            stores.append(s.file)
        own = [*s.patches, *s.coarse]
        passes = pass_of(intervals, np.array([p.t_min for p in own] + [o.time for o in s.control]))
        source = [index.get(int(n), len(files) - len(index)) for n in passes]
        for patch, j in zip(own, source[: len(own)], strict=True):
            patch.file = j
        s.control = [
            dataclasses.replace(o, file=j)
            for o, j in zip(s.control, source[len(own) :], strict=True)
        ]
    return files, stores


def measure_noise(
    mission: Mission,
    config: PlanesConfig | None = None,
    corrections: Corrections | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
) -> dict[str, SensorNoise]:
    """Every sensor's noise, from cells sampled across each of its files (:mod:`mmsqa.planes.noise`),
    on the geometry ``corrections`` give (as delivered by default)."""

    cfg = config or mission.config.planes
    jobs = [
        NoiseJob(str(mission.path), k, cfg.cell_size, cfg.min_cell_points, corrections, str(path))
        for k, (_, path) in enumerate(mission.all_files())
    ]
    with share_mission(mission), executing(mission, workers, executor) as ex:
        probes = ex.map(probe_file, jobs, progress="noise")
    return sensor_noise(probes, cfg)


@dataclass(frozen=True)
class CoarseTies:
    """The coarse round's tie planes, extracted in the same read (:mod:`mmsqa.adjustment.rounds`)."""

    ties: tuple[TiePlane, ...]  #: selected, best first
    samples: AdjustmentData  #: the coarse adjustment's input
    config: PlanesConfig


@dataclass
class Scanned:
    """The planes stage's read of every file (:func:`scan_mission`), before its patches are
    matched: what :func:`tie_planes_of` makes the tie planes of."""

    scans: list[FileScan]
    jobs: list[ScanJob]
    folder: Path  #: the store of the patches' samples (:func:`mmsqa.planes.scan.store_samples`)
    noise: Mapping[str, SensorNoise]  #: every sensor's measured noise
    matching: PlanesConfig  #: the settings the patches are matched with
    #: the laser-on intervals the read found (with ``find_intervals``), or those it was given
    intervals: tuple[tuple[float, float], ...]
    corrections: Corrections | None  #: the geometry it read; None: as delivered
    coarse: CoarseConfig | None  #: the coarse round's settings, when its patches were extracted


def scan_mission(
    mission: Mission,
    intervals: Sequence[tuple[float, float]] | None = None,
    config: PlanesConfig | None = None,
    executor: Executor | None = None,
    store: str | Path | None = None,
    noise: Mapping[str, SensorNoise] | None = None,
    corrections: Corrections | None = None,
    coarse: CoarseConfig | None = None,
    cells: CellsPlan | None = None,
    decoded: Path | None = None,
) -> Scanned:
    """Read every file once for the planes stage (:func:`mmsqa.planes.scan.scan_file`, on
    ``executor``): its patches, its looks at the control, and where asked its swath cells.
    ``intervals``: the laser-on intervals; None: found in this read (the point times binned as
    the points stream by, each file split at its own gaps: :func:`_one_read`), for the
    segmentation to be made of (``Scanned.intervals``). The other arguments: as
    :func:`extract_tie_planes` takes them."""

    cfg = config or mission.config.planes
    laser_gap = mission.config.segment.laser_gap if intervals is None else 0.0
    with executing(mission, None, executor) as ex:
        if noise is None:
            noise = (
                measure_noise(mission, cfg, corrections, executor=ex)
                if cfg.from_data or cfg.noise > 0
                else {}
            )
        per_sensor = {s: derived_config(cfg, n.noise) for s, n in noise.items()}
        # the workers leave the patches' samples in a store; the selected tie planes' samples
        # are read back, the others never enter the main process
        folder = (
            Path(store) if store is not None else Path(tempfile.mkdtemp(prefix="mmsqa-samples-"))
        )
        own = [per_sensor.get(sensor, cfg) for sensor, _ in mission.all_files()]
        plan = cells if corrections is None else None
        threads = threads_for(ex, len(own))
        jobs = [
            ScanJob(
                str(mission.path),
                k,
                str(folder),
                c,
                None if coarse is None else coarse_planes_config(c, coarse),
                corrections,
                tuple(intervals or ()),
                plan,
                laser_gap,
                "" if decoded is None else str(decoded),
                threads,
                str(mission.all_files()[k][1]),
            )
            for k, c in enumerate(own)
        ]
        try:
            with share_mission(mission):
                scans = ex.map(scan_file, jobs, progress="planes")
                if intervals is None:
                    intervals, scans = _one_read(mission, scans, jobs, ex)
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
    return Scanned(
        scans,
        jobs,
        folder,
        noise,
        matching_config(cfg, noise),
        tuple(intervals),
        corrections,
        coarse,
    )


def tie_planes_of(
    mission: Mission,
    scanned: Scanned,
    segmentation: Segmentation,
    workers: int | None = None,
) -> TiePlanesResult:
    """Match the patches of a read into tie planes and select them with ``segmentation``;
    the selected ones' samples read back from the read's store, which is removed then."""

    scans = scanned.scans
    matching, coarse, folder = scanned.matching, scanned.coarse, scanned.folder
    try:
        files, stores = _sources(scans, segmentation.intervals)
        patches = [p for s in scans for p in s.patches]
        pair_map = process_map(workers or default_workers())  # forked: the patches stay here
        ties, ambiguous = match_patches(patches, matching, pair_map)
        selected = select_tie_planes(ties, matching, segmentation)
        load_samples([p for t in selected for p in t.patches], folder, stores=stores)
        coarse_selected: list[TiePlane] = []
        coarse_matching = None if coarse is None else coarse_planes_config(matching, coarse)
        if coarse_matching is not None:
            coarse_ties, _ = match_patches(
                [p for s in scans for p in s.coarse], coarse_matching, pair_map
            )
            coarse_selected = select_tie_planes(coarse_ties, coarse_matching, segmentation)
            load_samples([p for t in coarse_selected for p in t.patches], folder, "coarse", stores)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    # by control point, then file, each file's looks in their order
    observations = sorted((o for s in scans for o in s.control), key=lambda o: (o.control, o.file))
    seen = {o.control for o in observations if o.seen}
    ids = [] if mission.control is None else list(mission.control.ids)
    unseen = tuple(ids[c] for c in range(len(ids)) if c not in seen)
    levels = {s: n.noise for s, n in scanned.noise.items()}
    samples = AdjustmentData.from_planes(mission, selected, observations, files, levels)
    coarse_result = None
    if coarse_matching is not None:
        coarse_result = CoarseTies(
            tuple(coarse_selected),
            AdjustmentData.from_planes(mission, coarse_selected, observations, files, levels),
            coarse_matching,
        )
    thickness = reduce(CellThickness.merged, (s.thickness for s in scans), CellThickness())
    return TiePlanesResult(
        tuple(selected),
        len(ties),
        ambiguous,
        len(patches),
        tuple(observations),
        unseen,
        tuple(files),
        sum(s.points for s in scans),
        samples,
        matching,
        thickness,
        tuple({"file": s.path, **s.geometry.summary()} for s in scans if s.geometry),
        tuple(scanned.noise.values()),
        scanned.corrections,
        coarse_result,
        tuple(c for s in scans for c in s.cells),
        segmentation,
    )


def extract_tie_planes(
    mission: Mission,
    segmentation: Segmentation | None = None,
    config: PlanesConfig | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    store: str | Path | None = None,
    noise: Mapping[str, SensorNoise] | None = None,
    corrections: Corrections | None = None,
    coarse: CoarseConfig | None = None,
    cells: CellsPlan | None = None,
    decoded: Path | None = None,
) -> TiePlanesResult:
    """Extract planes per sensor and pass, match them into tie planes, select them, locate the
    control (section 3.1): :func:`scan_mission`, then :func:`tie_planes_of`. The files are
    scanned on ``executor`` (by default as the project's [execution] says, ``workers``
    overriding its number of local workers). The patches' samples wait in ``store`` (a folder,
    removed afterwards; a temporary one by default, which a Dask cluster's workers must be able
    to reach: give a folder on the shared file system).

    ``segmentation``: the trajectory's (by default
    :func:`mmsqa.segmentation.segments.segment_mission` makes it). The thresholds follow each
    sensor's ``noise`` (measured first by :func:`measure_noise` when not given and [planes]
    from_data is on). ``corrections``: extract on the geometry they give (a later round of
    coarse to fine); ``coarse``: also extract and match the coarse round's patches
    (:func:`mmsqa.planes.coarse.coarse_planes_config`), in the same read; ``cells``
    (:func:`mmsqa.qa.swath.cells_plan`): also gather the swath separation's cells of the
    points as delivered (``TiePlanesResult.cells``; not with ``corrections``). ``decoded``: the
    folder of the files' decoded copies (:mod:`mmsqa.io.decoded`): each file is read from its
    copy, or its copy written as it is read."""

    seg = segmentation if segmentation is not None else segment_mission(mission)
    with executing(mission, workers, executor) as ex:
        scanned = scan_mission(
            mission, seg.intervals, config, ex, store, noise, corrections, coarse, cells, decoded
        )
    return tie_planes_of(mission, scanned, seg, workers)


def _one_read(
    mission: Mission, scans: list[FileScan], jobs: list[ScanJob], ex: Executor
) -> tuple[list[tuple[float, float]], list[FileScan]]:
    """The laser-on intervals from the time bins of ``scans`` (read with the points, each file
    split at its own gaps: ``FileScan.own_starts``), and the scans as they would have been with
    the intervals known: where a file's own passes fall in distinct intervals, in order, they
    are those passes (its ``passes`` and, where the passes are told apart by time, its cells'
    numbered as the intervals); a file whose own passes do not (a gap in it that another file
    fills) is read again with the intervals. The same numbers as a read of the point times
    first, with one read of the files."""

    bins = TimeBins.of(mission, mission.config.segment.laser_gap)
    for s in scans:
        assert s.bins is not None
        bins = bins.merged(s.bins)
    intervals = bins.intervals(mission.path)
    again = []
    for i, s in enumerate(scans):
        number = pass_of(intervals, np.array(s.own_starts))  # the interval of each own pass
        if number.size and not ((number > 0).all() and (np.diff(number) > 0).all()):
            again.append(i)
            continue
        to = {j + 1: int(n) for j, n in enumerate(number)}
        plan = jobs[i].cells
        by_time = plan is not None and not plan.split  # its cells' pass is the interval then
        cells = [
            dataclasses.replace(c, pass_number=to[c.pass_number]) if by_time else c for c in s.cells
        ]
        scans[i] = dataclasses.replace(
            s, passes=tuple(to[p] for p in s.passes), cells=cells, bins=None, own_starts=()
        )
    if again:
        log.info(
            "%d file(s) have gaps that other files fill: read again with the laser-on intervals",
            len(again),
        )
        known = tuple(intervals)
        redone = ex.map(
            scan_file,
            [dataclasses.replace(jobs[i], intervals=known, laser_gap=0.0) for i in again],
            progress="planes (read again)",
        )
        for i, s in zip(again, redone, strict=True):
            scans[i] = s
    return intervals, scans
