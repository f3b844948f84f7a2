"""Work side by side on this machine's processes: a function over independent items (files,
tiles, blocks of the adjustment) on forked workers, in the order of the items
(:func:`map_processes`, on :mod:`mmsqa.runtime.forkpool`), closures called on forked processes,
and work this process does while it only waits for its workers (:func:`while_workers_run`).
Processes, not threads: the LAZ codec holds the GIL while it decompresses. Every task runs
BLAS on one thread, so results do not depend on the number of workers."""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable, Iterable, Sequence
from functools import partial
from typing import Any, Generic, TypeVar

from ..compiled import load_runtime
from ..errors import WorkerError
from .forkpool import POLL, fork_map
from .signals import check_stop, deferred, stop_requested

log = logging.getLogger(__name__)

__all__ = [
    "map_processes",
    "call_forked",
    "default_workers",
    "while_workers_run",
    "Beside",
]

_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
T = TypeVar("T")
R = TypeVar("R")


def single_threaded(fn: Callable[[T], R], item: T) -> R:
    """``fn(item)`` with BLAS on one thread. A thread pool inside a task would compete with the
    other workers, and BLAS sums in an order that depends on its thread count: with one thread
    everywhere (main process, forked, spawned or Dask workers) every task gives the same bits."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return fn(item)


def before_fork() -> None:
    """Set up here, once, what every forked process would otherwise set up for itself:
    numba's code generator (:func:`mmsqa.compiled.load_runtime`, a third of a second a
    process; a run forks some thirty)."""

    load_runtime()


class Beside(Generic[R]):
    """Work this process does the next time it only waits for its forked workers
    (:func:`while_workers_run`)."""

    def __init__(self, fn: Callable[[], R]) -> None:
        self.fn = fn
        self.ran = False
        self.value: R | None = None
        self.error: Exception | None = None

    def run(self) -> None:
        self.ran = True
        try:
            self.value = self.fn()
        except Exception as exc:  # handed on by result(), where the work's outcome is asked for
            self.error = exc
            log.debug("work beside the workers failed: %s", exc)

    def result(self) -> R:
        """What the work returned: done now if no workers gave it the time (one worker, a
        cluster); its error raised here."""
        self.cancel()
        if not self.ran:
            self.run()
        if self.error is not None:
            raise self.error
        return self.value  # type: ignore[return-value]

    def cancel(self) -> None:
        """Not to be done beside later workers (a stage that ends, or fails, before it ran)."""
        if self in _WHILE_WAITING:
            _WHILE_WAITING.remove(self)


#: what this process does the next time it waits for forked workers (:func:`while_workers_run`)
_WHILE_WAITING: list[Beside[Any]] = []


def while_workers_run(fn: Callable[[], R]) -> Beside[R]:
    """Run ``fn`` once in this process, the next time its forked workers work and it only waits
    for them, where it takes a little of a busy core's time rather than adding its own to the
    run's: work of its own (the corrected trajectory, written while the workers write the
    corrected points), or set-up that every process forked later inherits instead of doing it
    itself. ``result()`` hands its value or its error on, doing it then if it has not run."""
    work = Beside(fn)
    _WHILE_WAITING.append(work)
    return work


def _while_waiting() -> None:
    while _WHILE_WAITING:
        _WHILE_WAITING.pop(0).run()


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def map_processes(
    fn: Callable[[T], R],
    items: Iterable[T],
    workers: int | None = None,
    progress: str | None = None,
    budget: int | None = None,
) -> list[R]:
    """``[fn(item) for item in items]`` on ``workers`` processes (all cores by default), in order.

    ``fn`` must be a module-level function; with one worker, or one item, it runs in this process.
    ``progress``: a label for a progress bar over the items (shown on a terminal only).
    ``budget`` [bytes]: the run's memory budget, to tell a worker killed for memory from another.
    A task's error is raised here as it was raised there; a worker that ends without its result
    is a :class:`~mmsqa.errors.WorkerError` within a second, never a wait.
    """
    from tqdm import tqdm

    items = list(items)
    workers = min(workers or default_workers(), len(items)) if items else 1
    bar = tqdm(
        total=len(items),
        desc=progress,
        unit="file",
        disable=None if progress else True,
        leave=False,
    )
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    try:
        if workers <= 1:
            out = []
            for item in items:
                check_stop()
                out.append(single_threaded(fn, item))
                bar.update()
            return out
        os.environ.update(_ONE_THREAD)  # one process per core: no thread pools inside them
        if "fork" not in multiprocessing.get_all_start_methods():
            return _spawned(fn, items, workers, bar.update)
        # forked: no `if __name__ == "__main__"` guard needed in the caller's script, the items
        # inherited rather than pickled, and no thread pools in the workers (LAZ single-threaded)
        before_fork()
        return fork_map(
            partial(single_threaded, fn), items, workers, bar.update, _while_waiting, budget
        )
    finally:
        bar.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _spawned(
    fn: Callable[[T], R], items: list[T], workers: int, done: Callable[[int], None]
) -> list[R]:
    """Where processes cannot be forked (Windows): the standard library's pool of spawned
    processes. A broken pool is said in words; a hang of its shutdown is not ruled out there."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    with deferred(), ProcessPoolExecutor(workers) as pool:
        futures = [pool.submit(single_threaded, fn, item) for item in items]
        pending = set(futures)
        try:
            while pending and not stop_requested():
                finished, pending = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
                for f in finished:
                    f.result()  # a task's exception goes on from here
                done(len(finished))
        except BrokenProcessPool as exc:
            raise WorkerError(
                f"a worker process ended without its result ({exc}). Run with "
                "--workers 1 to see the step's own error"
            ) from exc
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    check_stop()
    return [f.result() for f in futures]


def process_map(workers: int) -> Callable[[Callable[[T], R], Sequence[T]], list[R]] | None:
    """A ``map(fn, items)`` over ``workers`` forked processes, for work whose state the
    processes inherit (the adjustment's blocks: :data:`mmsqa.adjustment.solve.BlockMap`); None
    with one worker or where processes cannot be forked (the work then runs in this process)."""
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return None

    def forked(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
        return map_processes(fn, items, workers)

    return forked


#: the closures of the call whose forked processes run them (only an index goes out)
_THUNKS: Sequence[Callable[[], object]] = ()


def _call_thunk(i: int) -> object:
    return _THUNKS[i]()


def call_forked(thunks: Sequence[Callable[[], R]], workers: int) -> list[R]:
    """``[f() for f in thunks]`` on ``workers`` forked processes, which inherit the closures
    (figures drawn side by side: nothing but the result is pickled); here, one after another,
    with one worker or where processes cannot be forked."""
    global _THUNKS
    forked = process_map(workers)
    if forked is None or len(thunks) < 2:
        return [f() for f in thunks]
    _THUNKS = thunks
    try:
        return forked(_call_thunk, range(len(thunks)))  # type: ignore[arg-type]
    finally:
        _THUNKS = ()
