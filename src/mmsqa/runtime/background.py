"""Side outputs written in forked processes while the run goes on: a stage's tables and figures,
their value or error handed back when the run joins them."""

from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.connection import wait as wait_ready
from typing import Any, Generic

from ..errors import WorkerError
from .ends import error_text, how_it_ended, oom_kills
from .forkpool import GRACE, die_with_parent
from .parallel import R, before_fork

__all__ = ["Background", "Pending"]

log = logging.getLogger(__name__)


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
        what = error_text(outcome[1]) if isinstance(outcome[1], BaseException) else "its result"
        text = f"{what}, which could not be sent back ({error_text(exc)})"
        code, message = 1, pickle.dumps(("text", text))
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
            f"be read back here ({error_text(exc)})"
        )
    if kind == "done":
        return (value,)
    if isinstance(value, BaseException):
        return value
    return WorkerError(f"writing {what} failed in a background process: {value}")
