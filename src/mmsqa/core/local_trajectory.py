"""The trajectory in the local frame and its interpolation: positions linearly, attitude by
spherical linear interpolation of the rotations, and the poses and body-frame vectors of points
at their times, compiled where they are the hot path of a read."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled import check_rows
from ..compiled.trajectory import body_vectors, near_poses, plain_shift, rotate_near
from ..errors import TimeRangeError
from .gpstime import check_increasing
from .rotation import matrix_to_rotvec

__all__ = ["LocalTrajectory", "NearPoses", "Pose"]


@dataclass(frozen=True)
class Pose:
    """Vehicle (IMU body) poses at a set of times, in the local frame."""

    position: NDArray[np.float64]  #: (N, 3) [m], local ENU
    rotation: NDArray[np.float64]  #: (N, 3, 3) R_local_body

    def rotate(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``R v`` of every vector ``v`` (N, 3) [m], each by its own pose's rotation."""
        return np.einsum("nij,nj->ni", self.rotation, v)


class NearPoses:
    """Poses at times ``t`` as :meth:`LocalTrajectory.pose_near` gives them, formed only as far
    as they are used: :meth:`rotate` turns vectors without storing a matrix (a million
    rotations are 72 MB written and read again), ``position`` and ``rotation`` are worked out
    when first asked for (the position alone where only it is: the correction shift's ``x - p``
    with attitude corrections)."""

    def __init__(self, trajectory: LocalTrajectory, t: NDArray[np.float64]) -> None:
        self.trajectory = trajectory
        self.t = t
        self._pose: Pose | None = None
        self._position: NDArray[np.float64] | None = None

    def _formed(self) -> Pose:
        if self._pose is None:
            tr, n = self.trajectory, self.t.size
            position, rotation = np.empty((n, 3)), np.empty((n, 3, 3))
            near_poses(
                tr.time,
                tr.position,
                tr._dpos,
                tr._rows,
                self.t,
                position,
                rotation.reshape(n, 9),
            )
            self._pose = Pose(position, rotation)
        return self._pose

    @property
    def position(self) -> NDArray[np.float64]:
        if self._pose is not None:
            return self._pose.position
        if self._position is None:  # the same numbers as near_poses gives (tested)
            self._position = self.trajectory._position(*self.trajectory._locate(self.t))
        return self._position

    @property
    def rotation(self) -> NDArray[np.float64]:
        return self._formed().rotation

    def rotate(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """``R v`` of every vector ``v`` (N, 3): the same numbers as :meth:`Pose.rotate`."""

        if self._pose is not None:
            return self._pose.rotate(v)
        tr = self.trajectory
        out = np.empty((self.t.size, 3))
        check_rows(self.t.size, v=v)
        rotate_near(tr.time, tr._rows, self.t, np.ascontiguousarray(v, np.float64), out)
        return out


@dataclass(frozen=True)
class LocalTrajectory:
    """The trajectory in the local frame, ready for interpolation.

    Position is interpolated linearly (at 200 Hz and road dynamics the error is a few micrometres);
    attitude by spherical linear interpolation of rotations,
    ``R(t) = R_i exp(f log(R_i^T R_{i+1}))``, evaluated with unit quaternions and the per-interval
    rotation vectors cached.
    """

    time: NDArray[np.float64]  #: (N,) [s]
    position: NDArray[np.float64]  #: (N, 3) [m], local ENU
    rotation: NDArray[np.float64]  #: (N, 3, 3) R_local_body
    source: Path | None = field(default=None, compare=False)
    # derived from the above in __post_init__, for the interpolation (the kernels take arrays)
    _increments: NDArray[np.float64] = field(init=False, repr=False, compare=False)  #: (N-1, 3)
    _angles: NDArray[np.float64] = field(init=False, repr=False, compare=False)  #: (N-1,) [rad]
    _quat: NDArray[np.float64] = field(init=False, repr=False, compare=False)  #: (N-1, 4) xyzw
    _dpos: NDArray[np.float64] = field(init=False, repr=False, compare=False)  #: (N-1, 3) [m]
    _rows: NDArray[np.float64] = field(init=False, repr=False, compare=False)  #: (N, 9)

    def __post_init__(self) -> None:
        from scipy.spatial.transform import Rotation

        check_increasing(self.time, self.source, "trajectory")
        steps = np.swapaxes(self.rotation[:-1], -1, -2) @ self.rotation[1:]
        increments = matrix_to_rotvec(steps)
        object.__setattr__(self, "_increments", increments)
        object.__setattr__(self, "_angles", np.linalg.norm(increments, axis=1))
        # unit quaternions (x, y, z, w) of the samples, for interpolation without matrices
        object.__setattr__(self, "_quat", Rotation.from_matrix(self.rotation[:-1]).as_quat())
        object.__setattr__(self, "_dpos", np.diff(self.position, axis=0))
        # the rotations as (N, 9) rows, for the compiled interpolation (mmsqa.compiled)
        object.__setattr__(self, "_rows", np.ascontiguousarray(self.rotation.reshape(-1, 9)))

    @property
    def span(self) -> tuple[float, float]:
        return float(self.time[0]), float(self.time[-1])

    def check_times(self, t: NDArray[np.float64], what: str | Path) -> None:
        """Raise :class:`TimeRangeError` naming both ranges if any ``t`` is outside the trajectory."""
        if t.size == 0:
            return
        lo, hi = float(np.min(t)), float(np.max(t))
        t0, t1 = self.span
        if lo < t0 or hi > t1 or not np.isfinite(t).all():
            outside = int(((t < t0) | (t > t1) | ~np.isfinite(t)).sum())
            raise TimeRangeError(
                what,
                f"{outside} of {t.size} point times ({lo:.3f} to {hi:.3f} s, GPS seconds of week) "
                f"fall outside the trajectory {self.source or ''} ({t0:.3f} to {t1:.3f} s)",
                "Check that trajectory and point cloud belong to the same mission; if the point "
                "cloud's GPS time is of another week, set [time] gps_week",
            )

    def _locate(self, t: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Interval index i and fraction f in [0, 1] of each time."""
        i = np.clip(np.searchsorted(self.time, t, side="right") - 1, 0, self.time.size - 2)
        t0 = self.time[i]
        return i, (t - t0) / (self.time[i + 1] - t0)

    def pose_at(self, t: ArrayLike, what: str | Path = "points") -> Pose:
        """Interpolated poses at times ``t`` (M,) [s]; every ``t`` must lie inside the trajectory."""
        t = np.asarray(t, dtype=np.float64)
        self.check_times(t, what)
        i, f = self._locate(t)
        return Pose(self._position(i, f), self._slerp(i, f))

    def pose_near(self, t: ArrayLike) -> NearPoses:
        """Poses at times ``t`` with the position as :meth:`pose_at` gives it and the rotation
        matrices interpolated element by element: off the slerp by the square of the rotation
        between two epochs (at 200 Hz and 30 deg/s, 7e-6 rad), and not quite orthonormal, at a
        fraction of the cost. For rotating small vectors only (a correction of centimetres:
        sub-micrometre; :meth:`NearPoses.rotate` forms no matrix); ``t`` must lie inside the
        trajectory (not checked)."""
        return NearPoses(self, np.ascontiguousarray(t, dtype=np.float64))

    def motion_at(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The trajectory's velocity (M, 3) [m/s] and angular rate in the local frame (M, 3)
        [rad/s] at times ``t``: those of the interpolation, constant over each interval between
        records; ``t`` must lie inside the trajectory (not checked)."""
        i, _ = self._locate(np.asarray(t, dtype=np.float64))
        return self._motion(i)

    def point_velocity(self, t: ArrayLike, x: ArrayLike) -> NDArray[np.float64]:
        """How fast the points ``x`` (M, 3) [m], fixed to the vehicle, move in the local frame at
        times ``t`` [s]: ``v + w x (x - p)`` [m/s] (:meth:`motion_at`). What a time error of the
        points does to them, to first order (a latency: :mod:`mmsqa.core.georeference`)."""
        i, f = self._locate(np.asarray(t, dtype=np.float64))
        v, w = self._motion(i)
        return v + np.cross(w, np.asarray(x, dtype=np.float64) - self._position(i, f))

    def _motion(self, i: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Velocity and local angular rate over the record intervals ``i``."""
        step = (self.time[i + 1] - self.time[i])[:, None]
        v = self._dpos[i] / step
        body: NDArray[np.float64] = self._increments[i]
        return v, np.einsum("nij,nj->ni", self.rotation[i], body) / step

    def _position(self, i: NDArray[np.int64], f: NDArray[np.float64]) -> NDArray[np.float64]:
        """Positions interpolated linearly in interval ``i`` at fraction ``f``."""
        return self.position[i] + f[:, None] * self._dpos[i]

    def to_body(
        self, t: ArrayLike, x: ArrayLike, what: str | Path = "points", check: bool = True
    ) -> NDArray[np.float64]:
        """``R(t)^T (x - p(t))``: local points (M, 3) as body-frame vectors at their times.

        The same interpolation as :meth:`pose_at`, applied to the vectors without forming the
        rotation matrices (the hot path of reading: about half the work).
        """
        t = np.asarray(t, dtype=np.float64)
        if check:
            self.check_times(t, what)
        return self.to_scanner(t, x, np.zeros(3), np.eye(3))

    def to_scanner(
        self,
        t: ArrayLike,
        x: ArrayLike,
        lever: NDArray[np.float64],
        mount: NDArray[np.float64],
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """``mount^T (R(t)^T (x - p(t)) - lever)``: local points (M, 3) as the vectors of a frame
        mounted on the body at ``lever`` (3,) [m] with the rotation ``mount`` (3, 3) (body from
        it), into ``out`` if given; ``t`` is not checked. Compiled
        (:func:`mmsqa.compiled.trajectory.body_vectors`): ``R(t)^T`` applied as
        ``exp(f K)^T R_i^T (x - p)`` with Rodrigues' formula, ``u - a (w x u) + b w x (w x u)``."""

        t = np.ascontiguousarray(t, dtype=np.float64)
        x = np.ascontiguousarray(x, dtype=np.float64)
        out = np.empty((t.size, 3)) if out is None else out
        check_rows(t.size, x=x, out=out)
        body_vectors(
            self.time,
            self.position,
            self._dpos,
            self._rows,
            self._increments,
            self._angles,
            t,
            x,
            np.asarray(lever, np.float64),
            np.asarray(mount, np.float64),
            out,
        )
        return out

    def plain_shift(
        self,
        t: ArrayLike,
        x: ArrayLike,
        lever: NDArray[np.float64],
        matrix: NDArray[np.float64],
        da: NDArray[np.float64],
        mount: NDArray[np.float64],
        dp: ArrayLike | tuple[NDArray[np.float64], NDArray[np.float64]],
    ) -> NDArray[np.float64]:
        """How far a lever-arm change ``da`` (3,), a corrected ``mount`` (3, 3) in place of
        the nominal ``matrix`` and the position corrections ``dp`` (M, 3) at times ``t`` move
        the local points ``x`` (M, 3) of a sensor mounted at ``lever`` (3,) (compiled:
        :func:`mmsqa.compiled.trajectory.plain_shift`); ``t`` is not checked. ``dp`` may also
        be nodes (G,) and values (G, 3) of the position correction, interpolated at ``t`` in the
        same pass as ``np.interp`` interpolates them
        (:meth:`mmsqa.adjustment.corrections.Corrections.position_nodes`)."""

        t = np.ascontiguousarray(t, dtype=np.float64)
        if isinstance(dp, tuple) and not all(np.isfinite(a).all() for a in dp):
            dp = np.column_stack([np.interp(t, dp[0], dp[1][:, k]) for k in range(3)])
        if isinstance(dp, tuple):  # finite: the compiled interpolation is np.interp's
            grid, values = (np.ascontiguousarray(a, dtype=np.float64) for a in dp)
            dp = np.zeros((0, 3))
        else:
            grid, values = np.zeros(0), np.zeros((0, 3))
        out = np.empty((t.size, 3))
        dp = np.ascontiguousarray(dp, dtype=np.float64)
        check_rows(t.size, x=x, **({"dp": dp} if len(dp) else {}))
        plain_shift(
            self.time,
            self.position,
            self._dpos,
            self._rows,
            self._increments,
            self._angles,
            t,
            np.ascontiguousarray(x, dtype=np.float64),
            np.asarray(lever, np.float64),
            np.asarray(matrix, np.float64),
            np.asarray(da, np.float64),
            np.asarray(mount, np.float64),
            dp,
            grid,
            values,
            out,
        )
        return out

    def _slerp(self, i: NDArray[np.int64], f: NDArray[np.float64]) -> NDArray[np.float64]:
        """R_i exp(f w_i) as matrices (M, 3, 3), through quaternions: q = q_i (x) dq."""
        theta = self._angles[i]
        w_i = self._increments[i]
        half = 0.5 * f * theta
        tiny = theta < 1e-9
        scale = np.where(tiny, 0.5 * f, np.sin(half) / np.where(tiny, 1.0, theta))
        dw, dx, dy, dz = np.cos(half), scale * w_i[:, 0], scale * w_i[:, 1], scale * w_i[:, 2]
        q = self._quat[i]
        ax, ay, az, aw = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        w = aw * dw - ax * dx - ay * dy - az * dz
        x = aw * dx + ax * dw + ay * dz - az * dy
        y = aw * dy - ax * dz + ay * dw + az * dx
        z = aw * dz + ax * dy - ay * dx + az * dw
        out = np.empty((i.size, 3, 3))
        xx, yy, zz, xy, xz, yz, wx, wy, wz = (
            x * x,
            y * y,
            z * z,
            x * y,
            x * z,
            y * z,
            w * x,
            w * y,
            w * z,
        )
        out[:, 0, 0] = 1.0 - 2.0 * (yy + zz)
        out[:, 0, 1] = 2.0 * (xy - wz)
        out[:, 0, 2] = 2.0 * (xz + wy)
        out[:, 1, 0] = 2.0 * (xy + wz)
        out[:, 1, 1] = 1.0 - 2.0 * (xx + zz)
        out[:, 1, 2] = 2.0 * (yz - wx)
        out[:, 2, 0] = 2.0 * (xz - wy)
        out[:, 2, 1] = 2.0 * (yz + wx)
        out[:, 2, 2] = 1.0 - 2.0 * (xx + yy)
        return out
