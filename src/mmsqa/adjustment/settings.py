"""The adjustment's settings: the project file's [adjust] and [coarse] sections."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from ..project.fields import documented

__all__ = ["AdjustConfig", "CoarseConfig"]


@dataclass(frozen=True)
class AdjustConfig:
    """The self-calibration block adjustment (sections 2-3 of the paper). Every group of unknowns
    can be estimated or held fixed, and has an a-priori sigma that keeps it near zero where the
    data say little."""

    boresight: bool = documented(
        "estimate the boresight angle corrections per sensor", default=True
    )
    boresight_sigma: float = documented(
        "a-priori sigma of a boresight correction [deg]", default=0.5
    )
    lever_arm: bool = documented("estimate the lever-arm corrections per sensor", default=True)
    lever_arm_sigma: float = documented(
        "a-priori sigma of a lever-arm correction [m]", default=0.10
    )
    lever_arm_vertical: Literal["relative", "each"] = documented(
        "relative: the vertical lever-arm corrections of the sensors are estimated relative to each"
        " other (their mean held at zero), since a level vehicle cannot tell a vertical lever arm"
        " common to all sensors from the trajectory height; each: every one estimated, the split"
        " resting on the priors",
        default="relative",
    )
    range_offset: bool = documented("estimate a range offset per sensor", default=False)
    range_offset_sigma: float = documented("a-priori sigma of the range offset [m]", default=0.05)
    scan_scale: bool = documented("estimate a scan-angle scale per sensor", default=False)
    scan_scale_sigma: float = documented(
        "a-priori sigma of the scan-angle scale [-]", default=0.001
    )
    latency: bool = documented(
        "estimate a time latency per sensor: the time its points are stamped with, against the"
        " INS's; separates from an along-track position error only where the vehicle turns and"
        " changes speed, and from the trajectory corrections only over passes in both directions",
        default=False,
    )
    latency_sigma: float = documented("a-priori sigma of the latency [s]", default=0.01)
    latency_check: float = documented(
        "with latency off, a latency the tie planes would take (one step from the solution with"
        " it freed) is a warning when it is 4 standard deviations from zero and moves the points"
        " by more than this at the vehicle's median speed; 0: not checked [m]",
        default=0.005,
    )
    position: bool = documented(
        "estimate trajectory position corrections (quadratic per segment, continuous in value and"
        " slope)",
        default=True,
    )
    position_sigma_min: float = documented(
        "smallest a-priori sigma of a position correction, whatever the accuracy file says [m]",
        default=0.005,
    )
    position_sigma: float = documented(
        "a-priori sigma of a position correction where there is no accuracy file [m]", default=0.05
    )
    prior_correlation: float = documented(
        "the trajectory errors that the accuracy file describes are correlated over about this"
        " long [s]",
        default=10.0,
    )
    prior_bias: float = documented(
        "a-priori sigma of a position bias common to the whole mission, on top of the accuracy"
        " file's RMS (a base station or datum error) [m]",
        default=0.03,
    )
    attitude: bool | Literal["auto"] = documented(
        "estimate trajectory attitude corrections (same model as the position). auto: where the"
        " accuracy file's attitude RMS rises above attitude_auto_ratio times what the INS holds"
        " in good GNSS (its median over the laser-on time), with that RMS as prior, and held"
        " elsewhere (a survey-grade INS holds its attitude far better than the data could"
        " correct it, and the corrections trade with the boresight); true: everywhere; false:"
        " nowhere",
        default="auto",
    )
    attitude_auto_ratio: float = documented(
        "auto: attitude corrections are estimated where the attitude RMS exceeds this many times"
        " its median over the laser-on time [-]",
        default=2.0,
    )
    attitude_sigma_min: float = documented(
        "smallest a-priori sigma of an attitude correction [deg]", default=0.002
    )
    attitude_sigma: float = documented(
        "a-priori sigma of an attitude correction where the accuracy file has none [deg]",
        default=0.02,
    )
    attitude_bias: float = documented(
        "a-priori sigma of an attitude bias common to the whole mission [deg]", default=0.005
    )
    point_sigma: float = documented(
        "a-priori sigma of a lidar point's distance from its plane (range noise and surface"
        " roughness) [m]",
        default=0.005,
    )
    variance_components: bool = documented(
        "estimate from the residuals how noisy the tie points are and how much error the points"
        " of one patch share, and weight with them (mmsqa.adjustment.variance): the standard"
        " deviations then describe what the data determine; false: point_sigma alone, every"
        " point independent. Off by default until it is validated on every preset (issue 17:"
        " benchmarks/monte_carlo.py)",
        default=False,
    )
    robust_precision: bool = documented(
        "widen a calibration parameter's standard deviation to what the tie points' residuals"
        " say, where they say more than the stochastic model: errors the model does not assume"
        " (a trajectory error of another process, errors shared within seconds) counted from the"
        " data, time block by time block (a cluster-robust sandwich: mmsqa.adjustment.sandwich);"
        " never narrowed",
        default=True,
    )
    robust_block: float = documented(
        "length of the time blocks whose observations robust_precision takes as sharing their"
        " errors [s]",
        default=10.0,
    )
    patch_sigma: float = documented(
        "a-priori sigma of the error the points of one patch share (the trajectory at that"
        " instant, the scanner's local bias): where the variance components start, or what is"
        " used when they are not estimated; 0: none [m]",
        default=0.0,
    )
    variance_iterations: int = documented(
        "most re-solutions with re-estimated variance components", default=3
    )
    target_sigma: float = documented(
        "sigma of a target centre located in the lidar data beyond the precision of its disc fit"
        " (which every look reports), per axis [m]",
        default=0.003,
    )
    max_iterations: int = documented("most Gauss-Newton iterations per solve", default=15)
    tolerance: float = documented(
        "converged when no parameter changes by more than this fraction of its a-priori sigma",
        default=1e-4,
    )
    outlier_threshold: float = documented(
        "observations whose standardized residual exceeds this are removed [sigma]", default=4.0
    )
    max_rounds: int = documented("most rounds of outlier removal and re-solving", default=8)
    thick_plane_ratio: float = documented(
        "a tie plane whose residual RMS exceeds this many times the median one (two surfaces"
        " taken for one) is removed ... [-]",
        default=3.0,
    )
    thick_plane_floor: float = documented(
        "... when it also exceeds this many point sigmas [-]", default=4.0
    )
    patch_floor: float = documented(
        "a patch whose mean lies this many point sigmas off its tie plane (and beyond the"
        " outlier threshold) is a wrong match and removed [-]",
        default=5.0,
    )
    look_tolerance: float = documented(
        "the looks at one control point that disagree with its other looks by more than this"
        " after the adjustment found another surface or another bright patch and are set aside;"
        " raised to 10 point sigmas for a noisy sensor [m]",
        default=0.05,
    )
    widen_priors: int = documented(
        "a calibration correction held back by its prior (at more than [qa] prior_pull"
        " a-priori sigmas): its prior is widened to what the data ask and the adjustment run"
        " again, at most this many times; 0: never (the verdict reports the pull)",
        default=2,
    )


@dataclass(frozen=True)
class CoarseConfig:
    """Coarse to fine: when the passes disagree by more than the fine matching tolerates (a
    fresh installation's mounting known to a degree, passes a metre apart), a coarse round on the
    large surfaces first estimates the calibration and a trajectory bias; the planes are then
    extracted again on the corrected geometry, and the fine adjustment follows."""

    mode: Literal["auto", "always", "never"] = documented(
        "auto: a coarse round when the large surfaces of the passes disagree beyond the fine"
        " matching's tolerances; always; never",
        default="auto",
    )
    cell_size: float = documented("cell size of the coarse round's planes [m]", default=1.6)
    match_distance: float = documented(
        "how far apart the passes may be before the coarse round [m]", default=2.0
    )
    match_angle: float = documented(
        "how far the passes' surfaces may lean apart before the coarse round [deg]", default=8.0
    )
    min_area: float = documented("smallest coarse tie plane, per patch [m^2]", default=4.0)
    agreement: float = documented(
        "the passes agree when 90 % of the coarse tie planes' patches lie within this share of"
        " the fine match_distance and match_angle of their common plane [-]",
        default=0.5,
    )
    boresight_sigma: float = documented(
        "a-priori sigma of a boresight correction in the coarse round [deg]", default=5.0
    )
    lever_arm_sigma: float = documented(
        "a-priori sigma of a lever-arm correction in the coarse round [m]", default=0.3
    )
    max_rounds: int = documented("most coarse rounds before the fine one", default=3)
