"""mmsqa: post-mission quality assurance and self-calibration for survey-grade mobile lidar.

Public API (verbs are functions, data are frozen dataclasses)::

    import mmsqa
    mission = mmsqa.load_mission("project.toml")
    mmsqa.simulate_mission("mission", seed=1, preset_name="small")
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mmsqa")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

from .errors import ConfigError, CrsError, InputError, MmsqaError, OutputError, TimeRangeError  # noqa: E402
from .georeference import (  # noqa: E402
    SensorCalibration,
    SensorCorrection,
    georeference,
    georeference_partials,
    inverse_georeference,
)
from .info import mission_info  # noqa: E402
from .mission import Mission, load_mission  # noqa: E402
from .pointstream import stream_points  # noqa: E402
from .trajectory import LocalTrajectory, Pose, Trajectory, TrajectoryAccuracy  # noqa: E402


def simulate_mission(*args, **kwargs):  # heavy module, imported on use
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
]
