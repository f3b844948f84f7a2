"""Run a stage and its writer, as the command line does, for the tests that read outputs back."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Written:
    """A stage's result and the folder its writer filled; the result's fields read through."""

    result: Any
    folder: Path
    figures: list[Path] = field(default_factory=list)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.result, name)


def segmented(mission: Any, folder: Path, edited: Path | None = None) -> Written:
    from mmsqa.report.segments import write_segment_outputs
    from mmsqa.segmentation.stage import segment

    result = segment(mission, edited=edited)
    return Written(result, Path(folder), write_segment_outputs(result, mission, Path(folder)))


def planes_written(mission: Any, folder: Path, segmentation: Any = None, **kw: Any) -> Written:
    from mmsqa.planes.stage import extract_tie_planes
    from mmsqa.report.planes import write_planes_outputs
    from mmsqa.segmentation.segments import segment_mission

    segmentation = segmentation or segment_mission(mission)
    result = extract_tie_planes(mission, segmentation, store=Path(folder) / ".patch-samples", **kw)
    write_planes_outputs(result, mission, segmentation, Path(folder))
    return Written(result, Path(folder))


def small_problem(mission: Any, samples: Any, segmentation: Any) -> Any:
    """The adjustment's working state (:class:`mmsqa.adjustment.solve.Problem`) of a mission's
    samples, with the project's settings."""
    from mmsqa.adjustment.estimate import build_problem

    return build_problem(
        samples,
        segmentation,
        mission.local_trajectory,
        mission.accuracy,
        mission.calibration,
        mission.config.adjust,
    )


def adjusted(mission: Any, samples: Any, segmentation: Any, folder: Path, **kw: Any) -> Written:
    from mmsqa.adjustment.stage import adjust
    from mmsqa.pipeline import write_adjustment

    result = adjust(mission, samples, segmentation, **kw)
    write_adjustment(result, mission, segmentation, Path(folder))
    return Written(result, Path(folder))


def simulated_run(
    tmp_path_factory: Any, name: str, seed: int, sparser: float = 2.0, **changes: Any
) -> tuple:
    """Simulate preset ``name`` (``changes`` to its settings) and run it whole on two workers:
    the mission, the run's result and its points' errors against the truth."""
    import dataclasses

    from mmsqa.pipeline import run
    from mmsqa.project.mission import load_mission
    from mmsqa.runtime.executors import LocalExecutor
    from mmsqa.simulate.evaluate import point_errors
    from mmsqa.simulate.mission import simulate
    from mmsqa.simulate.presets import preset

    cfg = preset(name)
    # a spinning sensor fires ``sparser`` times less often (a lighter mission, the same geometry)
    scanners = tuple(
        dataclasses.replace(s, angle_step_deg=sparser * s.angle_step_deg) for s in cfg.scanners
    )
    if cfg.scanners[0].beams_deg:
        changes.setdefault("scanners", scanners)
    folder = tmp_path_factory.mktemp(name) / "mission"
    sim = simulate(folder, seed=seed, config=cfg.with_(**changes), show_progress=False)
    mission = load_mission(sim.project)
    result = run(mission, executor=LocalExecutor(2))
    corrected = None if result.applied is None else result.folder / "corrected" / "lidar"
    return mission, result, point_errors(mission, corrected)


def digest(paths: Iterable[Path]) -> dict[Path, str]:
    """Each file's SHA-256, to show that inputs were not touched."""
    return {Path(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def _running() -> list[tuple[int, int, int]]:
    """(pid, parent, process group) of every process that has not exited. Workers that died
    are zombies until their parent or the machine's init reaps them (this sandbox's init takes
    1 to 2 s): exited, not left running."""
    running = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):  # gone while we looked
            continue
        state, parent, group = fields[0], int(fields[1]), int(fields[2])  # after the name
        if state not in ("Z", "X"):
            running.append((int(stat.parent.name), parent, group))
    return running


def running_in_group(pgid: int) -> list[int]:
    """The processes of process group ``pgid`` that have not exited. Where /proc cannot tell,
    any process of the group counts (``killpg(pgid, 0)``)."""
    if not Path("/proc/self/stat").exists():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return []
        return [pgid]
    return [pid for pid, _, group in _running() if group == pgid]


def running_children(parent: int | None = None) -> list[int]:
    """The child processes of ``parent`` (this process by default) that have not exited."""
    parent = os.getpid() if parent is None else parent
    return [pid for pid, ppid, _ in _running() if ppid == parent]
