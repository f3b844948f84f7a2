"""The apply stage: every point of every file corrected, the corrected trajectory and the
corrected calibration written beside them."""

from __future__ import annotations

import logging
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..adjustment.corrections import Corrections
from ..apply.correct import AppliedFile, apply_file, apply_trajectory
from ..errors import OutputError
from ..io.calibration import write_calibration
from ..project.mission import Mission, share_mission, task_mission
from ..project.provenance import write_record
from ..qa.cells import CellsPlan
from ..runtime.executing import corrected_room, executing, threads_for
from ..runtime.executors import Executor
from ..runtime.parallel import while_workers_run
from ..segmentation.segments import Segmentation

if TYPE_CHECKING:
    pass

__all__ = [
    "AppliedFile",
    "ApplyResult",
    "apply_corrections",
    "corrected_path",
    "corrected_paths",
    "TRAJECTORY_FILE",
    "CALIBRATION_FILE",
    "RECORD_FILE",
]

log = logging.getLogger(__name__)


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
        threads = threads_for(ex, len(chosen))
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
        "the calibration corrected by mmsqa: nominal calibration with the estimated corrections"
        + _held_note(corrections),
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


def _held_note(corrections: Corrections) -> str:
    """What the corrected calibration file says of a datum held (the vertical lever arms)."""
    if not np.isnan(corrections.sensor_std[:, 5]).any():
        return ""
    return (
        "\nlever_arm_m z: the sensors' common vertical lever arm is held at the installation"
        "\nvalue (the data cannot tell it from the trajectory height); only the differences"
        "\nbetween the sensors are estimated"
    )


def corrected_path(folder: Path, source: str | Path) -> Path:
    """Where :func:`apply_corrections` writes the corrected ``source`` in ``folder``."""
    return Path(folder) / "lidar" / Path(source).name


def corrected_paths(mission: Mission, folder: Path) -> list[Path]:
    """Every file :func:`apply_corrections` writes into ``folder`` for the mission's files."""
    lidar = [corrected_path(folder, p) for p in mission.paths()]
    return lidar + [folder / n for n in (TRAJECTORY_FILE, CALIBRATION_FILE, RECORD_FILE)]


def _check_free_space(folder: Path, inputs: list[Path]) -> None:
    """Refuse before writing when the folder's disk cannot hold the corrected files (about the
    inputs' size: the same points, compressed alike)."""
    folder.mkdir(parents=True, exist_ok=True)
    need = corrected_room(inputs)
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
