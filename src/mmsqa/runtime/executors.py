"""The executors that run a stage's per-file tasks: local processes on this machine, as many as a
memory budget holds, or the workers of a Dask cluster. Results come back in the order of the
items whatever the executor, and every task is deterministic, so results do not depend on the
number of workers."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, Protocol

from ..errors import ConfigError, WorkerError
from .ends import describe_item, resident
from .forkpool import POLL
from .parallel import R, T, default_workers, map_processes, single_threaded
from .signals import (
    check_stop,
    deferred,
    stop_requested,
)

__all__ = [
    "DaskExecutor",
    "Executor",
    "LocalExecutor",
    "MAIN_MEMORY",
    "WORKER_MEMORY",
    "closing",
    "make_executor",
    "parse_memory",
    "resident_memory",
]

log = logging.getLogger(__name__)


#: peak memory of one worker process on the per-file stages (plane extraction: 563 MB measured on
#: the city mission, whatever the file size, since files are read in chunks and split into tiles)
WORKER_MEMORY = 700 * 2**20


#: what the main process needs besides (mission, tie samples, the adjustment's normal equations)
MAIN_MEMORY = 1024 * 2**20


_UNITS = {
    "": 1,
    "B": 1,
    "K": 2**10,
    "KB": 2**10,
    "M": 2**20,
    "MB": 2**20,
    "G": 2**30,
    "GB": 2**30,
    "T": 2**40,
    "TB": 2**40,
    "KIB": 2**10,
    "MIB": 2**20,
    "GIB": 2**30,
    "TIB": 2**40,
}


def parse_memory(text: str, where: str = "--memory") -> int:
    """``"4GB"``, ``"512MB"``, ``"1.5G"`` (binary units) -> bytes."""
    import re

    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([A-Za-z]*)\s*", text)
    unit = m.group(2).upper() if m else None
    if m is None or unit not in _UNITS:
        raise ConfigError(
            where, f"memory budget {text!r} is not a size", "Write it like 4GB, 512MB or 1.5G"
        )
    return int(float(m.group(1)) * _UNITS[unit])


def resident_memory() -> int | None:
    """This process's resident memory now [bytes], where the system tells it (Linux)."""
    return resident(os.getpid()) or None


class Executor(Protocol):
    """Runs ``fn`` over ``items`` and returns the results in the order of the items."""

    def map(
        self, fn: Callable[[T], R], items: Iterable[T], progress: str | None = None
    ) -> list[R]: ...

    def describe(self) -> str: ...


class LocalExecutor:
    """Processes on this machine: ``workers`` (all cores by default), fewer if ``memory`` (bytes)
    does not hold that many workers besides the main process."""

    def __init__(self, workers: int | None = None, memory: int | None = None) -> None:
        self.workers = workers or default_workers()
        self.memory = memory
        if memory is not None:
            fit = self._beside(MAIN_MEMORY)
            if fit < 1:
                need = (MAIN_MEMORY + WORKER_MEMORY) / 2**30
                raise ConfigError(
                    "--memory",
                    f"a memory budget of {memory / 2**30:.2f} GB holds no worker: the "
                    f"main process and one worker need {need:.1f} GB",
                    "Give at least that",
                )
            self.workers = min(self.workers, fit)

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: str | None = None) -> list[R]:
        return map_processes(fn, items, self.fitting_workers(), progress, self.memory)

    def fitting_workers(self) -> int:
        """The workers that fit beside what the main process holds now: it grows with the
        mission (patches, samples, the adjustment), so the budget is checked again before every
        pool rather than only against the ``MAIN_MEMORY`` estimate."""
        if self.memory is None:
            return self.workers
        held = resident_memory() or MAIN_MEMORY
        fit = self._beside(held)
        if fit < 1:
            log.warning(
                "the main process holds %.2f GB of the %.2f GB memory budget: one worker "
                "runs in it, and the budget may be exceeded",
                held / 2**30,
                self.memory / 2**30,
            )
        return max(1, min(self.workers, fit))

    def threads_for(self, tasks: int) -> int:
        """Threads for each of ``tasks`` per-file tasks: one task runs in this process
        (:func:`map_processes`), which then decodes and encodes LAZ and works out its blocks of
        points on all the cores the workers would have had; tasks in forked workers take one
        (lazrs' threaded codec deadlocks after a fork)."""
        return self.fitting_workers() if tasks == 1 else 1

    def _beside(self, held: int) -> int:
        """How many workers the budget holds beside ``held`` bytes of the main process."""
        assert self.memory is not None, "only a budgeted executor asks"
        return int((self.memory - held) // WORKER_MEMORY)

    def describe(self) -> str:
        budget = "" if self.memory is None else f", memory budget {self.memory / 2**30:.2f} GB"
        return f"local, {self.workers} worker process(es){budget}"


class DaskExecutor:
    """The workers of the Dask cluster whose scheduler is at ``address`` (``tcp://host:8786``), or a
    ``distributed.Client`` already connected."""

    def __init__(self, address: str | object, timeout: float = 20.0) -> None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise ConfigError(
                "--scheduler",
                "running on a Dask cluster needs the package 'distributed'",
                "Install it with: pip install 'mmsqa[dask]'",
            ) from exc
        if isinstance(address, Client):
            self.client, self._own = address, False
        else:
            try:
                self.client, self._own = Client(str(address), timeout=f"{timeout}s"), True
            except OSError as exc:
                raise ConfigError(
                    "--scheduler",
                    f"no Dask scheduler answers at {address} ({exc})",
                    "Start one (dask scheduler; dask worker ADDRESS) or give its address",
                ) from exc
        self.address = str(getattr(self.client.scheduler, "address", address))

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: str | None = None) -> list[R]:
        from distributed import wait as wait_dask
        from tqdm import tqdm

        items = list(items)
        bar = tqdm(
            total=len(items),
            desc=progress,
            unit="file",
            disable=None if progress else True,
            leave=False,
        )
        futures: list = []
        try:
            with deferred():
                # pure=False: every item runs, even if two are equal
                futures = self.client.map(single_threaded, [fn] * len(items), items, pure=False)
                pending = set(futures)
                while pending and not stop_requested():
                    try:
                        done, pending = wait_dask(
                            list(pending), timeout=POLL, return_when="FIRST_COMPLETED"
                        )
                    except TimeoutError:
                        continue
                    bar.update(len(done))
            check_stop()
            for i, f in enumerate(futures):  # the first item's error, as one process meets it
                if f.status == "error":
                    raise _dask_error(f.exception(), items, i)
            return self.client.gather(futures)
        except BaseException:
            self.client.cancel(futures)
            raise
        finally:
            bar.close()

    def describe(self) -> str:
        workers = len(self.client.scheduler_info().get("workers", {}))
        return f"Dask cluster at {self.address}, {workers} worker(s)"

    def close(self) -> None:
        if self._own:
            self.client.close()


def _dask_error(exc: BaseException, items: list[Any], i: int) -> BaseException:
    """A task's error on the cluster; a task whose workers all died, said in words."""
    from distributed import KilledWorker

    if not isinstance(exc, KilledWorker):
        return exc
    doing = describe_item(items[i], i, len(items))
    return WorkerError(
        f"on the Dask cluster, every worker that ran {doing} died while running it "
        f"({exc.allowed_failures + 1} tries, the last on {exc.last_worker.address}), and the "
        "cluster gave it up. The workers' logs say why they died (memory, a crash); give each "
        "worker more memory, or run with fewer workers per machine"
    )


@contextmanager
def closing(executor: Executor) -> Iterator[Executor]:
    """``executor``, closed after the block if it can be (a Dask client it connected)."""
    try:
        yield executor
    finally:
        close = getattr(executor, "close", None)
        if close is not None:
            close()


def make_executor(
    workers: int | None = None, scheduler: str = "", memory: str = "", where: str = "--memory"
) -> Executor:
    """The executor that the command line and the project file ask for: a Dask cluster if a
    scheduler is named, local processes otherwise. ``where`` names the setting in messages."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers or None, parse_memory(memory, where) if memory else None)
