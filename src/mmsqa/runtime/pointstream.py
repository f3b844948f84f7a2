"""Stream a mission's points: read in chunks, align times, move to the local frame, invert the
georeferencing back to scanner-frame vectors with the nominal calibration.

The per-point work runs in blocks of ``BLOCK`` points (small enough to stay in the processor's
caches) on a pool of threads (:func:`block_pool`), or in the calling thread where there is one
worker: a fresh thread sets PROJ up again for itself (90 ms, for every file read), and one thread
gains nothing. numpy releases the GIL only inside its array loops, so the threads gain little
(about 4% on 2 cores); the parallelism that pays is one process per file (:mod:`mmsqa.runtime.parallel`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import laspy
import numpy as np
from numpy.typing import NDArray

from ..adjustment.corrections import Corrections
from ..core.georeference import SensorCalibration, correction_shift, scanner_vectors
from ..core.local_trajectory import LocalTrajectory, Pose
from ..core.rotation import euler_zyx
from ..io.las import DEFAULT_CHUNK, LasSource, xyz_of
from ..project.mission import Mission

__all__ = [
    "PointBatch",
    "stream_points",
    "georeferenced",
    "BLOCK",
    "corrected_local",
    "correction_shift_of",
    "block_pool",
]

BLOCK = 65536


class _InThisThread(Executor):
    """An executor that runs each task at once, in the thread that submits it."""

    def submit(self, fn: Callable[..., object], /, *args: object, **kwargs: object) -> Future:
        done: Future = Future()
        try:
            done.set_result(fn(*args, **kwargs))
        except Exception as exc:  # handed back by result(), as a pool's would (a stop goes on up)
            done.set_exception(exc)
        return done


def block_pool(workers: int) -> Executor:
    """Threads for the per-point blocks: a pool of ``workers``, or with one the calling thread
    (the PROJ transformers it has set up already serve it; a pool's fresh thread would set them
    up again, 90 ms a file)."""
    return ThreadPoolExecutor(workers) if workers > 1 else _InThisThread()


@dataclass(frozen=True)
class PointBatch:
    """One chunk of one file, in every form the stages need."""

    sensor: str
    path: Path
    #: the chunk as read (every dimension, or those ``stream_points`` was asked for)
    points: laspy.ScaleAwarePointRecord
    time: NDArray[np.float64]  #: (N,) trajectory seconds
    local: NDArray[np.float64]  #: (N, 3) [m], local ENU
    xyz: NDArray[np.float64] = field(repr=False)  #: (N, 3) as read, in the file's CRS units
    trajectory: LocalTrajectory = field(repr=False)
    calibration: SensorCalibration = field(repr=False)  #: the sensor's nominal calibration
    #: (N, 3) [m] the scanner-frame vectors of all, where they were worked out with the batch
    vectors: NDArray[np.float64] | None = field(default=None, repr=False)

    @property
    def scanner(self) -> NDArray[np.float64]:
        """(N, 3) [m] scanner-frame vectors (nominal calibration) of every point."""
        return self.vectors if self.vectors is not None else self.scanner_at(slice(None))

    def scanner_at(self, index: NDArray[np.int64] | slice) -> NDArray[np.float64]:
        """The scanner-frame vectors of the points ``index`` alone: the same numbers as
        ``scanner[index]`` (the inversion works point by point), for a stage that needs them
        of a few (the planes stage: its patches' samples, the points near control)."""
        if self.vectors is not None:
            return self.vectors[index]
        return scanner_vectors(
            self.trajectory, self.calibration, self.time[index], self.local[index]
        )

    def pose(self, index: NDArray[np.int64] | slice = slice(None)) -> Pose:
        """Vehicle poses at the times of the points ``index`` (all by default), on demand."""
        return self.trajectory.pose_at(self.time[index], self.path)


def stream_points(
    mission: Mission,
    sensor: str,
    path: Path,
    chunk_size: int = DEFAULT_CHUNK,
    workers: int | None = None,
    scanner: bool = True,
    only: tuple[str, ...] = (),
    decoded: Path | None = None,
    keep: bool = False,
) -> Iterator[PointBatch]:
    """Yield :class:`PointBatch` chunks of one file, the points of ``sensor`` (all but those of
    other scanner channels when it has one); never holds more than one chunk.

    ``workers``: threads for the per-point work and LAZ decompression (all cores by default; 1 in
    worker processes that each stream their own files). ``scanner``: work out every point's
    scanner vector with the batch; False: on demand (:meth:`PointBatch.scanner_at`).
    ``only``: the dimensions to decompress besides x, y, z and the GPS time (all by default;
    :meth:`mmsqa.io.las.LasSource.open`), for a stage that needs few of them. ``decoded``,
    ``keep``: the file's decoded copy, read from where it is complete, else (``keep``) written
    as the file is read (:meth:`mmsqa.io.las.LasSource.open`).
    """
    workers = workers or os.cpu_count() or 1
    channel = mission.channel(sensor)
    if only:
        only = ("z", "gps_time", *only)
    with (
        LasSource.open(path, only=only, threads=workers > 1, decoded=decoded, keep=keep) as src,
        block_pool(workers) as pool,
    ):
        src.require_gps_time()
        if channel is not None:
            src.require_scanner_channel(sensor)
        for points in src.chunks(chunk_size):
            if channel is not None:
                points = points[np.asarray(points.scanner_channel) == channel]
                if len(points) == 0:  # a stretch of the file that is another scanner's
                    continue
            yield georeferenced(mission, sensor, src, points, pool, scanner)


def georeferenced(
    mission: Mission,
    sensor: str,
    src: LasSource,
    points: laspy.ScaleAwarePointRecord,
    pool: Executor,
    scanner: bool = True,
) -> PointBatch:
    """``points`` of ``src``, all of ``sensor``: their times, local coordinates and (with
    ``scanner``) scanner-frame vectors, worked out in blocks on ``pool``."""
    calib = mission.calibration[sensor]
    traj = mission.local_trajectory
    t = mission.point_times(src, np.asarray(points.gps_time))
    traj.check_times(t, src.path)
    xyz = xyz_of(points)
    local = np.empty_like(xyz)
    vectors = np.empty_like(xyz) if scanner else None
    jobs = [
        pool.submit(
            _block,
            mission,
            traj,
            calib,
            t[a:b],
            xyz[a:b],
            local[a:b],
            None if vectors is None else vectors[a:b],
        )
        for a, b in _blocks(len(t))
    ]
    for job in jobs:
        job.result()
    return PointBatch(sensor, src.path, points, t, local, xyz, traj, calib, vectors)


def correction_shift_of(
    mission: Mission,
    sensor: str,
    t: NDArray[np.float64],
    local: NDArray[np.float64],
    corrections: Corrections,
    scanner: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """How far ``corrections`` move the points ``local`` (N, 3) [m] of ``sensor`` at times ``t``
    (:func:`mmsqa.core.georeference.correction_shift`; their scanner vectors recovered from them
    first, unless given). Without scanner vectors, where the corrections are the calibration's
    boresight and lever arm and the trajectory's position (no scanner, attitude or latency
    correction), in one compiled pass (:meth:`mmsqa.core.local_trajectory.LocalTrajectory.plain_shift`:
    the same formula, the last bits of its 3 x 3 products its own)."""

    traj = mission.local_trajectory
    calib = mission.calibration[sensor]
    corr = corrections.sensor_correction(sensor)
    plain = corr.range_offset == 0.0 and corr.scan_scale == 0.0 and corr.latency == 0.0
    if scanner is None and plain and not corrections.attitude.any():
        mount = euler_zyx(corr.boresight) @ calib.matrix  # as georeference._model forms it
        # the position correction interpolated in the same pass, where it is on a grid
        nodes = corrections.position_nodes(t)
        return traj.plain_shift(
            t,
            local,
            calib.lever_arm,
            calib.matrix,
            corr.lever_arm,
            mount,
            corrections.position_at(t) if nodes is None else nodes,
        )
    if scanner is None:
        scanner = np.empty_like(local)
        scanner_vectors(traj, calib, t, local, out=scanner)
    moving = traj.point_velocity(t, local) if corr.latency != 0.0 else None
    return correction_shift(
        scanner,
        local,
        traj.pose_near(t),
        calib,
        corr,
        corrections.position_at(t),
        corrections.attitude_at(t),
        moving,
    )


def corrected_local(
    mission: Mission,
    sensor: str,
    t: NDArray[np.float64],
    local: NDArray[np.float64],
    corrections: Corrections,
    scanner: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The points ``local`` as ``corrections`` move them (:func:`correction_shift_of`)."""
    return local + correction_shift_of(mission, sensor, t, local, corrections, scanner)


def _blocks(n: int) -> list[tuple[int, int]]:
    return [(a, min(a + BLOCK, n)) for a in range(0, n, BLOCK)]


def _block(
    mission: Mission,
    traj: LocalTrajectory,
    calib: SensorCalibration,
    t: NDArray[np.float64],
    xyz: NDArray[np.float64],
    local: NDArray[np.float64],
    scanner: NDArray[np.float64] | None,
) -> None:
    """One block: CRS -> local frame, then back to scanner-frame vectors (results in place;
    ``scanner`` None: the local frame only)."""
    mission.point_crs.to_local(mission.frame, xyz[:, 0], xyz[:, 1], xyz[:, 2], out=local)
    if scanner is not None:
        scanner_vectors(traj, calib, t, local, out=scanner)
