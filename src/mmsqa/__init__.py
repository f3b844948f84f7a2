"""mmsqa: post-mission quality assurance and self-calibration for survey-grade mobile lidar.

Public API: verbs are functions, their results frozen dataclasses; the writers take results::

    import mmsqa
    mission = mmsqa.load_mission("project.toml")
    seg = mmsqa.segment(mission)
    ties = mmsqa.extract_tie_planes(mission, seg.segmentation)
    result = mmsqa.adjust(mission, ties, seg.segmentation)
    applied = mmsqa.apply_corrections(mission, result.corrections, "out/corrected")
    summary = mmsqa.write_report("out/report", mission, seg, result, applied)

or all of it, with every output written: ``mmsqa.run(mission, "out")``.
"""

from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("mmsqa")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

from .adjustment.result import AdjustmentResult, Removal, SensorEstimate
from .adjustment.stage import adjust
from .apply.stage import ApplyResult, apply_corrections
from .core.georeference import (
    SensorCalibration,
    SensorCorrection,
    georeference,
    georeference_partials,
    inverse_georeference,
)
from .core.local_trajectory import LocalTrajectory, Pose
from .core.trajectory import Trajectory, TrajectoryAccuracy
from .errors import ConfigError, CrsError, InputError, MmsqaError, OutputError, TimeRangeError
from .pipeline import RunResult, run
from .planes.stage import TiePlanesResult, extract_tie_planes
from .project.info import mission_info
from .project.mission import Mission, load_mission
from .qa.verdict import Verdict, judge
from .report.qa import write_report
from .report.summary import QaSummary
from .runtime.pointstream import stream_points
from .segmentation.stage import SegmentResult, segment


def simulate_mission(*args: Any, **kwargs: Any) -> Any:  # heavy module, imported on use
    """Simulate a mission; see :func:`mmsqa.simulate.mission.simulate`."""
    from .simulate.mission import simulate

    return simulate(*args, **kwargs)


__all__ = [
    "__version__",
    "MmsqaError",
    "InputError",
    "ConfigError",
    "CrsError",
    "TimeRangeError",
    "OutputError",
    "SensorCalibration",
    "SensorCorrection",
    "georeference",
    "inverse_georeference",
    "georeference_partials",
    "Mission",
    "load_mission",
    "mission_info",
    "stream_points",
    "Trajectory",
    "TrajectoryAccuracy",
    "LocalTrajectory",
    "Pose",
    "simulate_mission",
    "segment",
    "SegmentResult",
    "extract_tie_planes",
    "TiePlanesResult",
    "adjust",
    "AdjustmentResult",
    "Removal",
    "SensorEstimate",
    "apply_corrections",
    "ApplyResult",
    "write_report",
    "QaSummary",
    "Verdict",
    "judge",
    "run",
    "RunResult",
]
