import math

import numpy as np
import pytest

from mmsqa.runtime.parallel import default_workers, map_processes


def test_map_processes_equals_a_plain_map():
    items = [1.0, 4.0, 9.0, 16.0, 25.0]
    assert map_processes(math.sqrt, items, workers=2) == [math.sqrt(v) for v in items]
    assert map_processes(math.sqrt, items, workers=1) == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert map_processes(math.sqrt, []) == []
    assert default_workers() >= 1


def test_stream_is_the_same_with_one_or_more_threads(small_mission):
    import numpy as np

    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.pointstream import stream_points

    m = load_mission(small_mission)
    sensor, path = m.all_files()[0]
    a = [b.scanner for b in stream_points(m, sensor, path, 50_000, workers=1)]
    b = [b.scanner for b in stream_points(m, sensor, path, 50_000, workers=3)]
    np.testing.assert_array_equal(np.concatenate(a), np.concatenate(b))


def test_memory_budget_sets_the_number_of_workers():
    from mmsqa.runtime.executors import MAIN_MEMORY, WORKER_MEMORY, LocalExecutor, parse_memory

    assert parse_memory("4GB") == 4 * 2**30
    assert parse_memory("512 MB") == 512 * 2**20
    assert parse_memory("1.5G") == int(1.5 * 2**30)
    two = MAIN_MEMORY + 2 * WORKER_MEMORY + 1
    assert LocalExecutor(workers=8, memory=two).workers == 2
    assert LocalExecutor(workers=1, memory=two).workers == 1
    assert LocalExecutor(workers=3).workers == 3


def test_a_memory_budget_that_is_not_a_size_is_refused():
    import pytest

    from mmsqa.errors import ConfigError
    from mmsqa.runtime.executors import parse_memory

    with pytest.raises(ConfigError, match="'four gigs' is not a size.*like 4GB"):
        parse_memory("four gigs")


def test_a_memory_budget_too_small_for_one_worker_is_refused():
    import pytest

    from mmsqa.errors import ConfigError
    from mmsqa.runtime.executors import LocalExecutor

    with pytest.raises(ConfigError, match="holds no worker.*need 1.7 GB"):
        LocalExecutor(memory=2**30)


def test_the_project_file_sets_the_execution(small_mission, tmp_path):
    import shutil

    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executing import executor_for

    project = tmp_path / "project.toml"
    text = (
        (small_mission / "project.toml").read_text().replace('"lidar/', f'"{small_mission}/lidar/')
    )
    for name in ("trajectory.sbet", "trajectory.smrmsg", "calibration.toml", "control.csv"):
        shutil.copy(small_mission / name, tmp_path / name)
    project.write_text(text + '\n[execution]\nworkers = 1\nmemory = "8GB"\n')
    m = load_mission(project)
    ex = executor_for(m)
    assert ex.workers == 1 and ex.memory == 8 * 2**30
    assert executor_for(m, workers=2).workers == 2  # the command line wins


@pytest.mark.slow
def test_results_are_the_same_on_one_process_and_on_a_dask_cluster(mission, planes, tmp_path):
    """The planes stage (reading, inverse georeferencing, extraction, control location) on a real
    local Dask cluster of two worker processes gives the same tie samples, bit for bit, as the two
    local processes of the `planes` fixture (and one local process: the run on one process gives
    the recorded reference, test_run.py's test_outputs_are_those_recorded); so does applying
    corrections to the points."""
    from dataclasses import fields

    import laspy
    import numpy as np
    import pytest

    distributed = pytest.importorskip("distributed")
    from mmsqa.adjustment.stage import adjust
    from mmsqa.apply.stage import apply_corrections
    from mmsqa.planes.stage import extract_tie_planes
    from mmsqa.runtime.executors import DaskExecutor, LocalExecutor
    from mmsqa.segmentation.segments import segment_mission

    corr = adjust(mission, planes.samples, segment_mission(mission)).corrections
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            ex = DaskExecutor(client)
            assert "2 worker(s)" in ex.describe()
            # the sample store where the cluster's workers reach it (here: this machine's disk)
            dask = extract_tie_planes(mission, executor=ex, store=tmp_path / "dask-store")
            files = mission.all_files()[:2]
            a = apply_corrections(mission, corr, tmp_path / "a", files, executor=ex)
        # the command line connects its own client to a named scheduler and closes it after
        import argparse

        from mmsqa.cli.commands import _executor

        args = argparse.Namespace(workers=None, scheduler=cluster.scheduler_address, memory=None)
        with _executor(mission, args) as own:
            assert own.client.status == "running"
        assert own.client.status == "closed"
    b = apply_corrections(mission, corr, tmp_path / "b", files, executor=LocalExecutor(1))
    for f in fields(dask.samples):
        ref = getattr(planes.samples, f.name)
        np.testing.assert_array_equal(getattr(dask.samples, f.name), ref, err_msg=f.name)
    assert len(dask.ties) == len(planes.ties) > 50
    for fa, fb in zip(a.files, b.files, strict=True):
        pa, pb = laspy.read(fa.target), laspy.read(fb.target)
        assert fa.points == fb.points > 0
        for d in ("X", "Y", "Z", "gps_time"):
            np.testing.assert_array_equal(pa[d], pb[d])


def test_a_scheduler_that_does_not_answer_is_named(monkeypatch):
    import socket

    import pytest

    from mmsqa.errors import ConfigError
    from mmsqa.runtime.executors import DaskExecutor

    pytest.importorskip("distributed")
    with socket.socket() as s:  # a port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ConfigError, match=f"no Dask scheduler answers at tcp://127.0.0.1:{port}"):
        DaskExecutor(f"tcp://127.0.0.1:{port}", timeout=2)


def test_a_scheduler_without_the_dask_package_says_what_to_install(monkeypatch):
    import sys

    import pytest

    from mmsqa.errors import ConfigError
    from mmsqa.runtime.executors import DaskExecutor

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"needs the package 'distributed'.*mmsqa\[dask\]"):
        DaskExecutor("tcp://127.0.0.1:8786")


_STARTS_POOLS = """
import math, sys
from mmsqa.runtime.parallel import map_processes
from mmsqa.runtime.signals import install_stop_handlers
install_stop_handlers()  # as the command line does
print("ready", flush=True)  # the test signals only once the handlers are in place
try:
    while True:
        map_processes(math.sqrt, [1.0, 2.0, 3.0, 4.0], workers=2)
except KeyboardInterrupt:
    sys.exit(130)
"""


@pytest.mark.slow
def test_sigterm_while_process_pools_start_always_unwinds():
    """A process that starts pool after pool gets SIGTERM at random moments: it always unwinds
    cleanly. A KeyboardInterrupt raised inside the pool's machinery (while it started or joined
    its manager thread) used to leave a pool that could neither run nor shut down (a
    RuntimeError in CI, a hang in a stress test); inside a pool the signal is now only
    remembered, and the pool's loop stops at its next poll."""
    import random
    import signal
    import subprocess
    import sys
    import time

    rng = random.Random(5)
    for _ in range(8):
        proc = subprocess.Popen(
            [sys.executable, "-c", _STARTS_POOLS], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        # On a loaded machine the import alone can outlast a fixed delay, and a SIGTERM before
        # the handlers are installed kills the process the default way (-15): wait for them.
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        time.sleep(0.05 + 0.6 * rng.random())
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err.decode()[-2000:]


def test_the_budget_is_checked_again_against_what_the_main_process_holds(monkeypatch, caplog):
    import mmsqa.runtime.executors as par

    ex = par.LocalExecutor(workers=4, memory=par.MAIN_MEMORY + 3 * par.WORKER_MEMORY + 1)
    assert ex.workers == 3
    monkeypatch.setattr(par, "resident_memory", lambda: par.MAIN_MEMORY)
    assert ex.fitting_workers() == 3
    monkeypatch.setattr(par, "resident_memory", lambda: par.MAIN_MEMORY + 2 * par.WORKER_MEMORY)
    assert ex.fitting_workers() == 1  # the main process grew: fewer workers for the next pool
    monkeypatch.setattr(par, "resident_memory", lambda: par.MAIN_MEMORY + 4 * par.WORKER_MEMORY)
    assert ex.fitting_workers() == 1
    assert "the budget may be exceeded" in caplog.text
    assert par.resident_memory() is None or par.resident_memory() > 10 * 2**20


@pytest.mark.slow
def test_workers_share_the_stage_mission(mission, tmp_path):
    """A stage shares its mission with the tasks (forked workers inherit it, trajectory and all,
    instead of loading it for every file); another project is loaded anew."""
    import shutil

    from mmsqa.project.mission import share_mission, task_mission
    from mmsqa.runtime.executors import LocalExecutor

    with share_mission(mission):
        assert task_mission(str(mission.path)) is mission
        other = tmp_path / "other"
        shutil.copytree(mission.root, other, ignore=shutil.ignore_patterns("mmsqa-out", "truth"))
        assert task_mission(other / "project.toml") is not mission
        # in a forked worker the shared mission's trajectory is there without being computed again
        ids = LocalExecutor(2).map(_trajectory_id, [str(mission.path)] * 2)
        assert ids == [id(mission.local_trajectory)] * 2
    assert task_mission(str(mission.path)) is not mission  # and the stage holds it no longer


def _trajectory_id(project: str) -> int:
    from mmsqa.compiled import _first
    from mmsqa.project.mission import task_mission

    m = task_mission(project)
    # computed before the fork, not in the worker: the trajectory in the local frame, the
    # control's local coordinates, the point CRS's transformers, numba's code generator
    assert "local_trajectory" in vars(m)
    assert "_control_local" in vars(m)
    assert {"_forward", "_backward"} <= set(vars(m.point_crs))
    assert _first.signatures  # its kernel loaded: numba set up
    return id(m.local_trajectory)


def test_control_local_is_a_copy_of_the_coordinates_computed_once(mission):
    first = mission.control_local()
    first += 100.0  # a caller's change stays its own
    again = mission.control_local()
    assert np.abs(again - first).min() > 99.0
    assert again is not mission.control_local()


def test_closures_called_on_forked_processes_come_back_in_order():
    from mmsqa.runtime.parallel import call_forked

    values = [3.0, 1.0, 4.0, 1.5]
    thunks = [lambda v=v: (v, math.sqrt(v)) for v in values]  # closures: never pickled
    assert call_forked(thunks, 2) == [(v, math.sqrt(v)) for v in values]
    assert call_forked(thunks[:1], 2) == [(3.0, math.sqrt(3.0))]


def test_background_outputs_are_there_after_the_join_and_their_error_comes_back(tmp_path):
    import os

    from mmsqa.errors import OutputError
    from mmsqa.runtime.background import Background

    def write(name):
        (tmp_path / name).write_text(str(os.getpid()))

    with Background() as side:
        side.start("a table", lambda: write("a.txt"))
        figure = side.start("a figure", lambda: (write("b.txt"), [tmp_path / "b.txt"])[1])
        with pytest.raises(RuntimeError, match="not done yet"):
            figure.result()
    # written by other processes than this one, and both there once the block is left; what
    # the work returns comes back
    pids = {(tmp_path / n).read_text() for n in ("a.txt", "b.txt")}
    assert len(pids) == 2 and str(os.getpid()) not in pids
    assert figure.result() == [tmp_path / "b.txt"]

    def fail():
        raise OutputError(f"{tmp_path / 'c.txt'}: the disk is full")

    side = Background()
    side.start("a failing output", fail)
    side.start("a good one", lambda: write("d.txt"))
    with pytest.raises(OutputError, match="the disk is full"):
        side.join()
    assert (tmp_path / "d.txt").exists()  # the others finish

    inline = Background(enabled=False)  # one process: done at once, here
    assert inline.start("a table", lambda: (write("e.txt"), 7)[1]).result() == 7
    assert (tmp_path / "e.txt").read_text() == str(os.getpid())
    with pytest.raises(OutputError):
        inline.start("a failing output", fail)


def test_a_task_alone_takes_every_core_and_gives_the_same(mission):
    """A stage of one file runs it in the main process, which then decodes (lazrs' threaded
    codec) and works out its blocks of points on every core the workers would have had; tasks
    in forked workers take one thread. The scan gives the same patches and looks either way."""
    from mmsqa.planes.scan import ScanJob, scan_file
    from mmsqa.project.mission import share_mission
    from mmsqa.runtime.executing import threads_for as _threads_for
    from mmsqa.runtime.executors import LocalExecutor

    assert LocalExecutor(2).threads_for(1) == 2 and LocalExecutor(2).threads_for(3) == 1
    assert LocalExecutor(1).threads_for(1) == 1
    assert _threads_for(object(), 1) == 1  # a cluster's tasks: one thread each
    with share_mission(mission):
        one = scan_file(ScanJob(str(mission.path), 0))
        two = scan_file(ScanJob(str(mission.path), 0, threads=2))
    assert len(one.patches) > 20
    assert [(p.n, p.s.tolist(), p.sample_t.tolist()) for p in two.patches] == [
        (p.n, p.s.tolist(), p.sample_t.tolist()) for p in one.patches
    ]
    assert [repr(o.centroid) for o in two.control] == [repr(o.centroid) for o in one.control]


def test_one_worker_works_out_the_blocks_in_the_calling_thread():
    """With one worker the per-point blocks run in the thread that reads (a fresh thread would
    set PROJ up again for itself, 90 ms a file); an error comes back through the result, as a
    pool's does; with more workers they run on a pool."""
    import threading

    from mmsqa.runtime.pointstream import block_pool

    here = threading.get_ident()
    with block_pool(1) as pool:
        assert pool.submit(threading.get_ident).result() == here
        failed = pool.submit(lambda: 1 / 0)
        with pytest.raises(ZeroDivisionError):
            failed.result()
    with block_pool(2) as pool:
        assert pool.submit(threading.get_ident).result() != here


_SET_UP: list[str] = []


def _set_up_here(_: int) -> int:
    """In a worker: how much set-up it inherited (forked before the set-up ran)."""
    return len(_SET_UP)


def test_work_beside_the_workers_runs_once_here_while_they_work(caplog):
    """:func:`while_workers_run`: done once, in this process, after the workers are forked (they
    do not inherit it); its value and its error come back from ``result()``; without workers
    to wait for, ``result()`` does it; cancelled, it is not done."""
    import logging

    from mmsqa.runtime.parallel import while_workers_run

    _SET_UP.clear()
    imported = while_workers_run(lambda: _SET_UP.append("imported") or "value")
    failing = while_workers_run(lambda: 1 / 0)
    with caplog.at_level(logging.DEBUG, logger="mmsqa.runtime.parallel"):
        assert map_processes(_set_up_here, range(4), workers=2) == [0, 0, 0, 0]
    assert _SET_UP == ["imported"] and imported.result() == "value"
    assert "work beside the workers failed: division by zero" in caplog.text
    with pytest.raises(ZeroDivisionError):
        failing.result()
    assert map_processes(_set_up_here, range(4), workers=2) == [1, 1, 1, 1]  # inherited now
    assert _SET_UP == ["imported"]  # once
    alone = while_workers_run(lambda: _SET_UP.append("alone") or 2)
    assert map_processes(_set_up_here, range(4), workers=1) == [1, 1, 1, 1]  # no workers forked
    assert alone.result() == 2 and _SET_UP == ["imported", "alone"]
    dropped = while_workers_run(lambda: _SET_UP.append("dropped"))
    dropped.cancel()
    map_processes(_set_up_here, range(4), workers=2)
    assert _SET_UP == ["imported", "alone"]
