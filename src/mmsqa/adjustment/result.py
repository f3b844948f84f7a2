"""What the block adjustment returns: one frozen result with named accessors.

A result is what a caller may rely on: the parameters and their covariance, the corrections,
every tie and control plane's residuals before and after, every look at a control point,
every removal with its kind and reason, and the warnings. The solver's working state (the
problem, the normal equations) stays inside :mod:`mmsqa.adjustment.estimate`.

Units: residuals and separations [m]; boresight and attitude [rad] in the parameter vector and
:class:`~mmsqa.adjustment.corrections.Corrections`, [deg] in :class:`SensorEstimate` and the
summaries (as the reports give them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..core.georeference import (
    BORESIGHT,
    LATENCY,
    LEVER_ARM,
    RANGE_OFFSET,
    SCAN_SCALE,
    SensorCalibration,
)
from .check import Separation, separation_stats
from .corrections import Corrections
from .data import AdjustmentData
from .model import Layout
from .settings import AdjustConfig
from .solve import Iteration, PlaneResidual
from .sparse import Covariance
from .variance import Components

__all__ = [
    "widened_note",
    "RemovalKind",
    "Removal",
    "PlaneOutcome",
    "TargetOutcome",
    "SensorEstimate",
    "AdjustSummary",
    "AdjustmentResult",
    "rms",
]

RemovalKind = Literal["tie plane", "tie points", "control look", "control"]


def _triple(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def rms(v: object) -> float:
    """Root mean square; NaN for no values."""
    a = np.asarray(v, dtype=np.float64)
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


@dataclass(frozen=True)
class Removal:
    """An observation the robust adjustment removed, and why."""

    kind: RemovalKind  #: a whole tie plane, stray points of tie planes, one look, a control point
    what: str  #: "tie plane 12", "3 points of 2 tie planes", "control P004, the look of ..."
    reason: str
    round: int  #: 1-based round of outlier testing


@dataclass(frozen=True)
class PlaneOutcome:
    """One plane of the adjustment (a tie plane, or the lidar plane around a control point) at
    no corrections (``before``) and at the solution (``after``). ``None`` where the plane could
    not be formed (removed, or fewer than four points left)."""

    label: str  #: "tie plane 12" or "control P004"
    control: int  #: index of the control point, -1 for a tie plane
    removed: bool
    files: NDArray[np.int64]  #: (m,) file of each point still in the adjustment
    before: PlaneResidual | None
    after: PlaneResidual | None

    @property
    def kind(self) -> Literal["tie", "control"]:
        return "tie" if self.control < 0 else "control"

    def file_means(self, when: Literal["before", "after"]) -> dict[int, float]:
        """Mean residual [m] of each file's points: a patch's offset from the common plane."""
        state = self.before if when == "before" else self.after
        if state is None:
            return {}
        return {
            int(f): float(state.residual[self.files == f].mean()) for f in np.unique(self.files)
        }


@dataclass(frozen=True)
class TargetOutcome:
    """One look at a target: its lidar centre minus the surveyed position [m], before and after
    (``None`` once removed)."""

    control: int
    file: int
    removed: bool
    before: NDArray[np.float64] | None  #: (3,) east, north, up
    after: NDArray[np.float64] | None


#: what the report says of a datum choice instead of a standard deviation
HELD_DATUM = (
    "held at the installation value: a level vehicle cannot tell a vertical lever arm common to"
    " all sensors from the trajectory height, so only the differences between the sensors are"
    " determined"
)


def widened_note(block: float) -> str:
    """What the report says of a calibration standard deviation that the robust precision
    widened (``block``: the time blocks' length [s])."""
    return (
        f"widened to what the residuals show: taken in blocks of {block:g} s, they vary more, or"
        " more alike within a block, than the adjustment's stochastic model says (an error it"
        " does not assume, as a trajectory error of another kind than its prior), so the larger"
        " figure is given"
    )


def absorbed_note(accuracy: str) -> str:
    """What the report says of a boresight's standard deviation that includes the INS's stated
    attitude accuracy (``accuracy``: that accuracy in words, e.g. "0.0150 deg")."""
    return (
        f"includes the INS's stated attitude accuracy ({accuracy}): where the trajectory"
        " attitude is held, an attitude error common to the mission cannot be told apart from a"
        " boresight common to the sensors, so the boresight is known only as well as the INS"
        " holds its attitude (the points are right either way)"
    )


@dataclass(frozen=True)
class SensorEstimate:
    """One sensor's estimated corrections and their standard deviations (0 where held fixed;
    NaN where the common part is a datum held at the installation value: :data:`HELD_DATUM`)."""

    name: str
    boresight_deg: tuple[float, float, float]  #: about the body x, y, z axes
    boresight_std_deg: tuple[float, float, float]
    lever_arm_m: tuple[float, float, float]  #: body frame
    lever_arm_std_m: tuple[float, float, float]
    range_offset_m: float
    range_offset_std_m: float
    scan_scale: float
    scan_scale_std: float
    latency_s: float = 0.0  #: the points stamped t were measured at t + latency [s]
    latency_std_s: float = 0.0

    @property
    def held(self) -> tuple[str, ...]:
        """The corrections whose common part is a datum, not estimated (``"lever arm z"``)."""
        std = self.lever_arm_std_m
        return tuple(f"lever arm {ax}" for ax, e in zip("xyz", std, strict=True) if e != e)


@dataclass(frozen=True)
class AdjustSummary:
    """The figures a surveyor reads first."""

    converged: bool
    iterations: int
    rounds: int
    sigma0: float
    redundancy: int
    point_sigma_a_posteriori_m: float
    parameters: int
    tie_planes: int
    tie_planes_removed: int
    #: RMS residual [m] per observation group, "before" and "after"
    residuals: dict[str, dict[str, float]]
    warnings: tuple[str, ...]
    #: the estimated variance components [m]: a tie point's own error, and the error the points
    #: of one patch share (:mod:`mmsqa.adjustment.variance`); NaN when not estimated
    point_sigma_estimated_m: float = float("nan")
    patch_sigma_estimated_m: float = float("nan")
    #: where the trajectory attitude was corrected and why (:mod:`mmsqa.adjustment.attitude`)
    attitude: str = ""
    #: the stretches it was estimated over: start, end [s], largest roll/pitch and heading RMS
    #: [deg] (NaN with ``attitude = true``)
    attitude_stretches: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class AdjustmentResult:
    """The block adjustment's estimate, precision, residuals and diagnostics."""

    layout: Layout  #: names, groups and a-priori sigmas of the parameters
    theta: NDArray[np.float64]  #: (G,) the estimated parameters
    #: covariance of ``theta``, a-posteriori but never below a-priori: every entry that links
    #: two parameters through an observation or the prior, and whole columns for the calibration
    covariance: Covariance
    sigma0: float  #: a-posteriori standard deviation of unit weight
    redundancy: int
    converged: bool
    iterations: tuple[Iteration, ...]
    removed: tuple[Removal, ...]
    warnings: tuple[str, ...]
    point_sigma: float  #: the a-priori point sigma [m]
    workers: int  #: processes that formed the normal equations
    planes: tuple[PlaneOutcome, ...]  #: every tie plane, then every control plane
    targets: tuple[TargetOutcome, ...]  #: every look at a control target
    separations: tuple[Separation, ...]  #: every look at every control and check point
    corrections: Corrections
    data: AdjustmentData  #: the input: sampled tie-plane and control points
    calibration: dict[str, SensorCalibration]  #: the nominal calibration of the sensors
    config: AdjustConfig  #: the settings it was made with
    #: the variance components it weighted with, as estimated; None: not estimated
    variance: Components | None = None
    #: per calibration parameter (``layout.calibration_index``), the factor >= 1 its variance
    #: was widened by to what the residuals say (:mod:`mmsqa.adjustment.sandwich`); None: not
    #: asked for (``[adjust] robust_precision``)
    precision_factors: NDArray[np.float64] | None = None

    def widened(self) -> dict[str, float]:
        """Each calibration parameter's standard deviation over the model's (>= 1; empty where
        the robust precision was not asked for)."""
        if self.precision_factors is None:
            return {}
        lay = self.layout
        return {  # a datum's (the common vertical lever arm's) is no standard deviation
            lay.names[i]: float(np.sqrt(f))
            for i, f in zip(lay.calibration_index, self.precision_factors, strict=True)
            if i not in lay.datum
        }

    @property
    def std(self) -> NDArray[np.float64]:
        """Every parameter's standard deviation; a boresight's includes the INS's attitude
        where it is held (:meth:`mmsqa.adjustment.model.Layout.absorbed_variance`)."""
        return np.sqrt(self.covariance.diagonal + self.layout.absorbed_variance())

    @property
    def data_std(self) -> NDArray[np.float64]:
        """Every parameter's standard deviation as the data determine it (the covariance's): a
        boresight's relative to the INS's attitude where that is held."""
        return self.covariance.std

    def sensor_data_std(self) -> NDArray[np.float64]:
        """(S, 9) :attr:`data_std` of every sensor's parameters (0 where held fixed)."""
        return np.append(self.data_std, 0.0)[self.layout.sensor_index]

    @property
    def tie_planes(self) -> tuple[PlaneOutcome, ...]:
        return tuple(p for p in self.planes if p.control < 0)

    @property
    def control_planes(self) -> tuple[PlaneOutcome, ...]:
        return tuple(p for p in self.planes if p.control >= 0)

    def removals(self, kind: RemovalKind | None = None) -> tuple[Removal, ...]:
        return tuple(r for r in self.removed if kind is None or r.kind == kind)

    def residuals(self) -> dict[str, dict[str, float]]:
        """RMS residual [m] per observation group, before (no corrections) and after."""
        out: dict[str, dict[str, float]] = {}
        for when in ("before", "after"):
            tie = [s.residual for p in self.tie_planes if (s := getattr(p, when)) is not None]
            ctrl = [
                s.survey_residual
                for p in self.control_planes
                if (s := getattr(p, when)) is not None
            ]
            tgt = [np.linalg.norm(r) for t in self.targets if (r := getattr(t, when)) is not None]
            out.setdefault("tie plane points", {})[when] = (
                rms(np.concatenate(tie)) if tie else float("nan")
            )
            out.setdefault("control on planes", {})[when] = rms(np.array(ctrl))
            out.setdefault("control targets (3-D)", {})[when] = rms(np.array(tgt))
        return out

    def sensor_estimates(self) -> dict[str, SensorEstimate]:
        c = self.corrections
        out = {}
        for s, name in enumerate(c.sensors):
            v, e = c.sensor[s], c.sensor_std[s]
            out[name] = SensorEstimate(
                name,
                _triple(np.degrees(v[BORESIGHT])),
                _triple(np.degrees(e[BORESIGHT])),
                _triple(v[LEVER_ARM]),
                _triple(e[LEVER_ARM]),
                float(v[RANGE_OFFSET]),
                float(e[RANGE_OFFSET]),
                float(v[SCAN_SCALE]),
                float(e[SCAN_SCALE]),
                float(v[LATENCY]),
                float(e[LATENCY]),
            )
        return out

    def datum_differences(self) -> list[dict[str, Any]]:
        """What the data determine of parameters whose common part is a datum (the sensors'
        vertical lever arms, :attr:`mmsqa.adjustment.model.Layout.datum`): every sensor's
        against the first's, the difference [m] and its standard deviation [m]."""
        lay = self.layout
        at = np.array(lay.datum, np.int64)
        if at.size < 2:
            return []
        cov = self.covariance.block(at)
        out = []
        for k in range(1, at.size):
            var = cov[k, k] + cov[0, 0] - 2.0 * cov[0, k]
            out.append(
                {
                    "parameter": f"lever arm z {lay.sensors[k]} - {lay.sensors[0]}",
                    "value_m": float(self.theta[at[k]] - self.theta[at[0]]),
                    "std_m": float(np.sqrt(max(var, 0.0))),
                }
            )
        return out

    def prior_pulls(self, limit: float) -> list[tuple[str, str, float]]:
        """The calibration corrections further than ``limit`` a-priori sigmas from zero: (name,
        kind of parameter ("boresight", "lever arm", ...), corrections in a-priori sigmas)."""
        lay = self.layout
        out = []
        for i in lay.calibration_index:
            ratio = abs(float(self.theta[i])) / float(lay.own_sigma[i])
            if ratio > limit:
                out.append((lay.names[i], lay.groups[i].rsplit(" ", 1)[0], ratio))
        return out

    def separation_stats(self, role: Literal["control", "check"]) -> dict[str, float]:
        """Separation statistics of the looks at the control or check points (see
        :func:`mmsqa.adjustment.check.separation_stats`)."""
        return separation_stats(self.separations, role)

    def summary(self) -> AdjustSummary:
        return AdjustSummary(
            converged=self.converged,
            iterations=len(self.iterations),
            rounds=max([r.round for r in self.removed], default=0) + 1,
            sigma0=self.sigma0,
            redundancy=self.redundancy,
            point_sigma_a_posteriori_m=self.sigma0
            * (self.variance.point if self.variance else self.point_sigma),
            parameters=self.layout.size,
            tie_planes=len(self.tie_planes),
            tie_planes_removed=sum(p.removed for p in self.tie_planes),
            residuals=self.residuals(),
            warnings=self.warnings,
            point_sigma_estimated_m=self.variance.point if self.variance else float("nan"),
            patch_sigma_estimated_m=self.variance.patch if self.variance else float("nan"),
            attitude=self.layout.attitude_plan.reason,
            attitude_stretches=tuple(
                (
                    st.start,
                    st.end,
                    float(np.degrees(st.level_rms)),
                    float(np.degrees(st.heading_rms)),
                )
                for st in self.layout.attitude_plan.stretches
            ),
        )
