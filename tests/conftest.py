"""Shared fixtures: the real files in ../shared/data (skipped when absent) and one small
simulated mission per test session."""

from __future__ import annotations

import fcntl
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = ROOT.parent / "shared" / "data"


def shared_file(*parts: str) -> Path:
    """A file of ../shared/data; the test is skipped when that folder is absent."""
    path = SHARED_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"real data not available: {path}")
    return path


SMALL = "small-mission-seed7"  #: the shared simulation's folder, beside the test processes'


def _simulate_small(out: Path) -> None:
    from mmsqa.simulate.mission import simulate

    simulate(out, seed=7, preset_name="small", show_progress=False)


def _simulate_shared(shared: Path) -> None:
    """Simulate into ``shared`` whole, or not at all (a failed simulation leaves nothing)."""
    partial = shared.with_name(shared.name + ".part")
    shutil.rmtree(partial, ignore_errors=True)
    _simulate_small(partial)
    partial.rename(shared)


def pytest_sessionstart(session: pytest.Session) -> None:
    """With several test processes: the small mission simulated once, in a process of its own
    started here, while the test processes run the tests that do not need it. It holds the
    lock on the shared folder until the mission is there; the fixture waits on that lock."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    shared = config._tmp_path_factory.getbasetemp() / SMALL  # type: ignore[attr-defined]
    lock = open(f"{shared}.lock", "w")  # handed on to the process below
    fcntl.flock(lock, fcntl.LOCK_EX)
    code = f"import conftest, pathlib; conftest._simulate_shared(pathlib.Path({str(shared)!r}))"
    config._small_mission = subprocess.Popen(  # type: ignore[attr-defined]
        [sys.executable, "-c", code], cwd=Path(__file__).parent, pass_fds=[lock.fileno()]
    )
    lock.close()  # the process holds the lock now, until it ends


def pytest_sessionfinish(session: pytest.Session) -> None:
    simulating = getattr(session.config, "_small_mission", None)
    if simulating is not None:
        simulating.wait()


@pytest.fixture(scope="session")
def small_mission(tmp_path_factory, worker_id) -> Path:
    """A simulated mission (preset small, seed 7): the folder with project.toml and truth/,
    this test process's own. Simulated once for the session's test processes (beside the
    first tests: :func:`pytest_sessionstart`) and copied for each, so that no test process
    sees another's outputs."""
    out = tmp_path_factory.mktemp("sim") / "mission"
    if worker_id == "master":  # one test process
        _simulate_small(out)
        return out
    shared = tmp_path_factory.getbasetemp().parent / SMALL
    with open(f"{shared}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        if not (shared / "project.toml").exists():  # its process failed: said here
            _simulate_shared(shared)
    shutil.copytree(shared, out)
    return out


@pytest.fixture(scope="session")
def mission(small_mission):
    """The small simulated mission, loaded."""
    from mmsqa.project.mission import load_mission

    return load_mission(small_mission)


@pytest.fixture(scope="session")
def truth(small_mission) -> dict:
    """The small mission's truth.toml (passes, GNSS episodes, calibration errors)."""
    import tomllib

    return tomllib.loads((small_mission / "truth" / "truth.toml").read_text())


@pytest.fixture(scope="session")
def planes(mission, tmp_path_factory):
    """The planes stage on the small mission (segmented automatically), its outputs written."""
    from helpers import planes_written

    return planes_written(mission, tmp_path_factory.mktemp("planes"), workers=2)


@pytest.fixture(scope="session")
def segmentation(mission):
    """The small mission's segmentation, as the run makes it."""
    from mmsqa.segmentation.segments import segment_mission

    return segment_mission(mission)


@pytest.fixture(scope="session")
def samples(planes):
    """The small mission's tie-plane and control samples (the adjustment's input)."""
    return planes.samples


INPUTS = ("project.toml", "calibration.toml", "trajectory.sbet", "trajectory.smrmsg", "control.csv")


def pass_one(small_mission: Path, dst: Path) -> Path:
    """Into ``dst``: a copy of the small mission's inputs with pass 1 only (cheap to modify)."""
    dst.mkdir(exist_ok=True)
    for name in INPUTS:
        shutil.copy(small_mission / name, dst / name)
    (dst / "lidar").mkdir()
    for s in ("S1", "S2"):
        shutil.copy(small_mission / "lidar" / f"pass01_{s}.laz", dst / "lidar" / f"pass01_{s}.laz")
    return dst


@pytest.fixture
def copy(small_mission, tmp_path):
    """A copy of the small mission's inputs with pass 1 only (cheap to modify)."""
    return pass_one(small_mission, tmp_path / "m")
