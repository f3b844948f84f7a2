"""Errors across process boundaries: every error reaches the user word for word from a forked
worker, a background process and a Dask worker, and a worker that dies (a signal, an exit, an
error that cannot travel) ends the work within seconds with a message that says what happened,
leaving no process behind."""

from __future__ import annotations

import os
import pickle
import signal
import time

import numpy as np
import pytest
from helpers import running_children

import mmsqa.errors as errors
from mmsqa.errors import InputError, MmsqaError, TimeRangeError, WorkerError
from mmsqa.runtime import ends
from mmsqa.runtime.background import Background
from mmsqa.runtime.parallel import map_processes

ERRORS = [getattr(errors, name) for name in errors.__all__]


def _make(cls: type[MmsqaError]) -> MmsqaError:
    if issubclass(cls, InputError):
        return cls("/data/pass01_S1.laz", f"{cls.__name__} problem", "the fix")
    return cls(f"{cls.__name__}: the message")


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_every_error_pickles_with_its_message_and_fields(cls):
    error = _make(cls)
    error.note = "kept"  # type: ignore[attr-defined]
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is cls and str(back) == str(error) and back.note == "kept"  # type: ignore[attr-defined]
    if isinstance(error, InputError):
        assert (back.path, back.problem, back.fix) == (error.path, error.problem, error.fix)


def _raise(name: str) -> None:
    raise _make(getattr(errors, name))


def _raise_second(item: tuple[str, int]) -> int:
    name, i = item
    if i == 1:
        _raise(name)
    return i


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_an_error_in_a_forked_worker_is_raised_here_word_for_word(cls):
    with pytest.raises(cls) as caught:
        map_processes(_raise_second, [(cls.__name__, i) for i in range(4)], workers=2)
    assert str(caught.value) == str(_make(cls))


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_an_error_in_a_background_process_is_raised_at_the_join(cls):
    side = Background()
    side.start("the figures", lambda: _raise(cls.__name__))
    with pytest.raises(cls) as caught:
        side.join()
    assert str(caught.value) == str(_make(cls))


def _dies_while_another_sends(i: int) -> object:
    if i == 0:
        time.sleep(0.3)
        os.kill(os.getpid(), signal.SIGKILL)
    if i == 1:
        return np.ones(40_000_000)  # 320 MB: far more than a pipe holds
    time.sleep(5)
    return i


def test_a_worker_killed_while_another_sends_a_large_result_ends_in_seconds():
    """Python 3.11's ProcessPoolExecutor hung here for ever (the shutdown joined a worker that
    was blocked writing into the result pipe)."""
    start = time.monotonic()
    with pytest.raises(WorkerError, match=r"killed by SIGKILL \(9\) while working on item 1 of 4"):
        map_processes(_dies_while_another_sends, range(4), workers=2)
    assert time.monotonic() - start < 10
    assert running_children() == []


class _NoPickle(Exception):
    def __init__(self) -> None:
        super().__init__("the scanner's own words")
        self.handle = lambda: None  # a lambda does not pickle


class _NoUnpickle(Exception):
    """Pickles, but unpickling calls it with its message alone (mmsqa's errors did this)."""

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")


def _fails(kind: str) -> None:
    if kind == "no pickle":
        raise _NoPickle
    if kind == "no unpickle":
        raise _NoUnpickle("a.laz", "the reader's own words")
    if kind == "exit":
        os._exit(3)
    if kind == "segfault":
        import faulthandler

        faulthandler.disable()  # pytest's: it would print the worker's stack
        os.kill(os.getpid(), signal.SIGSEGV)


def _fails_second(item: tuple[str, int]) -> int:
    kind, i = item
    if i == 1:
        _fails(kind)
    time.sleep(0.2)
    return i


@pytest.mark.parametrize(
    "kind, said",
    [
        (
            "no pickle",
            r"item 2 of 4: _NoPickle: the scanner's own words, which could not be sent back",
        ),
        (
            "no unpickle",
            r"item 2 of 4: _NoUnpickle: a.laz: the reader's own words, which could not be read back",
        ),
        ("exit", r"exited with code 3 while working on item 2 of 4, without sending its result"),
        ("segfault", r"ended by SIGSEGV \(11\) while working on item 2 of 4"),
    ],
)
def test_a_worker_whose_error_cannot_travel_or_that_ends_is_said(kind, said):
    start = time.monotonic()
    with pytest.raises(WorkerError, match=said):
        map_processes(_fails_second, [(kind, i) for i in range(4)], workers=2)
    assert time.monotonic() - start < 10
    assert running_children() == []


@pytest.mark.parametrize(
    "kind, said",
    [
        (
            "no pickle",
            r"writing the figures failed in a background process: _NoPickle: the scanner's own words, which could not be sent",
        ),
        (
            "no unpickle",
            r"writing the figures failed in a background process, with an error that could not be read back",
        ),
        ("exit", r"exited with code 3 while working on the figures \(in the background\)"),
    ],
)
def test_a_background_process_whose_error_cannot_travel_or_that_ends_is_said(kind, said):
    side = Background()
    side.start("the figures", lambda: _fails(kind))
    with pytest.raises(WorkerError, match=said):
        side.join()
    assert running_children() == []


def _killed(i: int) -> int:
    if i == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.2)
    return i


def test_killed_for_memory_is_said_only_on_the_out_of_memory_killers_count(monkeypatch):
    with pytest.raises(WorkerError) as caught:
        map_processes(_killed, range(3), workers=2)
    assert "killed for memory" not in str(caught.value) and "did not count it" in str(caught.value)
    calls: list[int] = []

    def counted() -> int:  # 4 before the work, 5 after: the killer ended one process
        calls.append(1)
        return 4 if len(calls) == 1 else 5

    monkeypatch.setattr(ends, "oom_kills", counted)
    monkeypatch.setattr("mmsqa.runtime.forkpool.oom_kills", ends.oom_kills)
    with pytest.raises(
        WorkerError,
        match=r"killed for memory while working on item 2 of 3: the system's "
        r"out-of-memory killer ended 1 process\(es\)",
    ):
        map_processes(_killed, range(3), workers=2)


def test_a_sigkill_near_the_memory_budget_is_said_to_be_memory_most_likely():
    with pytest.raises(WorkerError, match=r"memory budget: most likely for memory"):
        map_processes(_killed, range(3), workers=2, budget=2**20)  # 1 MB: every process is near it


def test_the_out_of_memory_count_is_read_where_the_system_keeps_it():
    assert ends.oom_kills() >= 0
    assert any(p.exists() for p in ends._cgroup_counters()), "no counter found on this Linux"


def _slow_then_ok(i: int) -> int:
    time.sleep(0.3)
    return i * i


def test_a_task_error_lets_the_running_items_finish_and_starts_no_new_one(tmp_path):
    def marking(i: int) -> int:
        (tmp_path / f"started{i}").touch()
        if i == 0:
            raise TimeRangeError("a.laz", "times outside", "check")
        return _slow_then_ok(i)

    with pytest.raises(TimeRangeError):
        map_processes(marking, range(8), workers=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["started0", "started1"]
    assert running_children() == []


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    import dask

    # one try per task: a killed worker's task is given up at once (the default retries it 3 times)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            with distributed.Client(cluster) as client:
                yield client


@pytest.mark.slow
@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_an_error_on_a_dask_worker_is_raised_here_word_for_word(dask_client, cls):
    from mmsqa.runtime.executors import DaskExecutor

    with pytest.raises(cls) as caught:
        DaskExecutor(dask_client).map(_raise_second, [(cls.__name__, i) for i in range(4)])
    assert str(caught.value) == str(_make(cls))


@pytest.mark.slow
def test_a_killed_dask_worker_is_said_in_words(dask_client):
    from mmsqa.runtime.executors import DaskExecutor

    start = time.monotonic()
    with pytest.raises(
        WorkerError,
        match=r"on the Dask cluster, every worker that ran item 2 of 3 died "
        r"while running it \(1 tries, the last on tcp://",
    ):
        DaskExecutor(dask_client).map(_killed, range(3))
    assert time.monotonic() - start < 60
