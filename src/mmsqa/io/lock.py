"""One run at a time in an output folder: an advisory lock (``flock``) that the kernel releases
when its holder ends, however it ends (a SIGKILL included). The run that takes the lock sweeps
what a killed run left: temporary ``.part`` files, the planes stage's sample store and the
decoded copies of the point clouds."""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import logging
import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

from ..errors import OutputError
from .decoded import DECODED_FOLDER

__all__ = ["output_lock", "LOCK_NAME"]

log = logging.getLogger(__name__)
LOCK_NAME = ".mmsqa.lock"


@contextlib.contextmanager
def output_lock(folder: str | Path) -> Iterator[None]:
    """Hold ``folder`` for this process while the block runs; refuse at once, naming the holder,
    when another process holds it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "another process"
            raise OutputError(
                f"{folder}: another mmsqa run is writing into this folder ({holder}); wait for it to end, "
                "or give this one another output folder (--out)"
            ) from None
        now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, started {now}: {' '.join(sys.argv)}".encode(), 0)
        _sweep(folder)
        yield
    finally:
        os.close(fd)  # releases the lock


def _sweep(folder: Path) -> None:
    """What a killed run left behind: temporary files, the sample store and the decoded copies
    of the point clouds (:mod:`mmsqa.io.decoded`: gigabytes)."""
    stale = [p for p in folder.rglob("*.part") if p.is_file() and p.name.startswith(".")]
    for p in stale:
        p.unlink(missing_ok=True)
    for store in (folder / "planes" / ".patch-samples", folder / DECODED_FOLDER):
        if store.exists():
            shutil.rmtree(store, ignore_errors=True)
            stale.append(store)
    if stale:
        log.info(
            "removed %d leftovers of an earlier run that did not end in %s", len(stale), folder
        )
