"""Where a run's per-file work runs: the executor the command line and the project file ask
for, the threads a task may take, and the LAZ files' decoded copies that the later reads use."""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from ..io.decoded import DECODED_FOLDER, copy_size, in_memory
from ..io.las import LasSource
from ..project.mission import Mission
from ..runtime.executors import Executor, LocalExecutor, closing, make_executor

if TYPE_CHECKING:
    pass

__all__ = [
    "executor_for",
    "executing",
    "threads_for",
    "corrected_room",
    "FREE_MARGIN",
    "DECODED_HEADROOM",
    "decoded_copies",
    "release_copies",
    "decoded_folder",
]

log = logging.getLogger(__name__)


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


#: the corrected files take about as much room as the inputs; this much more is asked for
FREE_MARGIN = 1.1


def corrected_room(inputs: Sequence[Path]) -> int:
    """[bytes] what the corrected files of ``inputs`` take, about: their size, with the margin."""
    return int(FREE_MARGIN * sum(p.stat().st_size for p in inputs))


def threads_for(executor: Executor, tasks: int) -> int:
    """Threads for each of ``tasks`` per-file tasks on ``executor``: all its cores for a task
    that runs alone in this process (a mission of one file), else one
    (:meth:`mmsqa.runtime.executors.LocalExecutor.threads_for`; one on a cluster)."""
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

    folder = Path(root) / DECODED_FOLDER
    shutil.rmtree(folder, ignore_errors=True)  # a crashed run's: never taken for this one's
    if not mission.config.execution.decoded_copy or not isinstance(executor, LocalExecutor):
        return None
    need = 0
    for p in mission.paths():
        with LasSource.open(p, threads=False) as src:
            if src.header.are_points_compressed:
                need += copy_size(src.header)
    outputs = corrected_room(mission.paths())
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
