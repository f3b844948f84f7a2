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
import signal
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any, Generic, Protocol, TypeVar

from .errors import ConfigError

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

POLL = 0.2  #: [s] how often a pool's loop looks for a stop request
_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
T = TypeVar("T")
R = TypeVar("R")


_STOP: list[bool] = []  #: a termination request (SIGTERM) that must not get lost


def request_stop() -> None:
    """Remember a termination request. The signal handler also raises KeyboardInterrupt, but one
    raised inside a fork hook or a finaliser is swallowed by Python; :func:`check_stop` raises it
    again at the next safe point."""
    _STOP.append(True)


def check_stop() -> None:
    """Raise KeyboardInterrupt if a termination was requested."""
    if _STOP:
        raise KeyboardInterrupt


def clear_stop() -> None:
    _STOP.clear()


_DEFER: list[bool] = []  #: inside a pool: a signal is remembered, not raised


def _on_signal(signum: int, frame: object) -> None:
    """Ctrl-C or SIGTERM: unwind like Ctrl-C, so that temporary outputs are removed. While a pool
    runs, a KeyboardInterrupt raised at any point inside its machinery (starting its manager
    thread, joining it) can leave a pool that neither runs nor shuts down: there the request is
    only remembered, and the pool's loop stops at its next poll."""
    request_stop()
    if not _DEFER:
        raise KeyboardInterrupt


def install_stop_handlers() -> None:
    """Ctrl-C and SIGTERM both stop a run cleanly (the command line installs them)."""
    clear_stop()
    signal.signal(signal.SIGINT, _on_signal)
    if hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, _on_signal)


@contextmanager
def _deferred() -> Iterator[None]:
    _DEFER.append(True)
    try:
        yield
    finally:
        _DEFER.pop()


def _single_threaded(fn: Callable[[T], R], item: T) -> R:
    """``fn(item)`` with BLAS on one thread. A thread pool inside a task would compete with the
    other workers, and BLAS sums in an order that depends on its thread count: with one thread
    everywhere (main process, forked, spawned or Dask workers) every task gives the same bits."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return fn(item)


def _die_with_parent(parent: int) -> None:
    """A worker's initializer: the kernel sends it SIGKILL when its parent dies (Linux's parent-
    death signal; SIGKILL, since the worker inherits the handler that defers SIGTERM), so a
    killed run leaves no worker writing on. The parent may be gone already: then exit."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        return
    if os.getppid() != parent:
        os._exit(1)


PR_SET_PDEATHSIG = 1  #: prctl option (linux/prctl.h)


def before_fork() -> None:
    """Set up here, once, what every forked process would otherwise set up for itself:
    numba's code generator (:func:`mmsqa.compiled.load_runtime`, a third of a second a
    process; a run forks some thirty)."""
    from .compiled import load_runtime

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
) -> list[R]:
    """``[fn(item) for item in items]`` on ``workers`` processes (all cores by default), in order.

    ``fn`` must be a module-level function; with one worker, or one item, it runs in this process.
    ``progress``: a label for a progress bar over the items (shown on a terminal only).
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
    if workers <= 1:
        out = []
        for item in items:
            check_stop()
            out.append(_single_threaded(fn, item))
            bar.update()
        bar.close()
        return out
    # fork where there is one: it needs no `if __name__ == "__main__"` guard in the caller's
    # script, and the workers start no thread pools of their own (LAZ decompression single-threaded)
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    if "fork" in methods:
        before_fork()
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)  # one process per core: no thread pools inside them
    try:
        with _deferred():
            pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_die_with_parent,
                                       initargs=(os.getpid(),))  # fmt: skip
            try:
                futures = [pool.submit(_single_threaded, fn, item) for item in items]
                _while_waiting()  # the workers are forked: what this process sets up now is its own
                pending = set(futures)
                while pending and not _STOP:
                    done, pending = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
                    for f in done:
                        f.result()  # a task's exception goes on from here
                    bar.update(len(done))
            finally:
                # done, failed or interrupted: start nothing new; the running items finish
                # (their outputs are atomic)
                pool.shutdown(wait=True, cancel_futures=True)
        check_stop()
        return [f.result() for f in futures]
    finally:
        bar.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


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
        self._running: list[tuple[Pending[Any], multiprocessing.process.BaseProcess, object]] = []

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
        self._running.append((pending, proc, receive))
        return pending

    def join(self) -> None:
        """Wait for every process started; the first error of one is raised here."""
        import pickle

        running, self._running = self._running, []
        failed: BaseException | None = None
        for pending, proc, receive in running:
            try:  # before the join: a message larger than the pipe holds waits for its reader
                message = receive.recv()  # type: ignore[attr-defined]
            except EOFError:  # the process ended and sent nothing: it was killed
                message = None
            receive.close()  # type: ignore[attr-defined]
            proc.join()
            try:
                outcome = pickle.loads(message) if message else None
            except Exception:  # an error that does not unpickle: its text
                outcome = None
            if proc.exitcode == 0 and isinstance(outcome, tuple):
                pending._set(outcome[1])
                continue
            if failed is None:
                failed = outcome[1] if isinstance(outcome, tuple) else None
                if not isinstance(failed, BaseException):
                    failed = RuntimeError(f"writing {pending.what} failed in a background process "
                                          f"(exit code {proc.exitcode}): {message!r}")  # fmt: skip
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


def _background(fn: Callable[[], object], send: object, parent: int) -> None:
    """The forked process of :meth:`Background.start`: ``fn()``, BLAS on one thread (the
    workers have the cores); ("done", its value) or ("failed", its error) sent back pickled."""
    import pickle

    from threadpoolctl import threadpool_limits

    _die_with_parent(parent)
    code = 0
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            outcome: tuple[str, object] = ("done", fn())
    except BaseException as exc:
        code, outcome = 1, ("failed", exc)
    try:
        message = pickle.dumps(outcome)
    except Exception as exc:  # a value or an error that does not pickle: its text
        code, message = 1, repr(outcome[1] if code else exc).encode()
    send.send(message)  # type: ignore[attr-defined]
    send.close()  # type: ignore[attr-defined]
    for handler in logging.getLogger().handlers:  # os._exit flushes nothing
        handler.flush()
    os._exit(code)


#: peak memory of one worker process on the per-file stages (plane extraction: 563 MB measured on
#: the city mission, whatever the file size, since files are read in chunks and split into tiles)
WORKER_MEMORY = 700 * 2**20
#: what the main process needs besides (mission, tie samples, the adjustment's normal equations)
MAIN_MEMORY = 1024 * 2**20

_UNITS = {"": 1, "B": 1, "K": 2**10, "KB": 2**10, "M": 2**20, "MB": 2**20, "G": 2**30, "GB": 2**30,
          "T": 2**40, "TB": 2**40, "KIB": 2**10, "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}  # fmt: skip


def parse_memory(text: str, where: str = "--memory") -> int:
    """``"4GB"``, ``"512MB"``, ``"1.5G"`` (binary units) -> bytes."""
    import re

    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([A-Za-z]*)\s*", text)
    unit = m.group(2).upper() if m else None
    if m is None or unit not in _UNITS:
        raise ConfigError(where, f"memory budget {text!r} is not a size",
                          "Write it like 4GB, 512MB or 1.5G")  # fmt: skip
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
                raise ConfigError("--memory", f"a memory budget of {memory / 2**30:.2f} GB holds no worker: the "
                                  f"main process and one worker need {need:.1f} GB", "Give at least that")  # fmt: skip
            self.workers = min(self.workers, fit)

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: str | None = None) -> list[R]:
        return map_processes(fn, items, self.fitting_workers(), progress)

    def fitting_workers(self) -> int:
        """The workers that fit beside what the main process holds now: it grows with the
        mission (patches, samples, the adjustment), so the budget is checked again before every
        pool rather than only against the ``MAIN_MEMORY`` estimate."""
        if self.memory is None:
            return self.workers
        held = resident_memory() or MAIN_MEMORY
        fit = self._beside(held)
        if fit < 1:
            log.warning("the main process holds %.2f GB of the %.2f GB memory budget: one worker "
                        "runs in it, and the budget may be exceeded", held / 2**30, self.memory / 2**30)  # fmt: skip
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
            raise ConfigError("--scheduler", "running on a Dask cluster needs the package 'distributed'",
                              "Install it with: pip install 'mmsqa[dask]'") from exc  # fmt: skip
        if isinstance(address, Client):
            self.client, self._own = address, False
        else:
            try:
                self.client, self._own = Client(str(address), timeout=f"{timeout}s"), True
            except OSError as exc:
                raise ConfigError("--scheduler", f"no Dask scheduler answers at {address} ({exc})",
                                  "Start one (dask scheduler; dask worker ADDRESS) or give its address") from exc  # fmt: skip
        self.address = str(getattr(self.client.scheduler, "address", address))

    def map(self, fn: Callable[[T], R], items: Iterable[T], progress: str | None = None) -> list[R]:
        from distributed import wait as wait_dask
        from tqdm import tqdm

        items = list(items)
        bar = tqdm(total=len(items), desc=progress, unit="file", disable=None if progress else True,
                   leave=False)  # fmt: skip
        futures: list = []
        try:
            with _deferred():
                # pure=False: every item runs, even if two are equal
                futures = self.client.map(_single_threaded, [fn] * len(items), items, pure=False)
                pending = set(futures)
                while pending and not _STOP:
                    try:
                        done, pending = wait_dask(
                            list(pending), timeout=POLL, return_when="FIRST_COMPLETED"
                        )
                    except TimeoutError:
                        continue
                    bar.update(len(done))
            check_stop()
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


@contextmanager
def closing(executor: Executor) -> Iterator[Executor]:
    """``executor``, closed after the block if it can be (a Dask client it connected)."""
    try:
        yield executor
    finally:
        close = getattr(executor, "close", None)
        if close is not None:
            close()


def make_executor(workers: int | None = None, scheduler: str = "", memory: str = "",
                  where: str = "--memory") -> Executor:  # fmt: skip
    """The executor that the command line and the project file ask for: a Dask cluster if a
    scheduler is named, local processes otherwise. ``where`` names the setting in messages."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(workers or None, parse_memory(memory, where) if memory else None)
