"""What a run needs besides its stages (:func:`mmsqa.pipeline.run`): the executor, the output
folder's lock, the files' decoded copies and their release after the last read, the side
outputs written by forked processes beside the work, the patches' sample store, and a clock
per stage."""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import TypeVar

from ..io.lock import output_lock
from ..project.mission import Mission
from .background import Background, Pending
from .executing import decoded_copies, executing, release_copies
from .executors import Executor
from .parallel import default_workers

__all__ = ["RunContext", "STAGES"]

log = logging.getLogger(__name__)

R = TypeVar("R")

#: the stages a run's clock counts, in the paper's order
STAGES = ("segment", "planes", "adjust", "apply", "separation", "report")


class RunContext:
    """A run's executor, lock, decoded copies and side outputs, entered together and left
    together (an error or a stop included: the side outputs waited for, the copies and the
    patches' samples removed); ``seconds``: each stage's wall-clock time."""

    def __init__(
        self,
        mission: Mission,
        root: Path,
        workers: int | None = None,
        executor: Executor | None = None,
    ) -> None:
        self.mission, self.root = mission, Path(root)
        self._workers, self._executor = workers, executor
        self.seconds = dict.fromkeys(STAGES, 0.0)
        self._stack = ExitStack()
        self._copies_removed: Callable[[], None] = lambda: None

    def __enter__(self) -> RunContext:
        stack = self._stack.__enter__()
        try:
            self.executor = stack.enter_context(
                executing(self.mission, self._workers, self._executor)
            )
            stack.enter_context(output_lock(self.root))
            self.decoded = stack.enter_context(
                decoded_copies(self.mission, self.root, self.executor)
            )
            stack.callback(shutil.rmtree, self.samples, ignore_errors=True)
            # the side outputs in forked processes while this one goes on (with more than one
            # worker); all there at the end
            self.side = stack.enter_context(Background(enabled=self.workers > 1))
        except BaseException:
            self._stack.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> bool | None:
        return self._stack.__exit__(*exc)  # type: ignore[arg-type]

    @property
    def workers(self) -> int:
        """The executor's local worker processes (1 on a cluster)."""
        return int(getattr(self.executor, "workers", 1))

    @property
    def cores(self) -> int:
        """Threads this process may use for the work it does itself."""
        return min(self.workers, default_workers())

    @property
    def samples(self) -> Path:
        """Where the patches' samples wait between the read and the adjustment (where a
        cluster's workers reach them)."""
        return self.root / "planes" / ".patch-samples"

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Count the block's time to stage ``name``."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - start

    def count(self, seconds: dict[str, float]) -> None:
        """Count time measured elsewhere (the coarse-to-fine rounds') to its stages."""
        for name, s in seconds.items():
            self.seconds[name] += s

    def beside(self, what: str, fn: Callable[[], R]) -> Pending[R]:
        """Write a side output (``what``, for messages) in a forked process, beside the work."""
        return self.side.start(what, fn)

    def release_copies(self) -> None:
        """After the last read of the files: their decoded copies' room given back, in a
        thread beside what follows (:meth:`wait_for_copies` waits for it)."""
        self._copies_removed = release_copies(self.decoded)

    def wait_for_copies(self) -> None:
        self._copies_removed()
