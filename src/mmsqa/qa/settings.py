"""The QA's settings: the verdict's tolerances ([qa]) and the swath separation ([separation])."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..project.fields import documented

__all__ = ["QaConfig", "SeparationConfig"]


@dataclass(frozen=True)
class QaConfig:
    """The tolerances a contract states, and what the verdict treats as untrustworthy. Accuracy
    classes after the ASPRS Positional Accuracy Standards, Edition 2 (2023): named by their RMSE,
    the checkpoints' own survey accuracy combined in quadrature with the RMSE found against them."""

    horizontal_rmse: float = documented(
        "horizontal accuracy class the delivery must meet: largest RMSE_H (radial) [m]; 0: none"
        " stated (the verdict is then at best amber)",
        default=0.0,
    )
    vertical_rmse: float = documented(
        "vertical accuracy class the delivery must meet: largest RMSE_V [m]; 0: none stated",
        default=0.0,
    )
    relative_rmse: float = documented(
        "largest RMS disagreement between passes (and between sensors) on the tie planes and in"
        " the swath separation on smooth ground and facades after the adjustment, the relative"
        " accuracy [m]; 0: none stated",
        default=0.0,
    )
    min_check_points: int = documented(
        "fewest independent check points for a product accuracy assessment (ASPRS Edition 2: 30);"
        " fewer make the verdict amber",
        default=30,
    )
    max_set_aside: float = documented(
        "largest share of the check points set aside (no look located, or every look set aside:"
        " another surface, looks that disagree) before the verdict turns amber [-]",
        default=0.2,
    )
    prior_pull: float = documented(
        "a calibration correction this many a-priori sigmas from zero is held by its prior against"
        " the data: untrustworthy (red) [-]",
        default=3.0,
    )
    scan_plane_tolerance: float = documented(
        "the beams recovered from the delivered points with the given trajectory, times and"
        " calibration lie in the scanner's scan plane; a tilt or scatter out of it beyond this says"
        " the inputs do not belong together (another calibration, times that do not match, a file"
        " in the wrong sensor group): untrustworthy (red) [deg]",
        default=0.05,
    )
    max_sigma0: float = documented(
        "a-posteriori sigma0 above this: the model does not fit the data (a wrong calibration"
        " file, two scanners in one sensor group): untrustworthy (red) [-]",
        default=3.0,
    )


@dataclass(frozen=True)
class SeparationConfig:
    """Swath separation: how far the passes and sensors lie apart on smooth surfaces, cell by
    cell (:mod:`mmsqa.qa.separation`); images (GeoTIFF, PNG) and RMS per pass pair."""

    enabled: bool = documented("measure the separations and write the images", default=True)
    passes: Literal["auto", "file", "point_source_id", "scanner_channel"] = documented(
        "how passes are told apart: auto, the laser-on intervals with a trajectory and the"
        " point_source_id (the flight line's) without one; file, one pass per file (with a"
        " trajectory: its laser-on interval); or the LAS dimension that numbers them",
        default="auto",
    )
    cell: float = documented("cells are cubes this large; the images' pixel [m]", default=0.5)
    min_points: int = documented(
        "a file's cell needs this many points to be judged smooth", default=10
    )
    max_rms: float = documented(
        "a cell is smooth where its points lie within this RMS of their plane (the planarity"
        " mask: vegetation, edges and corners are left out) [m]",
        default=0.015,
    )
    max_angle: float = documented(
        "two passes' planes in a cell are one surface where their normals agree within this [deg]",
        default=5.0,
    )
    ground_angle: float = documented(
        "a normal within this of vertical is ground, within this of horizontal a facade [deg]",
        default=20.0,
    )
    bands: tuple[float, ...] = documented(
        "the images' colour bands: upper bounds of the absolute separation, ascending; mobile"
        " survey grade by default, [0.08, 0.16] for the USGS Lidar Base Specification's [m]",
        default=(0.01, 0.02, 0.03),
    )
