"""Standard deviations of the calibration that hold when the stochastic model is wrong: a
cluster-robust ("sandwich") covariance.

The model covariance ``H^-1`` (scaled by sigma0) is right when every error is as the model
says: each point independent (a patch's shared error aside) and the trajectory's error the
prior's process. A trajectory error of another process (a random walk, an offset per pass,
multipath jumps, an attitude wander) is taken up partly by the corrections and partly by the
calibration parameters that trade with it (the lever arms, the heading boresight, the
latency), and the tie points of the seconds it spans share errors the model counts as
independent: those parameters' standard deviations come out too small, by a factor of up to 4
on such missions (``docs/precision.md``).

The sandwich ``H^-1 M H^-1`` takes the middle, ``M``, from the data: each observation's
score (its derivative, the plane's parameters projected out, times its weighted residual at
the solution: :func:`mmsqa.compiled.normals.plane_normals`) summed per time block of
``[adjust] robust_block`` seconds, so that errors shared within a block count as one, and
``M = K / (K - 1) sum_b s_b s_b^T + P`` over the K blocks, the prior information ``P`` taken as
stated. A target look falls in the block of its points' median time; a control plane's surveyed
point is a block of its own. Only the calibration's variances are needed, so
``var_i = K / (K - 1) sum_b (X^T s_b)_i^2 + (X^T P X)_ii`` with ``X`` the inverse's calibration
columns, which the covariance already holds: one more formation of the normal equations, no
more solving. Where the model is right both agree (to the noise of K blocks).

A parameter's variance is widened by ``f = var / model variance`` where that exceeds 1, its
covariances with every other parameter by ``sqrt(f)``, so that the correlations (and the cross
terms the points' uncertainty needs) are kept; it is never narrowed, since with tens of blocks
the sandwich is itself uncertain and the model's figure is what the stated errors already
give. A jackknife that deletes each block and solves again costs a solve per block, and its
one-step linearised form was far too wide on these missions (8 mm for an error of 1.7 mm).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .solve import Problem, Scores, normal_equations
from .sparse import Covariance

__all__ = ["robust_factors"]

log = logging.getLogger(__name__)


def score_matrix(scores: list[Scores], size: int) -> sp.csr_matrix:
    """The scores summed per block: (K, ``size``), a row per block in the order they first
    come (the sums in the order of ``scores``, so not hanging on who formed them); the fixed
    parameter's column (``size``) dropped."""
    if not scores:
        return sp.csr_matrix((0, size))
    keys = np.concatenate([ids for ids, _, _ in scores])
    _, first, row = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first, kind="stable"), kind="stable")  # rank by first use
    row = order[row]
    at = np.cumsum([0] + [ids.size for ids, _, _ in scores])
    spans = zip(scores, at[:-1], at[1:], strict=True)
    rows = np.concatenate([np.repeat(row[a:b], c.size) for (_, c, _), a, b in spans])
    cols = np.concatenate([np.tile(c, ids.size) for ids, c, _ in scores])
    vals = np.concatenate([v.ravel() for _, _, v in scores])
    keep = cols < size
    return sp.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(first.size, size))


def robust_factors(
    prob: Problem,
    theta: NDArray[np.float64],
    inverse: Covariance,
    scale: float,
    length: float,
) -> NDArray[np.float64]:
    """Per calibration parameter (``prob.layout.calibration_index``), the factor >= 1 by which
    the sandwich's variance exceeds the model's: ``inverse`` is ``H^-1`` at the solution
    ``theta`` with the calibration's columns, ``scale`` the sigma0 the model covariance is
    scaled by (``scale^2 H^-1``), ``length`` [s] the blocks'."""
    index = prob.layout.calibration_index
    if index.size == 0:
        return np.ones(0)
    x = np.column_stack([inverse.columns[int(i)] for i in index])
    s = score_matrix(normal_equations(prob, theta, scores=length).scores, prob.layout.size)
    k = s.shape[0]
    if k < 2:
        return np.ones(index.size)
    u = np.asarray(s @ x)
    var = k / (k - 1) * np.einsum("bi,bi->i", u, u) + np.einsum(
        "gi,gi->i", x, prob.layout.prior @ x
    )
    model = inverse.diagonal[index] * scale**2
    factor = np.maximum(1.0, var / np.where(model > 0, model, np.inf))
    log.info(
        "robust precision: %d blocks of %.0f s, largest std factor %.2f",
        k,
        length,
        float(np.sqrt(factor.max())),
    )
    return factor
