"""The adjustment's unknowns and equation (2) written for sampled points.

Parameter vector (only the groups the config estimates, in this order):

* per sensor: boresight corrections (3) [rad] about the body x, y, z axes; lever-arm corrections
  (3) [m] in the body frame; range offset [m]; scan-angle scale [-]; latency [s];
* trajectory position corrections: one (east, north, up) triple [m] per spline coefficient
  (:mod:`mmsqa.adjustment.spline`);
* trajectory attitude corrections: one triple of small rotations about east, north, up [rad] per
  spline coefficient that :func:`mmsqa.adjustment.attitude.plan_attitude` estimates (all with
  ``attitude = true``, those of the degraded stretches with ``auto``);
* after each trajectory group's coefficients, its bias common to the whole mission (east, north,
  up), which only the prior holds (:func:`trajectory_prior`), unless ``prior_bias`` or
  ``attitude_bias`` is zero.

The tie-plane parameters are not in the vector: the solver eliminates them plane by plane.

Every sampled point depends on at most ``K = 9 + 9 + 9`` parameters (its sensor's nine, three
spline coefficients of position and three of attitude). :func:`point_rows` gives, per point, the
point at the current parameters, the indices of those parameters and the derivatives (N, 3, K); a
parameter that is held fixed has the index ``layout.size`` (a dummy column the solver drops).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ..core.georeference import (
    BORESIGHT,
    LATENCY,
    LEVER_ARM,
    RANGE_OFFSET,
    SCAN_SCALE,
    SENSOR_VECTOR_SIZE,
    SensorCalibration,
    SensorCorrection,
    georeference_partials,
)
from ..core.local_trajectory import LocalTrajectory, Pose
from ..core.trajectory import TrajectoryAccuracy
from .attitude import AttitudePlan, plan_attitude
from .prior import trajectory_prior
from .settings import AdjustConfig
from .spline import DEGREE, TrajectorySpline

__all__ = ["Layout", "point_rows", "SENSOR_PARAMS"]

#: the parameters of one sensor, in the order of :data:`mmsqa.core.georeference.BORESIGHT` ...:
#: name, group, unit
SENSOR_PARAMS = (
    ("boresight x", "boresight", "rad"),
    ("boresight y", "boresight", "rad"),
    ("boresight z", "boresight", "rad"),
    ("lever arm x", "lever_arm", "m"),
    ("lever arm y", "lever_arm", "m"),
    ("lever arm z", "lever_arm", "m"),
    ("range offset", "range_offset", "m"),
    ("scan scale", "scan_scale", "-"),
    ("latency", "latency", "s"),
)
AXES = ("east", "north", "up")
DATUM_SIGMA = (
    1e-5  #: [m] how tightly the mean vertical lever-arm correction is held (relative mode)
)
N_SENSOR = len(SENSOR_PARAMS)
assert N_SENSOR == SENSOR_VECTOR_SIZE
# point_rows puts a sensor's derivatives in place in this order, all at once
assert (BORESIGHT, LEVER_ARM, RANGE_OFFSET, SCAN_SCALE, LATENCY) == (
    slice(0, 3),
    slice(3, 6),
    6,
    7,
    8,
)
K = N_SENSOR + 2 * 3 * (DEGREE + 1)


@dataclass(frozen=True)
class Layout:
    """Where every unknown sits in the parameter vector, and its a-priori sigma."""

    sensors: tuple[str, ...]
    spline: TrajectorySpline
    sensor_index: NDArray[
        np.int64
    ]  #: (S, SENSOR_VECTOR_SIZE) index of each sensor parameter, ``size`` if fixed
    position: int  #: index of the first position coefficient, -1 if not estimated
    attitude: int  #: index of the first attitude coefficient, -1 if not estimated
    names: tuple[str, ...]
    groups: tuple[str, ...]  #: e.g. "boresight S1", "position 2" (interval), "attitude 2"
    #: (G, G) a-priori information, sparse: diagonal for the sensor parameters, tridiagonal per
    #: axis for the trajectory coefficients, linked to their group's bias
    #: (:func:`trajectory_prior`)
    prior: sp.csr_matrix
    #: the a-priori sigma the config gives each sensor parameter (NaN for the trajectory)
    own_sigma: NDArray[np.float64]
    #: which attitude coefficients are estimated, and why
    attitude_plan: AttitudePlan
    #: (spline coefficients,) index of each attitude coefficient's east parameter, -1 if held
    attitude_index: NDArray[np.int64]
    #: parameters whose common part is a datum held at the installation value, not estimated:
    #: the sensors' vertical lever arms with ``lever_arm_vertical = "relative"`` (their mean
    #: held at zero); only their differences are determined (:meth:`differences`)
    datum: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        return len(self.names)

    def absorbed_variance(self) -> NDArray[np.float64]:
        """(G,) what a boresight's variance gains from the INS's attitude where it is held
        (:attr:`mmsqa.adjustment.attitude.AttitudePlan.absorbed`) [rad^2], 0 elsewhere: the
        covariance holds what the data determine; a boresight's standard deviation as a
        calibration adds this."""
        out = np.zeros(self.size)
        bore = self.sensor_index[:, 0:3]
        add = np.broadcast_to(np.square(self.attitude_plan.absorbed), bore.shape)
        on = bore < self.size
        out[bore[on]] = add[on]
        return out

    @property
    def sigma(self) -> NDArray[np.float64]:
        """A-priori sigma of every parameter alone (radians, metres): 1 / sqrt(diag(prior))."""
        return 1.0 / np.sqrt(self.prior.diagonal())

    @classmethod
    def build(
        cls,
        sensors: tuple[str, ...],
        spline: TrajectorySpline,
        cfg: AdjustConfig,
        accuracy: TrajectoryAccuracy | None,
    ) -> Layout:
        names: list[str] = []
        groups: list[str] = []
        sigma: list[float] = []
        on = {
            "boresight": cfg.boresight,
            "lever_arm": cfg.lever_arm,
            "range_offset": cfg.range_offset,
            "scan_scale": cfg.scan_scale,
            "latency": cfg.latency,
        }
        given = {
            "boresight": np.radians(cfg.boresight_sigma),
            "lever_arm": cfg.lever_arm_sigma,
            "range_offset": cfg.range_offset_sigma,
            "scan_scale": cfg.scan_scale_sigma,
            "latency": cfg.latency_sigma,
        }
        index = np.full((len(sensors), N_SENSOR), -1, np.int64)
        blocks: list[tuple[int, sp.csr_matrix]] = []
        for s, name in enumerate(sensors):
            for k, (pname, group, _) in enumerate(SENSOR_PARAMS):
                if on[group]:
                    index[s, k] = len(names)
                    names.append(f"{pname} {name}")
                    groups.append(f"{group.replace('_', ' ')} {name}")
                    sigma.append(given[group])
        start = {}
        plan = plan_attitude(spline, accuracy, cfg)
        estimated = {"position": np.full(spline.size, cfg.position), "attitude": plan.estimated}
        attitude_index = np.full(spline.size, -1, np.int64)
        for which in ("position", "attitude"):  # the trajectory groups, same model for both
            start[which] = -1
            keep = np.flatnonzero(estimated[which])
            if keep.size == 0:
                continue
            start[which] = len(names)
            block = trajectory_prior(
                spline, accuracy, which, cfg, keep, which == "position" or plan.bias
            )
            blocks.append((len(names), block))
            if which == "attitude":
                attitude_index[keep] = len(names) + 3 * np.arange(keep.size)
            for j in keep:
                iv = spline.interval_of_coefficient(int(j)) + 1
                for ax in AXES:
                    names.append(f"{which} {ax} c{j}")
                    groups.append(f"{which} {iv}")
                    sigma.append(np.nan)
            for ax in AXES[: block.shape[0] - 3 * keep.size]:
                names.append(f"{which} bias {ax}")
                groups.append(f"{which} bias")
                sigma.append(np.nan)
        position, attitude = start["position"], start["attitude"]
        index[index < 0] = len(names)
        own = np.array(sigma)
        size = len(names)
        prior = sp.diags(1.0 / np.nan_to_num(own, nan=np.inf) ** 2, format="csr")
        for first, block in blocks:
            prior = prior + _placed(block, first, size)
        datum: tuple[int, ...] = ()
        if cfg.lever_arm and cfg.lever_arm_vertical == "relative":
            # a level vehicle cannot tell a vertical lever arm common to all sensors from the
            # trajectory height: their mean correction is held at zero (a datum, not a
            # measurement), and the trajectory height takes the common part
            z = index[:, 5]
            ones = np.full(z.size**2, 1.0 / (len(z) ** 2 * DATUM_SIGMA**2))
            zz = sp.csr_matrix(
                (ones, (np.repeat(z, z.size), np.tile(z, z.size))), shape=(size, size)
            )
            prior = prior + zz
            datum = tuple(int(i) for i in z)
        return cls(
            tuple(sensors),
            spline,
            index,
            position,
            attitude,
            tuple(names),
            tuple(groups),
            prior,
            own,
            plan,
            attitude_index,
            datum,
        )

    @property
    def calibration_index(self) -> NDArray[np.int64]:
        """Indices of the estimated sensor parameters."""
        return np.unique(self.sensor_index[self.sensor_index < self.size])

    # --- the parameter vector as corrections ------------------------------------------------

    def sensor_correction(self, theta: NDArray[np.float64], s: int) -> SensorCorrection:
        v = np.append(theta, 0.0)[self.sensor_index[s]]
        return SensorCorrection.from_vector(v)

    def position_coefficients(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """(coefficients, 3) east, north, up [m]."""
        if self.position < 0:
            return np.zeros((self.spline.size, 3))
        return theta[self.position : self.position + 3 * self.spline.size].reshape(-1, 3)

    def attitude_coefficients(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """(coefficients, 3) rotations about east, north, up [rad]; zero where held."""
        out = np.zeros((self.spline.size, 3))
        on = self.attitude_index >= 0
        if on.any():
            out[on] = theta[self.attitude_index[on, None] + np.arange(3)]
        return out


def _placed(block: sp.spmatrix, first: int, size: int) -> sp.csr_matrix:
    """``block`` as a (size, size) matrix with its first row and column at ``first``."""
    coo = block.tocoo()
    return sp.csr_matrix((coo.data, (coo.row + first, coo.col + first)), shape=(size, size))


@dataclass(frozen=True)
class PointSet:
    """Sampled points with what does not change between iterations: poses, basis, sensors."""

    r: NDArray[np.float64]  #: (N, 3) scanner vectors
    t: NDArray[np.float64]  #: (N,)
    sensor: NDArray[np.int64]  #: (N,) index into layout.sensors
    pose: Pose
    cols: NDArray[np.int64]  #: (N, 3) spline coefficients
    weights: NDArray[np.float64]  #: (N, 3) their basis values
    velocity: NDArray[np.float64]  #: (N, 3) the trajectory's velocity [m/s], local frame
    rate: NDArray[np.float64]  #: (N, 3) its angular rate [rad/s], local frame

    @classmethod
    def build(
        cls,
        r: ArrayLike,
        t: ArrayLike,
        sensor: ArrayLike,
        trajectory: LocalTrajectory,
        spline: TrajectorySpline,
    ) -> PointSet:
        cols, w = spline.basis(t)
        v, rate = trajectory.motion_at(t)
        return cls(
            np.asarray(r, float),
            np.asarray(t, float),
            np.asarray(sensor, np.int64),
            trajectory.pose_at(t),
            cols,
            w,
            v,
            rate,
        )

    def subset(self, idx: NDArray[np.int64] | slice) -> PointSet:
        """The points ``idx``: copies for an index array, views for a slice."""
        return PointSet(
            self.r[idx],
            self.t[idx],
            self.sensor[idx],
            Pose(self.pose.position[idx], self.pose.rotation[idx]),
            self.cols[idx],
            self.weights[idx],
            self.velocity[idx],
            self.rate[idx],
        )

    def point_velocity(
        self, sel: NDArray[np.int64], calibration: SensorCalibration
    ) -> NDArray[np.float64]:
        """``v + w x (x - p)`` of the points ``sel`` [m/s] (:mod:`mmsqa.core.georeference`), with
        ``x - p`` from the nominal calibration: the corrections change it by millimetres in
        metres, far below what a latency of milliseconds needs."""
        arm = np.einsum(
            "nij,nj->ni",
            self.pose.rotation[sel],
            calibration.lever_arm + self.r[sel] @ calibration.matrix.T,
        )
        return self.velocity[sel] + np.cross(self.rate[sel], arm)


def time_blocks(t: NDArray[np.float64], length: float) -> NDArray[np.int64]:
    """The block of ``length`` seconds that each time ``t`` [s] falls in (the clusters of the
    robust precision's scores, :mod:`mmsqa.adjustment.sandwich`)."""
    return np.floor(np.asarray(t) / length).astype(np.int64)


def point_rows(
    layout: Layout,
    theta: NDArray[np.float64],
    pts: PointSet,
    calibration: dict[str, SensorCalibration],
    derivatives: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """Points (N, 3) at the parameters ``theta``; parameter indices (N, K); d x / d theta
    (N, 3, K). With ``derivatives=False`` only the points are computed."""
    n = len(pts.t)
    x = np.empty((n, 3))
    cols = np.full((n, K), layout.size, np.int64)
    jac = np.zeros((n, 3, K)) if derivatives else np.zeros((0, 3, K))
    pos = layout.position_coefficients(theta)
    att = layout.attitude_coefficients(theta)
    dp = np.einsum("nj,nja->na", pts.weights, pos[pts.cols])
    dth = np.einsum("nj,nja->na", pts.weights, att[pts.cols])
    for s, name in enumerate(layout.sensors):
        sel = np.flatnonzero(pts.sensor == s)
        if sel.size == 0:
            continue
        # the sensor's rows gathered by take (numpy's fancy indexing of (N, 3) rows is 4x slower)
        pose = Pose(*(np.take(a, sel, axis=0) for a in (pts.pose.position, pts.pose.rotation)))
        corr = layout.sensor_correction(theta, s)
        late = layout.sensor_index[s, LATENCY] < layout.size
        part = georeference_partials(
            np.take(pts.r, sel, axis=0),
            pose,
            calibration[name],
            corr,
            np.take(dp, sel, axis=0),
            np.take(dth, sel, axis=0),
            attitude=derivatives and layout.attitude >= 0,
            point_velocity=pts.point_velocity(sel, calibration[name]) if late else None,
        )
        x[sel] = part.point
        if not derivatives:
            continue
        cols[sel, :N_SENSOR] = layout.sensor_index[s]
        # the sensor's derivatives in the order of SENSOR_PARAMS, put in place at once
        jac[sel, :, :N_SENSOR] = np.concatenate(
            [
                part.boresight,
                part.lever_arm,
                part.range_offset[:, :, None],
                part.scan_scale[:, :, None],
                part.latency[:, :, None],
            ],
            axis=2,
        )
        if layout.attitude >= 0:
            base = N_SENSOR + 3 * (DEGREE + 1)
            for j in range(DEGREE + 1):
                c = layout.attitude_index[pts.cols[sel, j]]
                held = c < 0
                for a in range(3):
                    cols[sel, base + 3 * j + a] = np.where(held, layout.size, c + a)
                    jac[sel, :, base + 3 * j + a] = (
                        pts.weights[sel, j, None] * part.attitude[:, :, a]
                    )
    if derivatives and layout.position >= 0:
        for j in range(DEGREE + 1):
            c = layout.position + 3 * pts.cols[:, j]
            for a in range(3):
                cols[:, N_SENSOR + 3 * j + a] = c + a
                jac[:, a, N_SENSOR + 3 * j + a] = pts.weights[:, j]
    return x, cols, jac
