"""QA of strips delivered without a trajectory: what the points alone can show.

Without a trajectory nothing can be calibrated or corrected: the boresight, the lever arms and
the trajectory corrections all act through the sensor's pose at each point's time. What needs
no trajectory is checked, as delivered:

* the **relative accuracy**: the swath separation between passes on smooth ground and facades
  (:mod:`mmsqa.qa.separation`; passes told apart by ``point_source_id``, the flight line's, unless
  ``[separation] passes`` says otherwise);
* the **check points**: every look at a control or check point located in the points as the
  full run locates it (:func:`mmsqa.planes.control.locate_control`: a plane fitted around a point on a
  plane, a bright target on its host surface), and the ASPRS Edition 2 accuracy of the looks.

The report says what could not be checked and why, and the verdict is at best amber: a QA of the
delivery, not of a calibration.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..adjustment.check import Separation
from ..io.las import LasSource, xyz_of
from ..planes.control import ControlObservation, locate_control
from ..planes.near import NearControl, gather_near
from ..project.mission import Mission, share_mission, task_mission
from ..runtime.executors import Executor
from .separation import SeparationResult
from .verdict import Verdict

__all__ = ["StripsResult", "delivered_control", "delivered_separations"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StripsResult:
    swath: tuple[SeparationResult, ...]
    looks: tuple[ControlObservation, ...]
    summary: dict[str, Any]  #: as report/summary.json holds it
    verdict: Verdict
    folder: Path  #: the output folder; the report is folder / "report" / "report.html"


def _file_looks(job: tuple[str, int]) -> list[ControlObservation]:
    from scipy.spatial import cKDTree

    mission = task_mission(job[0])
    k = job[1]
    sensor, path = mission.all_files()[k]
    cfg = mission.config.planes
    ctrl_local = mission.control_local()
    if len(ctrl_local) == 0:
        return []
    tree = cKDTree(ctrl_local)
    reach = max(cfg.control_radius, cfg.target_radius)
    near: dict[int, NearControl] = {}
    offset = 0
    with LasSource.open(path, threads=False) as src:
        timed = src.has_gps_time
        for chunk in src.chunks():
            x = xyz_of(chunk)
            local = mission.point_crs.to_local(mission.frame, x[:, 0], x[:, 1], x[:, 2])
            # GPS seconds of week, as the full run's looks (adjusted standard time converted)
            t = mission.point_times(src, np.asarray(chunk.gps_time)) if timed else np.zeros(len(x))
            # no trajectory: no scanner vectors
            gather_near(
                near,
                tree,
                reach,
                local,
                t,
                np.zeros((len(x), 3)),
                np.asarray(chunk.intensity),
                offset + np.arange(len(x)),
            )
            offset += len(x)
    ctrl = mission.control
    assert ctrl is not None
    shapes = [
        (ctrl.target_shape(i, cfg.target_shape), ctrl.target_size(i, cfg.target_size))
        for i in range(len(ctrl))
    ]
    return locate_control(ctrl_local, list(ctrl.kind), near, k, cfg, shapes)


def delivered_control(mission: Mission, executor: Executor) -> list[ControlObservation]:
    """Every look at every control and check point in the delivered points."""
    if mission.control is None or len(mission.control) == 0:
        return []
    jobs = [(str(mission.path), k) for k in range(len(mission.all_files()))]
    with share_mission(mission):
        parts = executor.map(_file_looks, jobs, progress="control")
    return [o for part in parts for o in part]


def delivered_separations(mission: Mission, looks: list[ControlObservation]) -> list[Separation]:
    """The located looks as :class:`~mmsqa.adjustment.check.Separation`, before = after =
    delivered. None is set aside for disagreeing with the other looks of its point, as the full
    run does after its adjustment: as delivered, looks disagree because the passes do, and
    setting them aside would hide what this QA is to show."""
    ctrl = mission.control
    if ctrl is None:
        return []
    out = []
    for o in looks:
        if not o.seen:
            continue
        role = str(ctrl.role[o.control])
        out.append(
            Separation(
                o.control,
                str(ctrl.ids[o.control]),
                role,
                o.kind,
                o.file,
                o.time,
                o.normal,
                o.separation,
                o.separation,
                False,
            )
        )
    return out
