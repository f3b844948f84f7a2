"""The trajectory corrections' prior: per axis a bias common to the mission plus a part that
follows the accuracy file's RMS, a unit Ornstein-Uhlenbeck process along the track, as sparse
prior information on the spline's coefficients (:func:`trajectory_prior`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..core.trajectory import TrajectoryAccuracy
from .settings import AdjustConfig
from .spline import TrajectorySpline

__all__ = ["trajectory_prior", "rms_at"]


def rms_at(acc: TrajectoryAccuracy | None, which: str, t: NDArray, cfg: AdjustConfig) -> NDArray:
    """(M, 3) a-priori sigma of the position [m] or attitude [rad] correction at times ``t``,
    about east, north, up, from the accuracy file (floored), or the config's default."""
    if which == "position":
        if acc is None:
            return np.full((t.size, 3), cfg.position_sigma)
        ned = acc.position_rms_at(t)
        return np.maximum(ned[:, [1, 0, 2]], cfg.position_sigma_min)
    if acc is None or acc.attitude_rms is None:
        return np.full((t.size, 3), np.radians(cfg.attitude_sigma))
    rph = np.column_stack([np.interp(t, acc.time, acc.attitude_rms[:, k]) for k in range(3)])
    level = rph[:, :2].max(axis=1)
    return np.maximum(
        np.column_stack([level, level, rph[:, 2]]), np.radians(cfg.attitude_sigma_min)
    )


def trajectory_prior(
    spline: TrajectorySpline,
    acc: TrajectoryAccuracy | None,
    which: str,
    cfg: AdjustConfig,
    keep: NDArray[np.int64] | None = None,
    bias_on: bool = True,
) -> sp.csr_matrix:
    """The prior information of one trajectory group: (3 * coefficients + 3) square, sparse; the
    last three parameters are the group's bias (east, north, up), present when its sigma is not
    zero and ``bias_on`` (else the matrix is 3 * coefficients square). With ``keep`` (the
    estimated coefficients, ascending), only their rows and columns: the information of the
    estimated ones with the others held at zero.

    Per axis, the trajectory error is modelled as a bias common to the whole mission plus a part
    that follows the accuracy file: ``e(t) = b + sigma(t) z(t)``, with ``b`` of sigma
    ``prior_bias`` and ``z`` a unit Ornstein-Uhlenbeck process of correlation time
    ``prior_correlation``. A quadratic B-spline coefficient stands for the correction near its
    Greville abscissa (the mean of its inner knots), so with ``D`` the RMS at those times and
    ``R`` the process's correlation, ``c - 1 b`` has the covariance ``D R D``, whose inverse ``A``
    is tridiagonal (the process is Markov). The prior is then the cost
    ``(c - 1 b)^T A (c - 1 b) + b^2 / sb^2``, which keeps the information sparse; eliminating
    ``b`` gives the coefficients the covariance ``sb^2 1 1^T + D R D``.

    What that means: every correction is held near the accuracy file's RMS at its time, tight
    where the GNSS is good and free where it is poor; a bias common to the mission (a base
    station, a datum) is left to the control to find; corrections of neighbouring segments are
    correlated as the process says.
    """
    n = spline.size
    g = np.array([np.mean(spline.support_knots(j)) for j in range(n)])
    sig = rms_at(acc, which, g, cfg)
    bias = cfg.prior_bias if which == "position" else np.radians(cfg.attitude_bias)
    bias = bias if bias_on else 0.0
    rho = np.exp(-np.diff(g) / cfg.prior_correlation)
    q = 1.0 / (1.0 - rho**2)  # per gap between neighbouring coefficients
    diag = np.ones(n)
    diag[:-1] += q - 1.0
    diag[1:] += q - 1.0
    off = -rho * q
    size = 3 * n + (3 if bias > 0 else 0)
    rows, cols, vals = [], [], []
    k = np.arange(n)
    for ax in range(3):
        d = 1.0 / sig[:, ax]
        a = sp.diags(
            [diag * d * d, off * d[:-1] * d[1:], off * d[:-1] * d[1:]],
            [0, 1, -1],
            shape=(n, n),
            format="coo",
        )
        rows.append(3 * a.row + ax)
        cols.append(3 * a.col + ax)
        vals.append(a.data)
        if bias > 0:
            b = 3 * n + ax
            a1 = np.asarray(a.tocsr().sum(axis=1)).ravel()
            rows += [3 * k + ax, np.full(n, b), [b]]
            cols += [np.full(n, b), 3 * k + ax, [b]]
            vals += [-a1, -a1, [a1.sum() + 1.0 / bias**2]]
    full = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    )
    if keep is None or keep.size == n:
        return full
    sel = np.concatenate([(3 * keep[:, None] + np.arange(3)).ravel(), np.arange(3 * n, size)])
    return full[sel][:, sel].tocsr()
