"""Sparse normal equations: their factorization and the covariance entries a report needs.

The reduced normal matrix of a mission is sparse: a trajectory coefficient is linked only to its
neighbours in time (the prior, the three coefficients under a point) and to the coefficients of
the other passes that see the same planes; only the few calibration parameters are linked to
everything. Stored densely it grows as the square of the mission's length (a day of driving:
thousands of segments, gigabytes); stored sparsely it grows linearly.

* :class:`Factor` is ``P (I + L) D (I + L)^T P^T``, an LDL^T factorization with a
  fill-reducing (approximate minimum degree) ordering, from QDLDL.
* :meth:`Factor.covariance` is the *selected inverse* (Takahashi, Fagan & Chen 1973): every entry
  of the inverse on the pattern of ``L``, which holds every pair of parameters that one
  observation or prior term links, computed from ``L`` alone and never the dense inverse, plus
  whole columns for a few chosen parameters (the calibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import qdldl
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["Factor", "Covariance", "NotPositiveDefinite"]


class NotPositiveDefinite(ValueError):
    """The normal matrix has a pivot that is not positive: it is singular or indefinite."""


@dataclass(frozen=True)
class Covariance:
    """Entries of a symmetric (G, G) covariance matrix: the diagonal, the off-diagonal entries on a
    sparse pattern (``keys`` = row * G + column with row > column, sorted), and whole columns of
    the parameters in ``columns`` (their index -> (G,) column)."""

    size: int
    diagonal: NDArray[np.float64]
    keys: NDArray[np.int64]
    values: NDArray[np.float64]
    columns: dict[int, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def std(self) -> NDArray[np.float64]:
        return np.sqrt(self.diagonal)

    def scaled(self, factor: float) -> Covariance:
        return Covariance(
            self.size,
            self.diagonal * factor,
            self.keys,
            self.values * factor,
            {k: v * factor for k, v in self.columns.items()},
        )

    def inflated(self, index: NDArray[np.int64], factor: NDArray[np.float64]) -> Covariance:
        """The variances of the parameters ``index`` times ``factor`` (>= 1), their covariances
        with every other parameter times the root of it: the correlations kept."""
        root = np.ones(self.size)
        root[np.asarray(index, np.int64)] = np.sqrt(factor)
        rows, cols = np.divmod(self.keys, self.size)
        return Covariance(
            self.size,
            self.diagonal * root**2,
            self.keys,
            self.values * root[rows] * root[cols],
            {k: v * root * root[k] for k, v in self.columns.items()},
        )

    def entries(self, rows: NDArray[np.int64], cols: NDArray[np.int64]) -> NDArray[np.float64]:
        """The entries at (rows, cols), any shape; NaN where the pattern holds none (two
        parameters that nothing links, when neither is a stored column)."""
        rows, cols = np.broadcast_arrays(np.asarray(rows, np.int64), np.asarray(cols, np.int64))
        hi, lo = np.maximum(rows, cols), np.minimum(rows, cols)
        out = np.full(rows.shape, np.nan)
        if self.keys.size:
            key = hi * self.size + lo
            at = np.minimum(np.searchsorted(self.keys, key), self.keys.size - 1)
            found = self.keys[at] == key
            out[found] = self.values[at[found]]
        diag = rows == cols
        out[diag] = self.diagonal[rows[diag]]
        for k, column in self.columns.items():
            out[rows == k] = column[cols[rows == k]]
            out[cols == k] = column[rows[cols == k]]
        return out

    def block(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """The dense sub-matrix of the parameters ``index``."""
        index = np.asarray(index, np.int64)
        return self.entries(index[:, None], index[None, :])

    def pairs(self) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        """Every stored off-diagonal entry once: (row, column, value) with row > column."""
        rows, cols = np.divmod(self.keys, self.size)
        extra = [(np.full(self.size, k), np.arange(self.size), c) for k, c in self.columns.items()]
        if not extra:
            return rows, cols, self.values
        r = np.concatenate([rows] + [e[0] for e in extra])
        c = np.concatenate([cols] + [e[1] for e in extra])
        v = np.concatenate([self.values] + [e[2] for e in extra])
        hi, lo = np.maximum(r, c), np.minimum(r, c)
        keep = hi != lo
        key, first = np.unique(hi[keep] * self.size + lo[keep], return_index=True)
        return key // self.size, key % self.size, v[keep][first]


class Factor:
    """The LDL^T factorization of a sparse symmetric positive definite matrix."""

    def __init__(self, matrix: sp.spmatrix) -> None:
        matrix = sp.csc_matrix(matrix)
        self.size = matrix.shape[0]
        if self.size == 0:
            self._solver = None
            return
        try:
            self._solver = qdldl.Solver(matrix)
        except ValueError as exc:
            raise NotPositiveDefinite(str(exc)) from exc
        lower, d, perm = self._solver.factors()
        if not np.all(d > 0):
            raise NotPositiveDefinite(f"{int((d <= 0).sum())} pivots are not positive")
        lower = sp.csc_matrix(lower)
        lower.sort_indices()
        self.lower, self.d, self.perm = lower, d, np.asarray(perm, np.int64)

    @property
    def fill(self) -> int:
        """Off-diagonal entries of the factor."""
        return 0 if self._solver is None else int(self.lower.nnz)

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``matrix^-1 rhs`` for a vector or for the columns of a matrix."""
        rhs = np.asarray(rhs, np.float64)
        if self._solver is None:
            return rhs.copy()
        if rhs.ndim == 1:
            return np.asarray(self._solver.solve(rhs))
        return np.column_stack([self._solver.solve(rhs[:, k]) for k in range(rhs.shape[1])])

    def covariance(self, columns: NDArray[np.int64] | None = None) -> Covariance:
        """The inverse on the pattern of the factor, and the whole columns ``columns``.

        Takahashi's recurrence, from the last pivot to the first: with ``I`` the rows of column
        ``i`` of ``L`` and ``l`` their values, ``Z[I, i] = -Z[I, I] l`` and
        ``Z[i, i] = 1 / d_i - l . Z[I, i]``. ``Z[I, I]`` lies on the pattern because the
        pattern of a Cholesky factor is closed under elimination."""
        n = self.size
        if n == 0:
            return Covariance(0, np.zeros(0), np.zeros(0, np.int64), np.zeros(0))
        lower = self.lower
        ptr, rows, vals = lower.indptr, lower.indices.astype(np.int64), lower.data
        # position of the entry (row, col), row > col, in the factor's arrays: keys sorted by
        # column and, within a column, by row
        keys = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr)) * n + rows
        z = np.empty_like(vals)
        zd = np.empty(n)
        for i in range(n - 1, -1, -1):
            a, b = ptr[i], ptr[i + 1]
            if a == b:
                zd[i] = 1.0 / self.d[i]
                continue
            idx, li = rows[a:b], vals[a:b]
            lo = np.minimum(idx[:, None], idx[None, :])
            hi = np.maximum(idx[:, None], idx[None, :])
            want = lo * n + hi
            at = np.minimum(np.searchsorted(keys, want), keys.size - 1)
            off = lo != hi
            if not np.array_equal(keys[at][off], want[off]):  # the pattern is closed: never
                raise RuntimeError("the factor's pattern is not closed under elimination")
            w = z[at]
            w[np.diag_indices(b - a)] = zd[idx]
            zi = -(w @ li)
            z[a:b] = zi
            zd[i] = 1.0 / self.d[i] - li @ zi
        # back to the matrix's own order: entry (i, j) of Z is (perm[i], perm[j]) of the inverse
        col = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr))
        pr, pc = self.perm[rows], self.perm[col]
        key = np.maximum(pr, pc) * n + np.minimum(pr, pc)
        order = np.argsort(key, kind="stable")
        diagonal = np.empty(n)
        diagonal[self.perm] = zd
        chosen = {}
        if columns is not None and len(columns):
            columns = np.asarray(columns, np.int64)
            unit = np.zeros((n, columns.size))
            unit[columns, np.arange(columns.size)] = 1.0
            solved = self.solve(unit)
            chosen = {int(k): solved[:, j] for j, k in enumerate(columns)}
        return Covariance(n, diagonal, key[order], z[order], chosen)
