"""Ctrl-C and SIGTERM stop a run cleanly: they unwind like Ctrl-C, so that temporary outputs are
removed, and inside a pool of processes they are remembered and acted on at the pool's next
poll (a KeyboardInterrupt raised inside a pool's machinery could leave it neither running nor
shut down)."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = [
    "request_stop",
    "check_stop",
    "clear_stop",
    "stop_requested",
    "install_stop_handlers",
    "deferred",
]

_STOP: list[bool] = []  #: a termination request (SIGTERM) that must not get lost
_DEFER: list[bool] = []  #: inside a pool: a signal is remembered, not raised


def request_stop() -> None:
    """Remember a termination request. The signal handler also raises KeyboardInterrupt, but one
    raised inside a fork hook or a finaliser is swallowed by Python; :func:`check_stop` raises it
    again at the next safe point."""
    _STOP.append(True)


def stop_requested() -> bool:
    return bool(_STOP)


def check_stop() -> None:
    """Raise KeyboardInterrupt if a termination was requested."""
    if _STOP:
        raise KeyboardInterrupt


def clear_stop() -> None:
    _STOP.clear()


def _on_signal(signum: int, frame: object) -> None:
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
def deferred() -> Iterator[None]:
    """Inside: a stop signal is only remembered (:func:`stop_requested`). Processes forked here
    inherit that, so a Ctrl-C lets their running item finish."""
    _DEFER.append(True)
    try:
        yield
    finally:
        _DEFER.pop()
