"""The lidar georeferencing model, equations (1) and (2) of Kersting & Friess (2016).

For point i of sensor s measured at time t::

    x_i = p(t) + dp(t) + dR(t) R(t) [ (a_s + da_s) + dB_s B_s S(r_i; drho_s, k_s) ]

Frames and conventions
----------------------
* ``x``, ``p``, ``dp``: local ENU frame [m] (:mod:`mmsqa.core.frames`).
* ``R = R_local_body`` from the trajectory (:mod:`mmsqa.core.trajectory`); ``dR = euler_zyx(dtheta)``, a
  small rotation about the local east, north, up axes [rad] (trajectory attitude correction).
* ``a``: lever arm, body frame (x forward, y right, z down) [m], from the IMU origin to the
  scanner origin; ``da`` its correction.
* ``B = R_body_scanner = euler_zyx((omega, phi, kappa))``, the boresight (mounting) rotation;
  ``dB = euler_zyx(db)``, a small correction about the body axes [rad].
* ``r``: scanner-frame vector [m]. The scanner frame has x along the mirror's rotation axis; the
  beam at scan angle theta points along ``rot_x(theta) @ (0, 0, 1)``, so
  ``theta = atan2(-r_y, r_z)`` and the scan plane is x = 0.
* ``S`` applies the scanner corrections: the range offset ``drho`` [m] lengthens the beam, the
  scan-angle scale ``k`` [-] turns it to ``theta (1 + k)``:
  ``S(r) = (1 + drho / |r|) rot_x(k theta) r``.
* Latency ``dt_s`` [s]: the point stamped ``t`` was measured at ``t + dt_s`` (a scanner clock
  late by ``-dt_s`` against the INS). To first order the point moves by ``dt_s u``, with
  ``u = v + w x (x - p)`` the velocity of a point fixed to the vehicle
  (:meth:`mmsqa.core.local_trajectory.LocalTrajectory.point_velocity`); at a few milliseconds the second
  order stays below a millimetre (0.005 s: 25 um at 2 m/s^2, 0.2 mm at 60 m range in a turn of
  30 deg/s). Every function here takes ``u`` as
  ``point_velocity`` and needs it only when the latency correction is not zero.

:func:`inverse_georeference` recovers ``r`` from a georeferenced point; :func:`georeference_partials`
gives the derivatives the adjustment needs, exact at any value of the corrections (tested against
finite differences in ``tests/test_georeference.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled.partials import turned_derivatives
from .local_trajectory import LocalTrajectory, NearPoses, Pose
from .rotation import euler_zyx, euler_zyx_derivatives, rot_x

__all__ = [
    "SensorCalibration",
    "SensorCorrection",
    "BORESIGHT",
    "LEVER_ARM",
    "RANGE_OFFSET",
    "SCAN_SCALE",
    "LATENCY",
    "Partials",
    "georeference",
    "correction_shift",
    "inverse_georeference",
    "scanner_vectors",
    "georeference_partials",
    "scan_angle",
]

_GX = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _vec3(value: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be three finite numbers, got {value!r}")
    return arr


@dataclass(frozen=True)
class SensorCalibration:
    """Mounting calibration of one scanner (nominal or estimated)."""

    name: str
    #: (3,) [m], body frame: IMU origin -> scanner origin
    lever_arm: NDArray[np.float64]
    #: (3,) [rad], (omega, phi, kappa): B = R_body_scanner = euler_zyx(boresight)
    boresight: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "lever_arm", _vec3(self.lever_arm, f"{self.name} lever arm"))
        object.__setattr__(self, "boresight", _vec3(self.boresight, f"{self.name} boresight"))

    @property
    def matrix(self) -> NDArray[np.float64]:
        """B = R_body_scanner (3, 3)."""
        return euler_zyx(self.boresight)


#: A sensor's corrections as one 9-vector (the adjustment's parameters, the corrections file):
#: boresight about the body x, y, z [rad], lever arm x, y, z [m], range offset [m], scan-angle
#: scale [-], latency [s]; these name its parts.
BORESIGHT, LEVER_ARM, RANGE_OFFSET, SCAN_SCALE, LATENCY = slice(0, 3), slice(3, 6), 6, 7, 8
SENSOR_VECTOR_SIZE = 9


@dataclass(frozen=True)
class SensorCorrection:
    """Corrections to one sensor's calibration and scanner (the adjustment's unknowns)."""

    #: (3,) lever-arm correction [m], body frame
    lever_arm: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    #: (3,) boresight correction [rad], rotations about the body x, y, z axes
    boresight: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    #: range offset [m]
    range_offset: float = 0.0
    #: scan-angle scale [-]
    scan_scale: float = 0.0
    #: latency [s]: the point stamped t was measured at t + latency
    latency: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "lever_arm", _vec3(self.lever_arm, "lever-arm correction"))
        object.__setattr__(self, "boresight", _vec3(self.boresight, "boresight correction"))

    @classmethod
    def from_vector(cls, v: ArrayLike) -> SensorCorrection:
        """From the 9-vector (:data:`BORESIGHT`, :data:`LEVER_ARM`, ...); an 8-vector (a
        corrections file of before the latency) has none."""
        v = np.asarray(v, dtype=np.float64)
        latency = float(v[LATENCY]) if v.size > LATENCY else 0.0
        return cls(
            v[LEVER_ARM], v[BORESIGHT], float(v[RANGE_OFFSET]), float(v[SCAN_SCALE]), latency
        )

    def vector(self) -> NDArray[np.float64]:
        """The 9-vector (:data:`BORESIGHT`, :data:`LEVER_ARM`, ...)."""
        v = np.zeros(SENSOR_VECTOR_SIZE)
        v[BORESIGHT], v[LEVER_ARM] = self.boresight, self.lever_arm
        v[RANGE_OFFSET], v[SCAN_SCALE] = self.range_offset, self.scan_scale
        v[LATENCY] = self.latency
        return v


def _latency_shift(
    corr: SensorCorrection, point_velocity: ArrayLike | None, n: int
) -> NDArray[np.float64] | float:
    """``dt_s u``: what the latency correction moves the points by (module docstring)."""
    if corr.latency == 0.0:
        return 0.0
    if point_velocity is None:
        raise ValueError("a latency correction needs the points' velocity (point_velocity)")
    return corr.latency * np.broadcast_to(np.asarray(point_velocity, float), (n, 3))


def scan_angle(r: ArrayLike) -> NDArray[np.float64]:
    """Scan angle theta [rad] of scanner-frame vectors (N, 3), in (-pi, pi]."""
    r = np.asarray(r, dtype=np.float64)
    return np.arctan2(-r[:, 1], r[:, 2])


def _scanner_corrected(
    r: NDArray[np.float64], corr: SensorCorrection
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """S(r), and what its derivatives need: rot_x(k theta) r, |r| and theta."""
    rho = np.linalg.norm(r, axis=1)
    theta = scan_angle(r)
    turned = (
        r if corr.scan_scale == 0.0 else np.einsum("nij,nj->ni", rot_x(corr.scan_scale * theta), r)
    )
    scale = 1.0 + corr.range_offset / rho
    return turned * scale[:, None], turned, rho, theta


@dataclass(frozen=True)
class _Model:
    """The corrected terms of equation (2) for N points."""

    corr: SensorCorrection
    dp: NDArray[np.float64]  #: (N, 3) dp [m]
    dtheta: NDArray[np.float64]  #: (N, 3) attitude correction angles [rad]
    rotation: NDArray[np.float64]  #: (N, 3, 3) dR R
    mount: NDArray[np.float64]  #: (3, 3) dB B
    lever: NDArray[np.float64]  #: (3,) a + da [m]


def _model(
    n: int,
    pose: Pose,
    sensor: SensorCalibration,
    correction: SensorCorrection | None,
    dp: ArrayLike | None,
    dtheta: ArrayLike | None,
) -> _Model:
    corr = correction if correction is not None else SensorCorrection()
    dp_arr = np.zeros((n, 3)) if dp is None else np.broadcast_to(np.asarray(dp, float), (n, 3))
    dt_arr = (
        np.zeros((n, 3)) if dtheta is None else np.broadcast_to(np.asarray(dtheta, float), (n, 3))
    )
    rotation = pose.rotation if not dt_arr.any() else euler_zyx(dt_arr) @ pose.rotation
    mount = euler_zyx(corr.boresight) @ sensor.matrix
    return _Model(corr, dp_arr, dt_arr, rotation, mount, sensor.lever_arm + corr.lever_arm)


def georeference(
    r: ArrayLike,
    pose: Pose,
    sensor: SensorCalibration,
    correction: SensorCorrection | None = None,
    dp: ArrayLike | None = None,
    dtheta: ArrayLike | None = None,
    point_velocity: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Equation (2): scanner vectors ``r`` (N, 3) [m] at poses ``pose`` -> local points (N, 3) [m].

    ``dp`` (N, 3) [m] and ``dtheta`` (N, 3) [rad] are trajectory corrections at the points' times;
    with every correction zero this is equation (1). ``point_velocity`` (N, 3) [m/s]: for a
    latency correction (module docstring).
    """
    r = np.asarray(r, dtype=np.float64)
    m = _model(len(r), pose, sensor, correction, dp, dtheta)
    v_s, _, _, _ = _scanner_corrected(r, m.corr)
    v_b = m.lever + v_s @ m.mount.T
    x = pose.position + m.dp + np.einsum("nij,nj->ni", m.rotation, v_b)
    return x + _latency_shift(m.corr, point_velocity, len(r))


def correction_shift(
    r: ArrayLike,
    x: ArrayLike,
    pose: Pose | NearPoses,
    sensor: SensorCalibration,
    correction: SensorCorrection | None = None,
    dp: ArrayLike | None = None,
    dtheta: ArrayLike | None = None,
    point_velocity: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """How far the corrections move the points ``x`` (N, 3) [m] (local frame), whose scanner
    vectors ``r`` were recovered from them with equation (1) (no correction): equation (2)
    minus equation (1), without forming either.

    With ``v = a + B r`` the body-frame vector of equation (1), ``u = x - p = R v`` and the
    change ``delta = da + dB B S(r) - B r``: ``shift = dp + (dR - I) u + dR R delta``. The
    rotation ``R`` enters only through ``R delta``, millimetres to centimetres long, so it may
    come from :meth:`mmsqa.core.local_trajectory.LocalTrajectory.pose_near`; ``pose.position`` must be
    the trajectory's position at the points' times. A latency correction adds ``dt_s u``
    (``point_velocity``, module docstring)."""
    r = np.asarray(r, dtype=np.float64)
    # the model is given R = I (it needs no position): dR alone
    m = _model(
        len(r),
        Pose(np.empty((0, 3)), np.broadcast_to(np.eye(3), (len(r), 3, 3))),
        sensor,
        correction,
        dp,
        dtheta,
    )
    # S(r) = r (times 1.0: the same numbers) without scanner corrections: no ranges and angles
    unscaled = m.corr.range_offset == 0.0 and m.corr.scan_scale == 0.0
    v_s = r if unscaled else _scanner_corrected(r, m.corr)[0]
    delta = m.corr.lever_arm + v_s @ m.mount.T - r @ sensor.matrix.T
    rd = pose.rotate(delta)
    late = _latency_shift(m.corr, point_velocity, len(r))
    if not m.dtheta.any():
        return m.dp + rd + late
    d_rot = m.rotation  # dR, the model was given R = I
    u = np.asarray(x, dtype=np.float64) - pose.position
    return m.dp + np.einsum("nij,nj->ni", d_rot, u + rd) - u + late


def scanner_vectors(
    trajectory: LocalTrajectory,
    sensor: SensorCalibration,
    t: NDArray[np.float64],
    x: NDArray[np.float64],
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Equation (1) inverted with the nominal calibration, on the production path: local points
    ``x`` (N, 3) [m] measured at times ``t`` (N,) [s] -> scanner-frame vectors
    ``B^T (R(t)^T (x - p(t)) - a)`` (N, 3) [m], into ``out`` if given. The same as
    :func:`inverse_georeference` with no correction at the trajectory's interpolated poses
    (tested), without forming the rotation matrices; ``t`` is not checked against the
    trajectory's span (the reader checks it once per chunk)."""
    return trajectory.to_scanner(t, x, sensor.lever_arm, sensor.matrix, out)


def inverse_georeference(
    x: ArrayLike,
    pose: Pose,
    sensor: SensorCalibration,
    correction: SensorCorrection | None = None,
    dp: ArrayLike | None = None,
    dtheta: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Invert :func:`georeference`: local points (N, 3) [m] -> scanner-frame vectors (N, 3) [m]."""
    x = np.asarray(x, dtype=np.float64)
    m = _model(len(x), pose, sensor, correction, dp, dtheta)
    corr = m.corr
    v_b = np.einsum("nji,nj->ni", m.rotation, x - pose.position - m.dp)
    v_s = (v_b - m.lever) @ m.mount
    if corr.range_offset == 0.0 and corr.scan_scale == 0.0:
        return v_s
    rho_s = np.linalg.norm(v_s, axis=1)
    theta = scan_angle(v_s) / (1.0 + corr.scan_scale)
    back = np.einsum("nij,nj->ni", rot_x(-corr.scan_scale * theta), v_s)
    return back * ((rho_s - corr.range_offset) / rho_s)[:, None]


@dataclass(frozen=True)
class Partials:
    """Derivatives of the georeferenced point x (N, 3) with respect to every correction.

    ``d x / d dp`` is the identity and is not stored. Each (N, 3, 3) array holds in column k the
    derivative with respect to parameter k of its group.
    """

    point: NDArray[np.float64]  #: (N, 3) x at the given corrections [m]
    attitude: NDArray[np.float64]  #: (N, 3, 3) d x / d dtheta [m/rad] (or (0, 3, 3), not asked for)
    lever_arm: NDArray[np.float64]  #: (N, 3, 3) d x / d da [m/m]
    boresight: NDArray[np.float64]  #: (N, 3, 3) d x / d db [m/rad]
    range_offset: NDArray[np.float64]  #: (N, 3) d x / d drho [m/m]
    scan_scale: NDArray[np.float64]  #: (N, 3) d x / d k [m]
    latency: NDArray[np.float64]  #: (N, 3) d x / d dt_s [m/s] (zero without point_velocity)


def georeference_partials(
    r: ArrayLike,
    pose: Pose,
    sensor: SensorCalibration,
    correction: SensorCorrection | None = None,
    dp: ArrayLike | None = None,
    dtheta: ArrayLike | None = None,
    attitude: bool = True,
    point_velocity: ArrayLike | None = None,
) -> Partials:
    """The point and its partial derivatives at the given corrections (see :class:`Partials`);
    with ``attitude=False`` the attitude derivatives are not computed (an empty array): the
    adjustment does not estimate them unless asked to, and they are a third of the work. The
    latency's derivative is ``point_velocity`` (held constant: module docstring)."""

    r = np.asarray(r, dtype=np.float64)
    m = _model(len(r), pose, sensor, correction, dp, dtheta)
    corr, rot = m.corr, m.rotation
    v_s, turned, rho, theta = _scanner_corrected(r, corr)
    v_b = m.lever + v_s @ m.mount.T
    point = pose.position + m.dp + np.einsum("nij,nj->ni", rot, v_b)
    point = point + _latency_shift(corr, point_velocity, len(r))

    if attitude:
        d_att = euler_zyx_derivatives(m.dtheta)  # (N, 3, 3, 3)
        d_x_att = np.einsum("nkij,njl,nl->nik", d_att, pose.rotation, v_b)
    else:
        d_x_att = np.zeros((0, 3, 3))
    bs = v_s @ sensor.matrix.T  # B S(r), body frame before dB
    # einsum("nij,kjl,nl->nik", rot, dB/db, bs), compiled (the same numbers)
    boresight = np.empty((len(r), 3, 3))
    turned_derivatives(rot, euler_zyx_derivatives(corr.boresight), bs, boresight)
    full = rot @ m.mount  # (N, 3, 3): scanner -> local
    d_rho = turned / rho[:, None]
    d_k = (1.0 + corr.range_offset / rho)[:, None] * theta[:, None] * (turned @ _GX.T)
    return Partials(
        point=point,
        attitude=d_x_att,
        lever_arm=rot,
        boresight=boresight,
        range_offset=np.einsum("nij,nj->ni", full, d_rho),
        scan_scale=np.einsum("nij,nj->ni", full, d_k),
        latency=np.zeros((len(r), 3))
        if point_velocity is None
        else np.broadcast_to(np.asarray(point_velocity, float), (len(r), 3)),
    )
