"""The planes stage's settings: the project file's [planes] section."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..project.fields import documented

__all__ = ["PlanesConfig"]


@dataclass(frozen=True)
class PlanesConfig:
    """Tie planes and control in the lidar data (section 3.1 of the paper)."""

    tile_size: float = documented(
        "planes are extracted tile by tile, tiles this wide [m]", default=40.0
    )
    tile_idle: float = documented(
        "a tile is processed once no point fell in it for this long [s]", default=8.0
    )
    tile_points: int = documented(
        "a tile that a chunk of points (1 M) brings to this many points is processed at once, as "
        "if the vehicle had left it: bounds a worker's memory at any point density (64 bytes "
        "a point)",
        default=1_000_000,
    )
    from_data: bool = documented(
        "raise the thickness, distance and angle thresholds below (and [adjust] point_sigma) to"
        " what each sensor's noise, measured from its data, needs: each is then the larger of"
        " its value here and a multiple of the noise (mmsqa.planes.noise); false: the values"
        " here as they are",
        default=True,
    )
    noise: float = documented(
        "the sensors' noise about a planar surface, if known: what the thresholds follow from"
        " [m]; 0: measured per sensor from cells sampled across every file",
        default=0.0,
    )
    cell_size: float = documented("cells in which local planarity is tested [m]", default=0.8)
    min_cell_points: int = documented("fewest points in a cell that is tested", default=6)
    cell_thickness: float = documented(
        "a planar cell's points lie within this RMS of its plane [m]", default=0.012
    )
    max_angle: float = documented(
        "a cell joins a region if its normal is within this angle [deg]", default=2.0
    )
    region_distance: float = documented(
        "... and its centroid within this distance of the region's plane [m]", default=0.02
    )
    min_cells: int = documented("fewest cells in a patch", default=4)
    min_points: int = documented("fewest points in a patch", default=40)
    max_thickness: float = documented(
        "largest RMS of a patch's points from its plane [m]", default=0.015
    )
    samples_per_patch: int = documented(
        "points per patch kept for the adjustment, spread over time", default=48
    )
    match_angle: float = documented(
        "patches of one surface in two passes differ in normal by less than this [deg]", default=2.0
    )
    match_distance: float = documented(
        "... and in offset by less than this (the trajectory error before adjustment) [m]",
        default=0.4,
    )
    match_consistency: float = documented(
        "the patches of one tie plane lie within this angle of their common normal; the ones that"
        " lean further are dropped from it [deg]",
        default=0.5,
    )
    match_overlap: float = documented(
        "... and overlap in their plane by at least this many m^2", default=1.0
    )
    match_overlap_fraction: float = documented(
        "... and by at least this share of the smaller patch: parallel surfaces side by side (a"
        " wall and its recess) overlap little [-]",
        default=0.3,
    )
    min_area: float = documented("smallest tie plane, per patch [m^2]", default=2.0)
    max_tie_planes: int = documented("cap on the number of tie planes selected", default=5000)
    per_segment_class: int = documented(
        "tie planes wanted per segment and orientation class before the rest is filled by quality",
        default=4,
    )
    control_radius: float = documented(
        "lidar points within this distance of a control point form its plane [m]", default=1.0
    )
    target_radius: float = documented(
        "lidar points within this distance of a target are searched for it [m]", default=0.6
    )
    target_shape: Literal["disc", "square"] = documented(
        "shape of the targets where the control file names none: disc or square", default="disc"
    )
    target_size: float = documented(
        "size of the targets where the control file names none: a disc's diameter, a square's"
        " side [m]",
        default=0.6,
    )
    control_min_points: int = documented(
        "fewest lidar points around a control point for it to count as seen", default=15
    )
    control_inlier: float = documented(
        "the lidar plane around a control point is the one with most points this close to it,"
        " and a look whose plane is thicker is not seen [m]",
        default=0.015,
    )
