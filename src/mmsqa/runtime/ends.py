"""What is said when a worker process ends without its result.

"Killed for memory" is said only on evidence: the out-of-memory killer's count rising while the
work ran (the cgroup's ``memory.events`` or ``memory.oom_control``, or the system's
``/proc/vmstat``), or a SIGKILL while the run's processes held nine tenths of the ``--memory``
budget. Otherwise the message names the signal or the exit code.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Sequence
from pathlib import Path

__all__ = ["oom_kills", "resident", "total_resident", "describe_item", "error_text", "how_it_ended"]

NEAR_BUDGET = 0.9  #: a share of the memory budget held at a SIGKILL that points to memory


def _cgroup_counters() -> list[Path]:
    """The files that count this process's out-of-memory kills: its cgroup's (v2 and v1, at
    its own path or at the mount's root where the cgroup namespace starts there), the system's."""
    files: list[Path] = []
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        lines = []
    for line in lines:
        _, controllers, path = line.split(":", 2)
        rel = path.lstrip("/")
        if controllers == "":
            files += [
                Path("/sys/fs/cgroup", rel, "memory.events"),
                Path("/sys/fs/cgroup/memory.events"),
            ]
        elif "memory" in controllers.split(","):
            root = Path("/sys/fs/cgroup/memory")
            files += [root / rel / "memory.oom_control", root / "memory.oom_control"]
    return files + [Path("/proc/vmstat")]


def oom_kills() -> int:
    """The out-of-memory kills counted so far where this process can read them (0 where none
    can be read): compared before and after a piece of work, a rise is the killer's doing."""
    total, seen = 0, set()
    for path in _cgroup_counters():
        try:
            text = path.read_text()
            key = os.stat(path).st_ino, path.name
        except OSError:
            continue
        if key in seen:
            continue
        seen.add(key)
        for line in text.splitlines():
            name, _, value = line.partition(" ")
            if name == "oom_kill" and value.strip().isdigit():
                total += int(value)
    return total


def resident(pid: int) -> int:
    """A process's resident memory [bytes], 0 where it cannot be read (gone, not Linux)."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def describe_item(item: object, index: int, count: int) -> str:
    """What a worker was working on, for a message: a job's ``name`` or ``path`` where it has
    one, a LAS/LAZ path among a tuple's fields, else its place among the items."""
    for attr in ("name", "path"):
        value = getattr(item, attr, None)
        if isinstance(value, (str, Path)) and str(value):
            return str(value)
    if isinstance(item, (str, Path)):
        return str(item)
    if isinstance(item, tuple):
        for value in item:
            if isinstance(value, (str, Path)) and str(value).lower().endswith((".las", ".laz")):
                return str(value)
    return f"item {index + 1} of {count}"


def error_text(exc: BaseException) -> str:
    """An error as a message quotes it: its type and its words."""
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _signal_name(number: int) -> str:
    try:
        return f"{signal.Signals(number).name} ({number})"
    except ValueError:
        return f"signal {number}"


def how_it_ended(
    exitcode: int | None, doing: str, oom_before: int, held: int, budget: int | None
) -> str:
    """The sentence for a worker that ended while ``doing`` (what it worked on) with
    ``exitcode`` (negative: the signal; None: still running, its pipe broken), given the
    out-of-memory count before the work, the most the run's processes ``held`` [bytes] and the
    memory ``budget``."""
    killed = oom_kills() - oom_before
    if exitcode is None:
        return (
            f"a worker process stopped answering while working on {doing} (its pipe to this "
            "process broke). Run again; if it recurs, run with --workers 1 to see the step's own error"
        )
    if exitcode < 0:
        sig = -exitcode
        if killed > 0:
            return (
                f"a worker process was killed for memory while working on {doing}: the system's "
                f"out-of-memory killer ended {killed} process(es) during this step. Run with fewer workers (--workers 1) or a memory budget (--memory 4GB)"
            )
        if sig == signal.SIGKILL and budget and held >= NEAR_BUDGET * budget:
            return (
                f"a worker process was killed ({_signal_name(sig)}) while working on {doing}, with the "
                f"run's processes holding {held / 2**30:.2f} GB of the {budget / 2**30:.2f} GB memory "
                "budget: most likely for memory. Run with fewer workers (--workers 1) or a larger budget"
            )
        if sig == signal.SIGKILL:
            return (
                f"a worker process was killed by {_signal_name(sig)} while working on {doing}; the "
                "out-of-memory killer did not count it, so something outside mmsqa ended it (kill -9, "
                "a job scheduler's limit). Run again; if it recurs, run with --workers 1"
            )
        return (
            f"a worker process was ended by {_signal_name(sig)} while working on {doing} (a crash "
            "inside a library, or a signal sent to it). Run with --workers 1 --log-level debug to see "
            "where"
        )
    return (
        f"a worker process exited with code {exitcode} while working on {doing}, without sending "
        "its result. Run with --workers 1 to see the step's own error"
    )


def total_resident(pids: Sequence[int]) -> int:
    """This process's and ``pids``' resident memory together [bytes]."""
    return resident(os.getpid()) + sum(resident(p) for p in pids)
