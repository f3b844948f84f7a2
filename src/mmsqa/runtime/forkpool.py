"""A pool of forked worker processes that cannot hang.

Why not the standard library's ``ProcessPoolExecutor``: once broken (a worker killed, an error
that does not unpickle) Python 3.11's pool joins its workers while another one is blocked
writing its result into a pipe nobody reads, and the run hangs for ever. Why not loky (joblib's
executor, made to survive crashes): it does not fork, and mmsqa's workers inherit what they work
on (the mission, the adjustment's blocks, the report's figures) instead of having it pickled.

Here every worker has a pipe of its own for its tasks (an index into the items it inherited) and
one for its results, and this process waits on the results and on every worker's end at once:

* a result is read as soon as it is sent (no worker blocks on a full pipe);
* a worker that ends without its result (a signal, ``os._exit``) is seen within one poll, and
  the others are stopped: SIGUSR1 first, which unwinds them so that their temporary files are
  removed, SIGKILL ``GRACE`` seconds later;
* an error that cannot be pickled, or not unpickled, comes back as its text;
* a task's own error stops the handing out of items; the running ones finish (their outputs are
  written atomically), then the error is raised here, word for word.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import signal
import time
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_ready
from typing import Any, TypeVar

from ..errors import WorkerError
from .ends import describe_item, error_text, how_it_ended, oom_kills, total_resident
from .signals import deferred, stop_requested

log = logging.getLogger(__name__)

__all__ = ["fork_map", "die_with_parent", "GRACE", "POLL"]

POLL = 0.2  #: [s] how often the pool looks for a stop request and the memory held
GRACE = 2.0  #: [s] a worker told to stop has this long to unwind before it is killed
PR_SET_PDEATHSIG = 1  #: prctl option (linux/prctl.h)
T = TypeVar("T")
R = TypeVar("R")


def die_with_parent(parent: int) -> None:
    """In a forked process: the kernel sends it SIGKILL when its parent dies (Linux's parent-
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


class _Stopped(BaseException):
    """Raised in a worker by SIGUSR1: the pool stops it (a BaseException: no task catches it)."""


def _on_stop(signum: int, frame: object) -> None:
    raise _Stopped


def _serve(
    call: Callable[[Any], Any],
    items: Sequence[Any],
    tasks: Connection,
    results: Connection,
    parent: int,
    inherited: list[Connection],
) -> None:
    """A worker: the items whose indices come through ``tasks``, one after another; each
    answered through ``results`` by a header (index, ok, the error's text, its traceback) and
    the pickled value or error."""
    die_with_parent(parent)
    for conn in inherited:  # the other workers' pipes: theirs to end, not this one's
        conn.close()
    signal.signal(signal.SIGUSR1, _on_stop)
    try:
        while (i := tasks.recv()) is not None:
            _answer(results, i, call, items[i])
    except (_Stopped, EOFError, OSError):  # told to stop, or the pool is gone
        pass
    finally:
        signal.signal(signal.SIGUSR1, signal.SIG_IGN)  # ending anyway: no stop in the exit
        for handler in logging.getLogger().handlers:  # the process ends without Python's exit
            handler.flush()


def _answer(results: Connection, i: int, call: Callable[[Any], Any], item: Any) -> None:
    trace = ""
    try:
        value, ok = call(item), True
    except _Stopped:
        raise
    except BaseException as exc:  # every error goes back, KeyboardInterrupt too
        value, ok, trace = exc, False, traceback.format_exc()
    text = "" if ok else error_text(value)
    try:
        payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # a value or an error that does not pickle: its text
        what = text or f"its result ({type(value).__name__})"
        payload, ok, text = b"", False, f"{what}, which could not be sent back ({error_text(exc)})"
    results.send_bytes(pickle.dumps((i, ok, text, trace)))
    results.send_bytes(payload)


class _Worker:
    def __init__(
        self, ctx: Any, call: Callable[[Any], Any], items: Sequence[Any], crew: list[_Worker]
    ) -> None:
        task_out, task_in = ctx.Pipe(duplex=False)
        result_out, result_in = ctx.Pipe(duplex=False)
        inherited = [c for w in crew for c in (w.tasks, w.results)] + [task_in, result_out]
        self.proc = ctx.Process(
            target=_serve,
            daemon=False,
            args=(call, items, task_out, result_in, os.getpid(), inherited),
        )
        self.proc.start()
        task_out.close()  # the worker's ends: a worker that dies then closes its pipe for good
        result_in.close()
        self.tasks: Connection = task_in
        self.results: Connection = result_out
        self.item: int | None = None  #: the index it works on

    def give(self, i: int | None) -> None:
        self.item = i
        try:
            self.tasks.send(i)
        except OSError:  # it ended: its end is seen at the next wait
            pass


class _Run:
    """The state of one :func:`fork_map`."""

    def __init__(self, items: Sequence[Any], budget: int | None) -> None:
        self.items = items
        self.budget = budget
        self.next = 0
        self.failure: BaseException | None = None
        self.failed_at = len(items)  #: the index of the item whose error is raised
        self.oom_before = oom_kills()
        self.held = 0
        self.dead = False  #: a worker ended without its result

    def doing(self, i: int) -> str:
        return describe_item(self.items[i], i, len(self.items))

    def next_item(self) -> int | None:
        if self.next >= len(self.items) or self.failure is not None or stop_requested():
            return None
        self.next += 1
        return self.next - 1

    def fail(self, error: BaseException, i: int) -> None:
        """The error of item ``i``: of the items' errors the first item's is raised (the one a
        single process meets), whatever the order they come back in."""
        if i < self.failed_at:
            self.failure, self.failed_at = error, i

    def ended(self, w: _Worker) -> None:
        """``w`` ended (or its pipe broke) without its result."""
        w.proc.join(GRACE)
        assert w.item is not None
        message = how_it_ended(
            w.proc.exitcode, self.doing(w.item), self.oom_before, self.held, self.budget
        )
        log.debug("worker %s: %s", w.proc.pid, message)
        self.fail(WorkerError(message), -1)  # a death goes before any task's error
        self.dead = True
        w.item = None


def fork_map(
    call: Callable[[T], R],
    items: Sequence[T],
    workers: int,
    done: Callable[[int], None] = lambda n: None,
    beside: Callable[[], None] = lambda: None,
    budget: int | None = None,
) -> list[R]:
    """``[call(item) for item in items]`` on ``workers`` forked processes, in order. ``done``
    is told of each result (a progress bar); ``beside`` runs here once the workers are forked;
    ``budget`` [bytes], the run's memory budget, tells a SIGKILL for memory from another."""
    ctx = multiprocessing.get_context("fork")
    run = _Run(items, budget)
    out: list[Any] = [None] * len(items)
    crew: list[_Worker] = []
    try:
        with deferred():  # a Ctrl-C lets the running items finish (the workers inherit this)
            for _ in range(min(workers, len(items))):
                crew.append(_Worker(ctx, call, items, crew))
            for w in crew:
                w.give(run.next_item())
            beside()
            while busy := [w for w in crew if w.item is not None]:
                ready = wait_ready(
                    [w.results for w in busy] + [w.proc.sentinel for w in busy], POLL
                )
                if budget:
                    run.held = max(run.held, total_resident([w.proc.pid for w in crew]))
                for w in busy:
                    if w.results in ready:
                        _receive(run, w, out, done)
                    elif w.proc.sentinel in ready:
                        run.ended(w)
                if run.dead:
                    break  # a worker died: the others' results are of no use now
    finally:
        _dismiss(crew)
    if stop_requested():
        raise KeyboardInterrupt
    if run.failure is not None:
        raise run.failure
    return out


def _receive(run: _Run, w: _Worker, out: list[Any], done: Callable[[int], None]) -> None:
    try:
        header = w.results.recv_bytes()
        payload = w.results.recv_bytes()
    except (EOFError, OSError):  # it ended, in the middle of its message or before it
        run.ended(w)
        return
    i, ok, text, trace = pickle.loads(header)
    try:
        value = pickle.loads(payload) if payload else None
    except Exception as exc:  # an error (or a value) that pickles but does not unpickle
        value = None
        text = f"{text or 'its result'}, which could not be read back here ({error_text(exc)})"
        ok = False
    if trace:
        log.debug("in the worker working on %s:\n%s", run.doing(i), trace)
    if ok:
        out[i] = value
        done(1)
    elif isinstance(value, BaseException):
        run.fail(value, i)
    else:
        run.fail(WorkerError(f"a worker failed while working on {run.doing(i)}: {text}"), i)
    w.give(run.next_item())


def _dismiss(crew: list[_Worker]) -> None:
    """End every worker: an idle one told there is no more work, a busy one stopped where it is
    (the run failed or stops); killed if it has not ended ``GRACE`` seconds later. Nothing of
    the pool is left after."""
    for w in crew:
        if w.proc.exitcode is not None:
            continue
        if w.item is not None:
            _signal(w, signal.SIGUSR1)
        else:
            w.give(None)
    deadline = time.monotonic() + GRACE
    for w in crew:
        w.proc.join(max(0.0, deadline - time.monotonic()))
    for w in crew:
        if w.proc.exitcode is None:
            _signal(w, signal.SIGKILL)
            w.proc.join()
        w.tasks.close()
        w.results.close()


def _signal(w: _Worker, sig: int) -> None:
    try:
        os.kill(w.proc.pid, sig)
    except ProcessLookupError:  # ended meanwhile
        pass
