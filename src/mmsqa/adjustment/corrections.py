"""The estimated corrections as a self-contained object: saved next to the adjustment's results
(``corrections.npz``) and read back by ``mmsqa apply`` to correct the points of the mission.

Units: lever arm and position [m], boresight and attitude [rad]; frames as in
:mod:`mmsqa.core.georeference` (lever arm and boresight in the body frame, position and attitude in
the local ENU frame).
"""

from __future__ import annotations

import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..core.georeference import SensorCalibration, SensorCorrection
from ..core.rotation import euler_zyx, euler_zyx_from_matrix
from ..errors import InputError
from ..io.atomic import atomic_path
from .model import Layout
from .sparse import Covariance
from .spline import DEGREE, TrajectorySpline

__all__ = ["Corrections"]

FORMAT = "mmsqa-corrections-2"  #: 2: the position covariance as a band (1: dense)
GRID = 0.005  #: [s] spacing of the spline's values interpolated for a chunk of points
GRID_FROM = 20_000  #: from this many times on


@dataclass(frozen=True)
class Corrections:
    sensors: tuple[str, ...]
    sensor: NDArray[
        np.float64
    ]  #: (S, 8) boresight x y z [rad], lever arm x y z [m], range offset [m], scan scale
    #: (S, 8), 0 where held fixed (a boresight's includes the INS's stated attitude accuracy
    #: where the attitude is held: :attr:`mmsqa.adjustment.attitude.AttitudePlan.absorbed`),
    #: NaN where the common part is a datum held at the
    #: installation value and only the differences between the sensors are determined (the
    #: vertical lever arms: :attr:`mmsqa.adjustment.model.Layout.datum`)
    sensor_std: NDArray[np.float64]
    spline: TrajectorySpline
    position: NDArray[np.float64]  #: (coefficients, 3) east, north, up [m]
    attitude: NDArray[np.float64]  #: (coefficients, 3) about east, north, up [rad]
    #: (coefficients, 3, 3) covariance [m^2] of the position coefficients, per axis, with the
    #: next ``lag`` ones: ``[j, lag, axis]`` = cov(c_j, c_j+lag) along ``axis``; what the
    #: standard deviation at any time needs (three coefficients are non-zero there), 0 past the
    #: end of an interval
    position_band: NDArray[np.float64]

    @classmethod
    def from_result(cls, layout: Layout, theta: NDArray, covariance: Covariance) -> Corrections:
        pad = np.append(theta, 0.0)
        # a boresight's as a calibration: with the INS's attitude where it is held
        std = np.append(np.sqrt(covariance.diagonal + layout.absorbed_variance()), 0.0)
        std[list(layout.datum)] = np.nan  # a datum: no standard deviation
        n = layout.spline.size
        band = np.zeros((n, DEGREE + 1, 3))
        if layout.position >= 0:
            j = np.arange(n)
            interval = np.searchsorted(layout.spline.first, j, side="right") - 1
            for lag in range(DEGREE + 1):
                k = np.minimum(j + lag, n - 1)
                same = (j + lag < n) & (interval[k] == interval)
                for ax in range(3):
                    a = layout.position + 3 * j + ax
                    v = covariance.entries(a, layout.position + 3 * k + ax)
                    band[:, lag, ax] = np.where(same, v, 0.0)
        return cls(
            layout.sensors,
            pad[layout.sensor_index],
            std[layout.sensor_index],
            layout.spline,
            layout.position_coefficients(theta).copy(),
            layout.attitude_coefficients(theta).copy(),
            band,
        )

    def calibrated(self, nominal: Mapping[str, SensorCalibration]) -> dict[str, SensorCalibration]:
        """The corrected calibration of every sensor: lever arm ``a + da`` and boresight
        ``dB B`` (the range offset and scan scale are scanner corrections, not in it)."""

        out = {}
        for name in self.sensors:
            c, n = self.sensor_correction(name), nominal[name]
            out[name] = SensorCalibration(
                name,
                n.lever_arm + c.lever_arm,
                euler_zyx_from_matrix(euler_zyx(c.boresight) @ n.matrix),
            )
        return out

    def sensor_correction(self, name: str) -> SensorCorrection:
        v = self.sensor[self.sensors.index(name)]
        return SensorCorrection.from_vector(v)

    def position_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(M, 3) position correction [m] east, north, up at times ``t`` [s] (see :meth:`_at`)."""
        return self._at(self.position, t)

    def attitude_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(M, 3) attitude correction [rad] about east, north, up (see :meth:`_at`)."""
        return self._at(self.attitude, t)

    def _at(self, coef: NDArray[np.float64], t: ArrayLike) -> NDArray[np.float64]:
        """The spline inside the laser-on intervals. Outside them nothing was estimated: between
        two intervals the correction goes linearly from the end value of one to the start value
        of the next, and before the first and after the last it holds their end values, so
        that the corrected trajectory stays continuous.

        For many times (a chunk of points) the spline is evaluated every ``GRID`` seconds and
        interpolated linearly: the error is at most GRID^2/8 times the correction's second
        derivative, under a micrometre, at a tenth of the cost."""
        t = np.asarray(t, dtype=np.float64)
        if not coef.any():
            return np.zeros((t.size, coef.shape[1]))
        if t.size > GRID_FROM:
            return self._on_grid(coef, t)
        return self._exact(coef, t)

    def position_nodes(
        self, t: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Where :meth:`position_at` interpolates the position correction at the times ``t``
        (:meth:`_at`), its nodes (G,) and values (G, 3) there, for a compiled pass to
        interpolate as ``np.interp`` does; None where it evaluates the spline at each time."""
        if not self.position.any() or t.size <= GRID_FROM:
            return None
        return self._nodes(self.position, t)

    def _on_grid(self, coef: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        grid, values = self._nodes(coef, t)
        return np.column_stack([np.interp(t, grid, values[:, k]) for k in range(coef.shape[1])])

    def _nodes(
        self, coef: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The grid's nodes over the times ``t`` and the spline's values there."""
        lo, hi = float(t.min()), float(t.max())
        nodes = [np.array([lo, hi])]
        for a, b in self.spline.intervals:
            a, b = max(a, lo), min(b, hi)
            if a < b:  # the interval's ends are nodes: the continuation between them is linear
                nodes += [np.arange(a, b, GRID), np.array([a, b])]
        grid = np.unique(np.concatenate(nodes))
        return grid, self._exact(coef, grid)

    def _exact(self, coef: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.empty((t.size, coef.shape[1]))
        inside = self.spline.interval_of(t) >= 0
        if inside.any():
            out[inside] = self.spline.evaluate(coef, t[inside])
        if (~inside).any():
            ends = np.array([x for ab in self.spline.intervals for x in ab])
            values = self.spline.evaluate(coef, ends)
            for k in range(coef.shape[1]):
                out[~inside, k] = np.interp(t[~inside], ends, values[:, k])
        return out

    def position_std_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """(M, 3) a-posteriori standard deviation [m] of the position correction."""
        cols, vals = self.spline.basis(t)  # three consecutive coefficients at every time
        var = np.zeros((len(cols), 3))
        for a in range(DEGREE + 1):
            for b in range(a, DEGREE + 1):
                twice = 1.0 if a == b else 2.0
                var += (
                    twice
                    * (vals[:, a] * vals[:, b])[:, None]
                    * self.position_band[cols[:, a], b - a]
                )
        return np.sqrt(np.maximum(var, 0.0))

    def save(self, path: str | Path) -> None:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                format=np.array(FORMAT),
                sensors=np.array(self.sensors),
                sensor=self.sensor,
                sensor_std=self.sensor_std,
                intervals=np.array(self.spline.intervals),
                knots=np.concatenate(self.spline.knots),
                first=self.spline.first,
                knot_counts=np.array([len(k) for k in self.spline.knots]),
                position=self.position,
                attitude=self.attitude,
                position_band=self.position_band,
            )

    @classmethod
    def load(cls, path: str | Path) -> Corrections:
        path = Path(path)
        fix = "Give the corrections.npz that `mmsqa adjust` wrote."
        try:
            z = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(path, f"cannot read the corrections ({exc})", fix) from exc
        with z:
            if "format" not in z.files or not str(z["format"]).startswith("mmsqa-corrections-"):
                raise InputError(path, "not an mmsqa corrections file", fix)
            if str(z["format"]) != FORMAT:
                raise InputError(
                    path,
                    f"written by another version of mmsqa ({z['format']}, this one reads {FORMAT})",
                    "Run `mmsqa adjust` again to write it.",
                )
            knots = np.split(z["knots"], np.cumsum(z["knot_counts"])[:-1])
            spline = TrajectorySpline(tuple(map(tuple, z["intervals"])), tuple(knots), z["first"])
            return cls(
                tuple(str(s) for s in z["sensors"]),
                z["sensor"],
                z["sensor_std"],
                spline,
                z["position"],
                z["attitude"],
                z["position_band"],
            )
