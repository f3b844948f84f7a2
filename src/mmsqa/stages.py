"""The stages of the procedure as verbs: each takes the mission (or the results before it) and
returns a frozen result; nothing here writes an output file except :func:`apply_corrections`,
whose output is the corrected files. The writers live in :mod:`mmsqa.report` and take results;
:func:`mmsqa.pipeline.run` composes both.

Settings: every verb reads its own section of the mission's config; ``config=`` replaces it for
one call (a frozen dataclass of :mod:`mmsqa.config`), and :meth:`mmsqa.Mission.with_settings`
changes the mission's.
"""

from __future__ import annotations

import dataclasses
import logging
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import reduce
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .adjustment.corrections import Corrections
from .adjustment.data import AdjustmentData
from .adjustment.result import AdjustmentResult
from .apply import AppliedFile
from .config import AdjustConfig, CoarseConfig, PlanesConfig, SegmentConfig, SeparationConfig
from .control import ControlObservation
from .errors import OutputError
from .io.calibration import write_calibration
from .io.decoded import DECODED_FOLDER
from .mission import Mission, share_mission, task_mission
from .parallel import Executor, closing, make_executor
from .planes.extract import CellThickness
from .planes.match import TiePlane
from .planes.noise import SensorNoise
from .provenance import write_record
from .segmentation import Segmentation
from .separation import CellsPlan, FileCells, GridFrame, SeparationResult

if TYPE_CHECKING:
    from .planes.scan import FileScan, ScanJob

__all__ = [
    "SegmentResult",
    "segment",
    "SourceFile",
    "TiePlanesResult",
    "extract_tie_planes",
    "adjust",
    "measure_noise",
    "CoarseTies",
    "AppliedFile",
    "ApplyResult",
    "apply_corrections",
    "executor_for",
    "decoded_folder",
    "decoded_copies",
    "swath_separation",
]

log = logging.getLogger(__name__)


# --- where the per-file work runs -------------------------------------------------------------


def executor_for(
    mission: Mission,
    workers: int | None = None,
    scheduler: str | None = None,
    memory: str | None = None,
) -> Executor:
    """The executor of a run: the command line's choices over the project file's [execution]."""
    ex = mission.config.execution
    budget = memory or ex.memory
    where = "--memory" if memory else f"{mission.path}: [execution] memory"
    return make_executor(
        workers or ex.workers, ex.scheduler if scheduler is None else scheduler, budget, where
    )


@contextmanager
def executing(
    mission: Mission, workers: int | None = None, executor: Executor | None = None
) -> Iterator[Executor]:
    """``executor``, or one made for this call (and closed after it)."""
    if executor is not None:
        yield executor
        return
    with closing(executor_for(mission, workers)) as made:
        yield made


# --- 1. segmentation --------------------------------------------------------------------------


@dataclass(frozen=True)
class SegmentResult:
    """The trajectory cut into segments by position accuracy (section 3.2)."""

    segmentation: Segmentation
    rows: tuple[dict[str, Any], ...]  #: one per segment: times, RMS, control in reach, flag
    config: SegmentConfig  #: the settings it was made with
    edited: Path | None = None  #: the hand-edited segments file it was read from


def segment(
    mission: Mission,
    config: SegmentConfig | None = None,
    edited: str | Path | None = None,
    intervals: Sequence[tuple[float, float]] | None = None,
) -> SegmentResult:
    """Segment the trajectory (section 3.2), or take a hand-edited segments file. The
    laser-on ``intervals`` where they are known (a run finds them in the planes stage's read:
    :func:`extract_tie_planes`); else the files' point times are read for them."""
    from .checks import check_accuracy_covers
    from .io.segments import read_segments
    from .segmentation import (
        availability,
        control_in_reach,
        describe_segments,
        laser_on_intervals,
        segment_mission,
    )

    cfg = config or mission.config.segment
    if intervals is None:
        intervals = laser_on_intervals(mission, cfg.laser_gap)
    intervals = list(intervals)
    check_accuracy_covers(mission, intervals)
    ctrl = control_in_reach(mission, cfg.control_radius)
    if edited is not None:
        seg = read_segments(edited, intervals, cfg.shortest)
        seg = Segmentation(seg.intervals, seg.segments, availability(ctrl))
    else:
        seg = segment_mission(mission, cfg, intervals, ctrl)
    rows = describe_segments(seg, mission.accuracy, ctrl, None, cfg.min_ties)
    return SegmentResult(seg, tuple(rows), cfg, None if edited is None else Path(edited))


# --- 2. tie planes and control ----------------------------------------------------------------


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
    #: per file: do its points fit its scanner's scan plane (:mod:`mmsqa.scangeometry`)
    geometry: tuple[dict[str, object], ...] = ()
    noise: tuple[SensorNoise, ...] = ()  #: every sensor's measured noise (the thresholds' source)
    corrections: Corrections | None = None  #: the geometry it was extracted on; None: delivered
    coarse: CoarseTies | None = None  #: the coarse round's tie planes, when asked for
    #: the smooth cells of every file as delivered, for the swath separation (gathered in the
    #: same read; empty when it is off, or extracted on corrected geometry)
    cells: tuple[FileCells, ...] = ()
    #: the segmentation it was extracted and selected with (made of this read's intervals
    #: where it was given a :data:`Segmenter`)
    segmentation: Segmentation | None = None


def _sources(
    scans: list[FileScan], intervals: Sequence[tuple[float, float]]
) -> tuple[list[SourceFile], list[int]]:
    """The sources of the scans: one per pass of each file (most files are one pass), in file
    order, and the file (sample store) of each. Renumbers the patches' and looks' ``file`` to
    their source, so that two passes in one file are two looks at a surface, as two files are."""
    from .segmentation import pass_of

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
    from .planes.noise import NoiseJob, probe_file, sensor_noise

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
    """The coarse round's tie planes, extracted in the same read (:mod:`mmsqa.rounds`)."""

    ties: tuple[TiePlane, ...]  #: selected, best first
    samples: AdjustmentData  #: the coarse adjustment's input
    config: PlanesConfig


#: what makes the segmentation of the laser-on intervals that a read found (a run's segment
#: stage: :func:`extract_tie_planes` reads the point times with the points)
Segmenter = Callable[[Sequence[tuple[float, float]]], Segmentation]


def extract_tie_planes(
    mission: Mission,
    segmentation: Segmentation | Segmenter | None = None,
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
    control (section 3.1). The files are scanned on ``executor`` (by default as the project's
    [execution] says, ``workers`` overriding its number of local workers). The patches' samples
    wait in ``store`` (a folder, removed afterwards; a temporary one by default, which a Dask
    cluster's workers must be able to reach: give a folder on the shared file system).

    The thresholds follow each sensor's ``noise`` (measured first by :func:`measure_noise` when
    not given and [planes] from_data is on). ``corrections``: extract on the geometry they give
    (a later round of coarse to fine); ``coarse``: also extract and match the coarse round's
    patches (:func:`mmsqa.planes.coarse.coarse_planes_config`), in the same read; ``cells``
    (:func:`cells_plan`): also gather the swath separation's cells of the points as delivered
    (``TiePlanesResult.cells``; not with ``corrections``). ``decoded``: the folder of the
    files' decoded copies (:func:`decoded_folder`): each file is read from its copy, or its copy
    written as it is read.

    ``segmentation``: the trajectory's (by default :func:`mmsqa.segmentation.segment_mission`
    reads it), or a :data:`Segmenter`: then the laser-on intervals are found in this read, the
    point times binned as the points stream by (:func:`_one_read`), and the segmentation made
    of them is ``TiePlanesResult.segmentation``."""
    from .parallel import default_workers, process_map
    from .planes.coarse import coarse_planes_config
    from .planes.match import match_patches
    from .planes.noise import derived_config, matching_config
    from .planes.scan import ScanJob, load_samples, scan_file
    from .planes.select import select_tie_planes
    from .segmentation import segment_mission

    cfg = config or mission.config.planes
    segmenter = (
        None if segmentation is None or isinstance(segmentation, Segmentation) else segmentation
    )
    if segmentation is None:
        segmentation = segment_mission(mission)
    known = segmentation.intervals if isinstance(segmentation, Segmentation) else ()
    laser_gap = mission.config.segment.laser_gap if segmenter is not None else 0.0
    with executing(mission, workers, executor) as ex:
        if noise is None:
            noise = (
                measure_noise(mission, cfg, corrections, executor=ex)
                if cfg.from_data or cfg.noise > 0
                else {}
            )
        per_sensor = {s: derived_config(cfg, n.noise) for s, n in noise.items()}
        matching = matching_config(cfg, noise)
        # the workers leave the patches' samples in a store; the selected tie planes' samples
        # are read back, the others never enter the main process
        folder = (
            Path(store) if store is not None else Path(tempfile.mkdtemp(prefix="mmsqa-samples-"))
        )
        own = [per_sensor.get(sensor, cfg) for sensor, _ in mission.all_files()]
        plan = cells if corrections is None else None
        threads = _threads_for(ex, len(own))
        jobs = [
            ScanJob(
                str(mission.path),
                k,
                str(folder),
                c,
                None if coarse is None else coarse_planes_config(c, coarse),
                corrections,
                known,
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
                if segmenter is not None:
                    intervals, scans = _one_read(mission, scans, jobs, ex)
                    segmentation = segmenter(intervals)
            assert isinstance(segmentation, Segmentation)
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
                load_samples(
                    [p for t in coarse_selected for p in t.patches], folder, "coarse", stores
                )
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    # by control point, then file, each file's looks in their order
    observations = sorted((o for s in scans for o in s.control), key=lambda o: (o.control, o.file))
    seen = {o.control for o in observations if o.seen}
    ids = [] if mission.control is None else list(mission.control.ids)
    unseen = tuple(ids[c] for c in range(len(ids)) if c not in seen)
    levels = {s: n.noise for s, n in noise.items()}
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
        tuple(noise.values()),
        corrections,
        coarse_result,
        tuple(c for s in scans for c in s.cells),
        segmentation,
    )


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
    from .planes.scan import scan_file
    from .segmentation import TimeBins, pass_of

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


# --- 3. the block adjustment ------------------------------------------------------------------


def adjust(
    mission: Mission,
    tie_planes: TiePlanesResult | AdjustmentData,
    segmentation: Segmentation,
    config: AdjustConfig | None = None,
    workers: int | None = None,
) -> AdjustmentResult:
    """The self-calibration block adjustment (sections 2-3): estimate the corrections from the
    tie planes and the control, and measure control and check points before and after.
    ``workers``: local processes that form the normal equations of a large problem (all cores
    by default); the result does not depend on their number."""
    from .adjustment.estimate import adjust_block
    from .parallel import default_workers, process_map, while_workers_run

    data = tie_planes.samples if isinstance(tie_planes, TiePlanesResult) else tie_planes
    n = workers or default_workers()
    return adjust_block(
        data,
        segmentation,
        mission.local_trajectory,
        mission.accuracy,
        mission.calibration,
        config or mission.config.adjust,
        process_map(n),
        n,
        lambda fn: while_workers_run(fn).result,
    )


# --- 4. apply ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ApplyResult:
    files: tuple[AppliedFile, ...]  #: every corrected point cloud written
    trajectory: Path | None  #: the corrected SBET
    folder: Path

    @property
    def points(self) -> int:
        return sum(f.points for f in self.files)

    @property
    def rms_shift(self) -> float:
        """RMS length of the corrections over all points [m]."""
        n = self.points
        return float(np.sqrt(sum(f.rms_shift**2 * f.points for f in self.files) / max(n, 1)))


def apply_corrections(
    mission: Mission,
    corrections: Corrections,
    folder: str | Path,
    files: Sequence[tuple[str, Path]] | None = None,
    workers: int | None = None,
    executor: Executor | None = None,
    cells: CellsPlan | None = None,
    segmentation: Segmentation | None = None,
    decoded: Path | None = None,
) -> ApplyResult:
    """Write the corrected point clouds (one per input file, same name, into ``folder``/lidar),
    the corrected trajectory (``folder``/trajectory.sbet) and the corrected calibration
    (``folder``/calibration.toml). ``files``: (sensor, path) pairs, all of the mission's by
    default. With ``cells``, the corrected points' cells for the swath separation are gathered
    as they are written (``AppliedFile.cells``; passes by ``segmentation``'s laser-on intervals
    unless ``cells.split`` says otherwise). ``decoded``: the folder of the files' decoded
    copies (:func:`decoded_folder`), which they are read from where complete."""
    from .apply import apply_trajectory
    from .parallel import while_workers_run

    folder = Path(folder)
    # one output a file, whichever sensors' points it holds
    chosen: dict[Path, list[str]] = {}
    for sensor, p in files if files is not None else mission.all_files():
        chosen.setdefault(Path(p), []).append(sensor)
    names = [p.name for p in chosen]
    if len(set(names)) != len(names):
        raise OutputError(f"{folder}: two input files share a name; give them distinct names")
    _check_free_space(folder, list(chosen))
    intervals = () if segmentation is None else tuple(segmentation.intervals)
    with share_mission(mission), executing(mission, workers, executor) as ex:
        threads = _threads_for(ex, len(chosen))
        jobs = [
            (
                str(mission.path),
                corrections,
                str(p),
                str(corrected_path(folder, p)),
                tuple(s),
                cells,
                intervals,
                "" if decoded is None else str(mission.decoded_copy(decoded, p)),
                threads,
            )
            for p, s in chosen.items()
        ]
        # the corrected trajectory written here while the workers write the corrected points
        written = while_workers_run(
            lambda: apply_trajectory(mission, corrections, folder / TRAJECTORY_FILE)
        )
        try:
            done = ex.map(_apply_job, jobs, progress="apply")
        finally:
            written.cancel()
    traj = written.result()
    write_calibration(
        folder / CALIBRATION_FILE,
        corrections.calibrated(mission.calibration),
        "the calibration corrected by mmsqa: nominal calibration with the estimated corrections",
    )
    write_record(
        folder / RECORD_FILE,
        mission.config.adjust,
        project=str(mission.path),
        files=[str(d.target) for d in done],
        points=sum(d.points for d in done),
        trajectory=str(traj),
    )
    return ApplyResult(tuple(done), traj, folder)


#: what apply_corrections writes into its folder beside lidar/ (the input files' names)
TRAJECTORY_FILE, CALIBRATION_FILE, RECORD_FILE = (
    "trajectory.sbet",
    "calibration.toml",
    "apply-run.toml",
)


def corrected_path(folder: Path, source: str | Path) -> Path:
    """Where :func:`apply_corrections` writes the corrected ``source`` in ``folder``."""
    return Path(folder) / "lidar" / Path(source).name


def corrected_paths(mission: Mission, folder: Path) -> list[Path]:
    """Every file :func:`apply_corrections` writes into ``folder`` for the mission's files."""
    lidar = [corrected_path(folder, p) for p in mission.paths()]
    return lidar + [folder / n for n in (TRAJECTORY_FILE, CALIBRATION_FILE, RECORD_FILE)]


#: the corrected files take about as much room as the inputs; this much more is asked for
FREE_MARGIN = 1.1


def _corrected_room(inputs: Sequence[Path]) -> int:
    """[bytes] what the corrected files of ``inputs`` take, about: their size, with the margin."""
    return int(FREE_MARGIN * sum(p.stat().st_size for p in inputs))


def _check_free_space(folder: Path, inputs: list[Path]) -> None:
    """Refuse before writing when the folder's disk cannot hold the corrected files (about the
    inputs' size: the same points, compressed alike)."""
    folder.mkdir(parents=True, exist_ok=True)
    need = _corrected_room(inputs)
    free = shutil.disk_usage(folder).free
    if free < need:
        raise OutputError(
            f"{folder}: the corrected files need about {need / 2**20:,.0f} MB and the disk has "
            f"{free / 2**20:,.0f} MB free; free some space or choose another output folder"
        )


def _apply_job(
    job: tuple[
        str,
        Corrections,
        str,
        str,
        tuple[str, ...],
        CellsPlan | None,
        tuple[tuple[float, float], ...],
        str,
        int,
    ],
) -> AppliedFile:
    from .apply import apply_file

    project, corrections, path, target, sensors, cells, intervals, decoded, threads = job
    return apply_file(
        task_mission(project),
        corrections,
        Path(path),
        Path(target),
        threads,
        sensors,
        cells,
        intervals,
        Path(decoded) if decoded else None,
    )


def _threads_for(executor: Executor, tasks: int) -> int:
    """Threads for each of ``tasks`` per-file tasks on ``executor``: all its cores for a task
    that runs alone in this process (a mission of one file), else one
    (:meth:`mmsqa.parallel.LocalExecutor.threads_for`; one on a cluster)."""
    threads_for = getattr(executor, "threads_for", None)
    return int(threads_for(tasks)) if threads_for is not None else 1


#: [bytes] free space a run's decoded copies leave on their disk, beyond the corrected files
DECODED_HEADROOM = 2**30


@contextmanager
def decoded_copies(mission: Mission, root: Path, executor: Executor) -> Iterator[Path | None]:
    """:func:`decoded_folder` for the block, removed after it (an error or a stop included;
    after the last read, :func:`release_copies` removes it sooner)."""
    folder = decoded_folder(mission, root, executor)
    try:
        yield folder
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def release_copies(folder: Path | None) -> Callable[[], None]:
    """Remove the decoded copies in ``folder`` (none: nothing) beside the work that follows the
    last read, in a thread: unlinking gigabytes of files costs the kernel seconds (a day's
    mission: 3.3 GB, 1.3 to 3 s) that the swath separation and the report need not wait for.
    Returns the wait for it (call it before the run's record says the run is done)."""
    if folder is None:
        return lambda: None
    import threading

    removal = threading.Thread(
        target=shutil.rmtree,
        args=(folder,),
        kwargs={"ignore_errors": True},
        name="mmsqa: removing the decoded copies",
    )
    removal.start()
    return removal.join


def decoded_folder(mission: Mission, root: Path, executor: Executor) -> Path | None:
    """Where a run keeps its LAZ files' decoded copies (:mod:`mmsqa.io.decoded`): ``root``'s
    DECODED_FOLDER, emptied of an earlier run's. None (every read decodes): [execution]
    decoded_copy is off, the files are read on a cluster (whose workers would fetch the
    copies over the network), the output folder is on a file system held in memory (tmpfs:
    the copies would hold the mission in memory), or its disk cannot hold the copies beside
    the corrected files with DECODED_HEADROOM to spare (both logged)."""
    from .io.decoded import copy_size, in_memory
    from .io.las import LasSource
    from .parallel import LocalExecutor

    folder = Path(root) / DECODED_FOLDER
    shutil.rmtree(folder, ignore_errors=True)  # a crashed run's: never taken for this one's
    if not mission.config.execution.decoded_copy or not isinstance(executor, LocalExecutor):
        return None
    need = 0
    for p in mission.paths():
        with LasSource.open(p, threads=False) as src:
            if src.header.are_points_compressed:
                need += copy_size(src.header)
    outputs = _corrected_room(mission.paths())
    if need == 0:
        return None
    Path(root).mkdir(parents=True, exist_ok=True)
    if in_memory(root):
        log.info(
            "every read decodes the LAZ files: %s is held in memory, and their decoded "
            "copies would take %s MB of it",
            root,
            f"{need / 2**20:,.0f}",
        )
        return None
    free = shutil.disk_usage(root).free
    if free < need + outputs + DECODED_HEADROOM:
        log.info(
            "every read decodes the LAZ files: their decoded copies would take %s MB and "
            "%s has %s MB free beside the corrected files",
            f"{need / 2**20:,.0f}",
            root,
            f"{(free - outputs) / 2**20:,.0f}",
        )
        return None
    log.info(
        "the files' decoded points are kept in %s for the later reads (%s MB, removed at "
        "the end of the run)",
        folder,
        f"{need / 2**20:,.0f}",
    )
    return folder


# --- 5. swath separation ----------------------------------------------------------------------


def cells_plan(mission: Mission, config: SeparationConfig | None = None) -> CellsPlan | None:
    """The swath separation's grid over the mission's files and how passes are told apart;
    None where separation is off or the point CRS is not projected (a separation is a length;
    logged)."""
    from .io.las import extent
    from .separation import CellsPlan, grid_frame

    cfg = config or mission.config.separation
    if not cfg.enabled:
        return None
    try:
        frame = grid_frame(
            *extent(mission.paths()), cfg, mission.point_crs.crs, mission.point_crs.z_to_metre
        )
    except ValueError as exc:
        log.warning("no swath separation: %s", exc)
        return None
    return CellsPlan(frame, cfg, _split(mission, cfg))


def separation_of(
    plan: CellsPlan, cells: Sequence[FileCells], when: str, threads: int = 1
) -> SeparationResult:
    """The swath separation of one state ("before", "after") from the files' smooth cells, its
    pairs of files on ``threads`` threads."""
    from .separation import separations

    cells = sorted(cells, key=lambda c: (c.file, c.pass_number))
    if plan.split and all(c.pass_number == 0 for c in cells):  # the files do not set it
        log.info("no file sets %s: one pass per file", plan.split)
        cells = [dataclasses.replace(c, pass_number=c.file + 1) for c in cells]
    return separations(cells, plan.frame, plan.config, when, threads)


def swath_separation(
    mission: Mission,
    files: Sequence[SourceFile],
    corrected: Path | None = None,
    executor: Executor | None = None,
    config: SeparationConfig | None = None,
    segmentation: Segmentation | None = None,
) -> tuple[SeparationResult, ...]:
    """How far the passes and sensors lie apart on smooth surfaces (:mod:`mmsqa.separation`),
    every file read for it: the input ``files`` ("before") and, with ``corrected`` (the folder
    apply_corrections wrote), the same files corrected ("after"). A file that is several of
    ``files`` (passes) is split by ``segmentation``'s laser-on intervals. Empty where
    :func:`cells_plan` is None. (The full run gathers the cells where the planes stage and apply
    read the points: :func:`separation_of`.)"""
    plan = cells_plan(mission, config)
    if plan is None or not files:
        return ()
    frame, cfg, split = plan
    # one job per file and sensor; a file of several passes (laser-on intervals) is split by
    # time, a file of several scanners by their channels
    by_source: dict[tuple[str, str], list[SourceFile]] = {}
    for f in files:
        by_source.setdefault((f.path, f.sensor), []).append(f)
    jobs = []
    for k, ((path, sensor), fs) in enumerate(by_source.items()):
        by_time = not split and len(fs) > 1 and segmentation is not None
        channel = mission.channel(sensor)
        jobs.append(
            _CellsJob(
                path,
                k,
                sensor,
                fs[0].pass_number or k + 1,
                frame,
                cfg,
                split,
                str(mission.path) if by_time or channel is not None else "",
                tuple(segmentation.intervals) if by_time and segmentation else (),
                -1 if channel is None else channel,
            )
        )
    states = [jobs]
    if corrected is not None:
        states.append([j._replace(path=str(corrected_path(corrected, j.path))) for j in jobs])
    out = []
    with executing(mission, None, executor) as ex:
        for when, state in zip(("before", "after"), states, strict=False):
            parts = ex.map(_cells_job, state, progress=f"separation {when}")
            out.append(separation_of(plan, [c for part in parts for c in part], when))
    return tuple(out)


def _split(mission: Mission, cfg: SeparationConfig) -> str:
    """The LAS dimension that tells passes apart within a file ("": the files' own passes):
    ``[separation] passes``; "auto" is the laser-on intervals with a trajectory and the
    point_source_id (the flight line's) without one."""
    if cfg.passes == "auto":
        return "" if mission.trajectory is not None else "point_source_id"
    return "" if cfg.passes == "file" else cfg.passes


class _CellsJob(NamedTuple):
    """One file of the swath separation (what goes to a worker)."""

    path: str
    file: int
    sensor: str
    pass_number: int
    frame: GridFrame
    config: SeparationConfig
    split: str  #: a LAS dimension that tells passes apart, or ""
    #: the project, when its time base splits the file (by ``intervals``, the laser-on
    #: intervals) or its sensors (by ``channel``, the LAS scanner_channel; -1: all points)
    project: str = ""
    intervals: tuple[tuple[float, float], ...] = ()
    channel: int = -1


def _cells_job(job: _CellsJob) -> list[FileCells]:
    from .segmentation import pass_of
    from .separation import file_cells, pass_groups

    group = None
    if job.project:
        mission = task_mission(job.project)

        def group(src: Any, chunk: Any) -> Any:
            by_time = None
            if job.intervals:
                by_time = pass_of(
                    job.intervals, mission.point_times(src, np.asarray(chunk.gps_time))
                )
            passes = pass_groups(chunk, job.split, by_time, job.pass_number)
            if job.channel >= 0:  # the points of other scanners are left out (-1)
                passes = np.where(np.asarray(chunk.scanner_channel) == job.channel, passes, -1)
            return passes

    return file_cells(
        Path(job.path),
        job.file,
        job.sensor,
        job.pass_number,
        job.frame,
        job.config,
        job.split,
        group,
    )
