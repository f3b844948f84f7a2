"""Parallel execution over independent pieces (files, tiles).

Two executors run the same module-level task functions:

* :class:`LocalExecutor`, the default: processes on this machine, all cores unless told
  otherwise, as many as a memory budget allows. Processes, not threads: the LAZ codec holds the
  GIL while it decompresses, so only processes use all cores for a stream of LAZ files.
* :class:`DaskExecutor`: the workers of a Dask cluster (``--scheduler ADDRESS``), for missions
  that outgrow one machine. The tasks carry file paths, so every worker reads its data where it
  is (a shared file system); the package ``distributed`` is needed only here
  (``pip install 'mmsqa[dask]'``).

Results come back in the order of the items whatever the executor, and every task is
deterministic, so results do not depend on the number of workers.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_ready
from typing import Any, Generic, Protocol, TypeVar

from ..errors import ConfigError, WorkerError
from .ends import describe_item, how_it_ended, oom_kills
from .forkpool import GRACE, POLL, die_with_parent, fork_map
from .signals import (
    check_stop,
    clear_stop,
    deferred,
    install_stop_handlers,
    request_stop,
    stop_requested,
)

log = logging.getLogger(__name__)

__all__ = [
    "map_processes",
    "call_forked",
    "Background",
    "Pending",
    "default_workers",
    "while_workers_run",
    "Beside",
    "request_stop",
    "check_stop",
    "clear_stop",
    "install_stop_handlers",
    "Executor",
    "LocalExecutor",
    "DaskExecutor",
    "make_executor",
    "parse_memory",
    "WORKER_MEMORY",
    "MAIN_MEMORY",
]

_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
T = TypeVar("T")
R = TypeVar("R")


def _single_threaded(fn: Callable[[T], R], item: T) -> R:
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
    from ..compiled import load_runtime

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
                out.append(_single_threaded(fn, item))
                bar.update()
            return out
        os.environ.update(_ONE_THREAD)  # one process per core: no thread pools inside them
        if "fork" not in multiprocessing.get_all_start_methods():
            return _spawned(fn, items, workers, bar.update)
        # forked: no `if __name__ == "__main__"` guard needed in the caller's script, the items
        # inherited rather than pickled, and no thread pools in the workers (LAZ single-threaded)
        before_fork()
        return fork_map(
            partial(_single_threaded, fn), items, workers, bar.update, _while_waiting, budget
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
        futures = [pool.submit(_single_threaded, fn, item) for item in items]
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


class Pending(Generic[R]):
    """What :meth:`Background.start` hands back: the work's result once it is joined."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._done = False
        self._value: R | None = None

    def _set(self, value: R) -> None:
        self._done, self._value = True, value

    def result(self) -> R:
        """The value the work returned (after :meth:`Background.join`)."""
        if not self._done:
            raise RuntimeError(f"{self.what}: not done yet (join the background first)")
        return self._value  # type: ignore[return-value]


class Background:
    """Work that only writes files (a stage's side outputs: tables, figures), done in forked
    processes while this one goes on (:meth:`start`); :meth:`join` waits for them, hands their
    results to their :class:`Pending` and raises the first one's error here. With ``enabled``
    False, or where processes cannot be forked, :meth:`start` does the work at once (a
    single-process run stays one process)."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled and "fork" in multiprocessing.get_all_start_methods()
        self._running: list[
            tuple[Pending[Any], multiprocessing.process.BaseProcess, Connection, int]
        ] = []

    def start(self, what: str, fn: Callable[[], R]) -> Pending[R]:
        """Run ``fn`` (``what`` it writes, for messages) in a forked process; its return
        value comes back pickled."""
        pending: Pending[R] = Pending(what)
        if not self.enabled:
            pending._set(fn())
            return pending
        before_fork()
        ctx = multiprocessing.get_context("fork")
        receive, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_background, args=(fn, send, os.getpid()), daemon=True)
        proc.start()
        send.close()
        self._running.append((pending, proc, receive, oom_kills()))
        return pending

    def join(self) -> None:
        """Wait for every process started; the first error of one is raised here (a process
        that ended without its message, or whose error does not unpickle, as a
        :class:`~mmsqa.errors.WorkerError` that says so)."""
        running, self._running = self._running, []
        failed: BaseException | None = None
        for pending, proc, receive, oom_before in running:
            outcome = _outcome(pending.what, proc, receive, oom_before)
            if isinstance(outcome, BaseException):
                failed = failed or outcome
            else:
                pending._set(outcome[0])
        if failed is not None:
            raise failed

    def __enter__(self) -> Background:
        return self

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self.join()
        else:  # an error here already (or a stop): wait for the others, raise this one
            try:
                self.join()
            except KeyboardInterrupt:  # stopped with the run: its outputs were removed
                pass
            except Exception as failed:
                log.warning("a background output failed as well: %s", failed)


def _background(fn: Callable[[], object], send: Connection, parent: int) -> None:
    """The forked process of :meth:`Background.start`: ``fn()``, BLAS on one thread (the
    workers have the cores); ("done", its value) or ("failed", its error) sent back pickled, or
    ("text", what went wrong) where those do not pickle."""
    from threadpoolctl import threadpool_limits

    die_with_parent(parent)
    code = 0
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            outcome: tuple[str, object] = ("done", fn())
    except BaseException as exc:
        code, outcome = 1, ("failed", exc)
    try:
        message = pickle.dumps(outcome)
    except Exception as exc:  # a value or an error that does not pickle: its text
        what = f"{type(outcome[1]).__name__}: {outcome[1]}" if code else "its result"
        code, message = 1, pickle.dumps(("text", f"{what}, which could not be sent back ({exc})"))
    send.send_bytes(message)
    send.close()
    for handler in logging.getLogger().handlers:  # os._exit flushes nothing
        handler.flush()
    os._exit(code)


def _outcome(
    what: str, proc: multiprocessing.process.BaseProcess, receive: Connection, oom_before: int
) -> tuple[Any] | BaseException:
    """A background process's value (a 1-tuple) or error, once it has sent it or ended."""
    wait_ready([receive, proc.sentinel])
    try:  # before the join: a message larger than the pipe holds waits for its reader
        message = receive.recv_bytes() if receive.poll() else b""
    except (EOFError, OSError):  # it ended in the middle of its message, or before it
        message = b""
    receive.close()
    proc.join(GRACE)
    if proc.exitcode is None:  # it sent its message and does not end: nothing more to wait for
        proc.kill()
        proc.join()
    if not message:
        ended = how_it_ended(proc.exitcode, f"{what} (in the background)", oom_before, 0, None)
        return WorkerError(ended)
    try:
        kind, value = pickle.loads(message)
    except Exception as exc:  # an error that pickles but does not unpickle
        return WorkerError(
            f"writing {what} failed in a background process, with an error that could not "
            f"be read back here ({type(exc).__name__}: {exc})"
        )
    if kind == "done":
        return (value,)
    if isinstance(value, BaseException):
        return value
    return WorkerError(f"writing {what} failed in a background process: {value}")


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
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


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
                futures = self.client.map(_single_threaded, [fn] * len(items), items, pure=False)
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
