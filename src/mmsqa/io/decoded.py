"""A LAZ file's points decoded once, kept on disk for a run's later reads of the same file.

Decoding is about half of what reading and writing a LAZ file costs, and a run reads every file
at least twice: the planes stage, then apply (and a corrected round between them when the passes
disagree). The first read writes each chunk's records as laspy decoded them (every dimension, in
the point format's own bytes: 30 bytes a point for format 6, about 7 times the LAZ) into a copy;
a later read takes its chunks from the copy instead of decoding: the same bytes in the same
chunks (:meth:`mmsqa.io.las.LasSource.open`, ``decoded=``).

A copy is named by its file's size and modification time, takes its name only when the whole file
went through it, and is read only when its length is the header's point count times the record
size: an input changed since, or a copy cut short, is decoded again. The copies are scratch: a run
removes its folder when it ends (:func:`mmsqa.pipeline.run`), and they are not synced to disk.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import BinaryIO

import laspy
import numpy as np

__all__ = [
    "copy_of",
    "copy_size",
    "is_complete",
    "in_memory",
    "DecodedWriter",
    "read_records",
    "DECODED_FOLDER",
]

#: the folder of a run's decoded copies, in its output folder (removed when the run ends, and
#: by the next run into the folder when a run was killed: :func:`mmsqa.io.lock.output_lock`)
DECODED_FOLDER = ".decoded-points"


def copy_of(folder: str | Path, index: int, source: str | Path) -> Path:
    """Where the decoded copy of ``source`` (the ``index``-th of the mission's paths) goes in
    ``folder``: named by the source's size and modification time, so that a copy of an input
    changed since is never taken for it."""
    st = Path(source).stat()
    return Path(folder) / f"{index:05d}-{st.st_size}-{st.st_mtime_ns}.points"


#: file systems whose files are held in memory: copies there would hold the mission in memory
MEMORY_FILE_SYSTEMS = frozenset({"tmpfs", "ramfs"})


def in_memory(folder: str | Path, mounts: str | None = None) -> bool:
    """Is ``folder`` on a file system held in memory (``MEMORY_FILE_SYSTEMS``), as the mount
    table (``/proc/mounts``, or ``mounts``: its text) says of the longest mount point above it.
    False where there is no mount table (not Linux)."""
    if mounts is None:
        try:
            mounts = Path("/proc/mounts").read_text()
        except OSError:
            return False
    target = os.path.realpath(folder)
    best, kind = "", ""
    for line in mounts.splitlines():
        parts = line.split()
        if len(parts) < 3:
            continue
        point = parts[1].replace("\\040", " ")  # the table writes a space as \040
        inside = target == point or target.startswith(point.rstrip("/") + "/")
        if inside and len(point) >= len(best):
            best, kind = point, parts[2]
    return kind in MEMORY_FILE_SYSTEMS


def copy_size(header: laspy.LasHeader) -> int:
    """[bytes] a complete copy of the points ``header`` describes."""
    return int(header.point_count) * int(header.point_format.size)


def is_complete(copy: Path, header: laspy.LasHeader) -> bool:
    """Does ``copy`` hold every point of the file ``header`` describes."""
    try:
        return copy.stat().st_size == copy_size(header)
    except OSError:
        return False


def read_records(
    fh: BinaryIO, header: laspy.LasHeader, start: int, count: int
) -> laspy.ScaleAwarePointRecord:
    """``count`` records (fewer at the end) from record ``start`` of an open copy, as laspy's
    reader gives them (a fresh array: a caller may change it)."""
    fmt = header.point_format
    start = min(start, int(header.point_count))
    count = max(0, min(count, int(header.point_count) - start))
    fh.seek(start * fmt.size)
    array = np.fromfile(fh, dtype=fmt.dtype(), count=count)
    if len(array) != count:
        raise OSError(
            f"{getattr(fh, 'name', 'the decoded copy')} ends before its point {start + count}"
        )
    return laspy.ScaleAwarePointRecord(array, fmt, header.scales, header.offsets)


class DecodedWriter:
    """Writes a file's records into its copy as they are read, chunk by chunk, in order; the copy
    takes its name at :meth:`finish` (every point seen), and :meth:`discard` drops it."""

    def __init__(self, target: Path, header: laspy.LasHeader) -> None:
        self.target = target
        self.header = header
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
        self._tmp = Path(name)
        self._fh: BinaryIO | None = os.fdopen(fd, "wb")
        self.points = 0

    def add(self, points: laspy.ScaleAwarePointRecord) -> None:
        assert self._fh is not None, "the copy was finished or discarded"
        self._fh.write(np.ascontiguousarray(points.array).data)
        self.points += len(points)

    def finish(self) -> None:
        """The copy under its name, if it holds the whole file; else it is dropped."""
        if self._fh is None:
            return
        self._fh.close()
        self._fh = None
        if self.points == int(self.header.point_count):
            os.replace(self._tmp, self.target)
        else:
            self._tmp.unlink(missing_ok=True)

    def discard(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self._tmp.unlink(missing_ok=True)
