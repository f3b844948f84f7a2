"""The segmentation's settings: the project file's [segment] section."""

from __future__ import annotations

from dataclasses import dataclass

from ..project.fields import documented

__all__ = ["SegmentConfig"]


@dataclass(frozen=True)
class SegmentConfig:
    """Trajectory segmentation by position accuracy (section 3.2 of the paper)."""

    laser_gap: float = documented(
        "a gap in the point times longer than this ends a laser-on interval [s]", default=2.0
    )
    rms_jump: float = documented(
        "split where the total position RMS changes by more than this from the segment's start [m]",
        default=0.005,
    )
    rms_jump_relative: float = documented(
        "... and by more than this fraction of the segment's starting RMS [-]", default=0.25
    )
    min_duration: float = documented(
        "pieces between RMS jumps shorter than this are merged into a neighbour [s]", default=3.0
    )
    shortest: float = documented(
        "no segment, found or in an edited segments file, may be shorter than this [s]",
        default=0.75,
    )
    max_duration: float = documented(
        "longest segment; longer ones are split evenly. About twice adjust.prior_correlation: a"
        " longer quadratic piece cannot follow the slow wander of a post-processed trajectory,"
        " and the lever arms common to all sensors take what it leaves (docs/precision.md) [s]",
        default=20.0,
    )
    poor_rms: float = documented(
        "a segment whose mean total position RMS exceeds this is poor GNSS ... [m]", default=0.05
    )
    poor_ratio: float = documented(
        "... as is one whose mean RMS exceeds this many times the mission's good level (the"
        " median total position RMS over the laser-on time): a few seconds of multipath that"
        " double the RMS move the trajectory in a way a long quadratic piece cannot follow, and"
        " the calibration would take the rest [-]",
        default=1.5,
    )
    poor_max_duration: float = documented(
        "... and is split evenly into segments no longer than this; segments next to a jump are"
        " cut this far from it. The quadratic pieces can then follow an error that changes"
        " quickly (these short segments may be shorter than min_duration) [s]",
        default=1.5,
    )
    control_radius: float = documented(
        "control counts as available while the vehicle is within this distance of it [m]",
        default=30.0,
    )
    min_ties: int = documented(
        "segments with no control and fewer tie planes are flagged", default=10
    )
