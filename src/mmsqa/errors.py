"""The one exception family of mmsqa.

Every error a user can cause (a bad file, a bad config key, data that do not fit together) is an
``MmsqaError``: its message names the file or setting, says what is wrong and how to fix it. The
library raises; only the command line turns these into exit codes.

Every error pickles with its fields (file, problem, fix), so that one raised in a worker process
or on a Dask worker reaches the user word for word.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "MmsqaError",
    "InputError",
    "ConfigError",
    "CrsError",
    "TimeRangeError",
    "OutputError",
    "WorkerError",
]


class MmsqaError(Exception):
    """Base of every error mmsqa raises on purpose."""


class InputError(MmsqaError):
    """An input file is missing, malformed or inconsistent.

    The message reads ``<file>: <what is wrong>. <how to fix it>``.
    """

    def __init__(self, path: str | Path | None, problem: str, fix: str = "") -> None:
        self.path = None if path is None else Path(path)
        self.problem = problem
        self.fix = fix
        where = f"{self.path}: " if self.path is not None else ""
        text = f"{where}{problem}"
        if fix:
            text = f"{text}. {fix}"
        super().__init__(text)

    def __reduce__(self) -> tuple[type, tuple[Path | None, str, str], dict]:
        # Exception pickles as cls(*args), and args holds only the joined message
        return type(self), (self.path, self.problem, self.fix), dict(self.__dict__)


class ConfigError(InputError):
    """A configuration or project file has an unknown key, a wrong type or a bad value."""


class CrsError(InputError):
    """A coordinate reference system is missing, unknown, or cannot be transformed."""


class TimeRangeError(InputError):
    """Point times do not fall inside the trajectory's time span."""


class OutputError(MmsqaError):
    """An output cannot be written (it would overwrite an input, or the folder is not writable)."""


class WorkerError(MmsqaError):
    """A worker process ended without its result: killed by a signal (the out-of-memory killer
    among them, said only where the system counted it), exited, or its error could not be sent
    back. The message says which, and what the worker was working on."""
