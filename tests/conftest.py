"""Shared fixtures: the real files in ../shared/data (skipped when absent) and one small
simulated mission per test session."""

from __future__ import annotations

import shutil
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


@pytest.fixture(scope="session")
def small_mission(tmp_path_factory) -> Path:
    """A simulated mission (preset small, seed 7): the folder with project.toml and truth/."""
    from mmsqa.simulate.mission import simulate

    out = tmp_path_factory.mktemp("sim") / "mission"
    simulate(out, seed=7, preset_name="small", show_progress=False)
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
