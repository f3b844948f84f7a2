"""Local parallel execution over independent pieces (files, tiles): the embedded default executor.

Work is spread over processes, not threads: the LAZ codec holds the GIL while it decompresses, so
only processes use all cores for a stream of LAZ files.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

__all__ = ["map_processes", "default_workers", "request_stop", "check_stop", "clear_stop"]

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
            out.append(fn(item))
            bar.update()
        bar.close()
        return out
    # fork where there is one: it needs no `if __name__ == "__main__"` guard in the caller's
    # script, and the workers start no thread pools of their own (LAZ decompression single-threaded)
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)  # one process per core: no thread pools inside them
    try:
        with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            out = []
            try:
                for r in pool.map(fn, items):
                    check_stop()
                    out.append(r)
                    bar.update()
                check_stop()
            except BaseException:
                # interrupted or failed: start nothing new; the running items finish (their
                # outputs are atomic) before the exception goes on
                pool.shutdown(wait=True, cancel_futures=True)
                raise
            return out
    finally:
        bar.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
