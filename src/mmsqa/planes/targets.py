"""A control target's centre in the lidar data: the bright points of a disc or square on its host
surface, its centre the one that explains the bright points inside and the dark ones outside
best, with the evidence that it is the target and was fully scanned."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.special import log_ndtr

from ..compiled.likelihood import disc_loglik, log_ndtr_address, square_loglik
from .fit import plane_basis

__all__ = [
    "COARSE_STEP",
    "CONTRAST",
    "EDGE_SIGMA",
    "EVIDENCE",
    "FINE_STEP",
    "INSIDE_BRIGHT",
    "MIN_BRIGHT",
    "RING",
    "SECTORS",
]


MIN_BRIGHT = 7  #: fewer bright points place the centre no better than 5 cm


#: a target's bright points stand out of their host surface: their median intensity lies at
#: least this many robust sigmas (1.4826 MAD of the host's intensities) above the host's median.
#: Measured on the small simulated mission: 9 to 34 on the real discs, 0.7 to 3.8 on a road
#: with no target (its own intensity varies by 5 %, so a few of its points are always "bright")
CONTRAST = 6.0


#: the disc explains the points better than no target at all: the likelihood-ratio statistic G
#: of "bright" against "inside the located disc" (2 x 2 table, chi-square with one degree of
#: freedom under "no target") exceeds this ...
EVIDENCE = 25.0


#: ... and most points inside the located disc are bright (a disc hidden under dirt is not)
INSIDE_BRIGHT = 0.6


SECTORS = 8  #: a target counts as fully scanned if its host surface shows on every side ...


RING = 0.35  #: ... within this distance of the disc's edge [m]


#: how sharply a point's brightness tells inside the disc from outside: its in-plane noise and
#: the beam footprint [m]
EDGE_SIGMA = 0.005


COARSE_STEP, FINE_STEP = 0.005, 0.002  #: grids of candidate target centres [m]


def _surrounded(dark: NDArray, normal: NDArray, radius: float) -> int:
    """On how many of ``SECTORS`` sides around a target's centre the host surface was scanned
    just outside the disc. A target at the edge of the scanned strip, or half hidden, shows only
    part of its disc, and the centroid of its bright points is then off by up to its radius."""
    u, v = plane_basis(normal)
    a, b = dark @ u, dark @ v
    ring = np.hypot(a, b) < radius + RING
    sector = np.floor((np.arctan2(b[ring], a[ring]) + np.pi) / (2 * np.pi) * SECTORS).astype(int)
    return int(np.unique(np.clip(sector, 0, SECTORS - 1)).size)


def _posterior(
    loglik: NDArray, cells: NDArray, step: float
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The mean and covariance of a target's centre from the log-likelihood over candidate
    centres ``cells``, and the box of the finer grid that follows (5 sigma, or 4 steps)."""
    w = np.exp(loglik - loglik.max())
    w /= w.sum()
    c = w @ cells
    cov = (cells - c).T @ ((cells - c) * w[:, None])
    reach = np.maximum(5.0 * np.sqrt(np.diag(cov)), 4.0 * step)
    return c, cov, c - reach, c + reach


def _disc_centre(
    bright: NDArray, dark: NDArray, start: NDArray, normal: NDArray, radius: float
) -> tuple[NDArray, NDArray]:
    """The centre of a disc of known ``radius`` in the plane through ``start``, and its 2x2
    covariance in the plane's (u, v) basis.

    Every bright point says the centre lies within ``radius`` of it, every dark point near the
    disc that it lies further away; each to within ``EDGE_SIGMA``. The centre is the mean of that
    likelihood over a grid of candidate centres, its covariance the spread. With the few points a
    mobile scanner puts on a disc (7 to 30), this cuts the error of a circle fitted to the edge
    by a third (24/12/21 to 16/10/15 mm RMS E/N/U over 98 simulated looks) and gives every look
    its own precision (the errors divided by it have an RMS of 0.9 to 1.06). A coarse grid over the whole disc finds the likely region, a fine one resolves
    it."""
    u, v = plane_basis(normal)
    basis = np.column_stack([u, v])
    b2, d2 = (bright - start) @ basis, (dark - start) @ basis
    d2 = d2[np.hypot(*d2.T) < 1.6 * radius + 0.05]  # further ones cannot touch a candidate's edge
    lo, hi = np.full(2, -0.6 * radius), np.full(2, 0.6 * radius)
    for step in (COARSE_STEP, FINE_STEP):
        axes = [np.arange(a, b + 0.5 * step, step) for a, b in zip(lo, hi, strict=True)]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
        c, cov, lo, hi = _posterior(_disc_loglik(b2, d2, cells, radius), cells, step)
    return start + basis @ c, cov


def _disc_loglik(bright: NDArray, dark: NDArray, cells: NDArray, radius: float) -> NDArray:
    """The log-likelihood of every candidate centre ``cells`` (M, 2) of a disc of ``radius``
    from the ``bright`` points inside it and the ``dark`` ones outside (P, 2), in the plane
    (compiled: :mod:`mmsqa.compiled.likelihood`, the numpy steps' numbers)."""

    if address := log_ndtr_address():
        return disc_loglik(
            address, _rows(bright), _rows(dark), _rows(cells), float(radius), EDGE_SIGMA
        )
    inside = log_ndtr((radius - _distances(bright, cells)) / EDGE_SIGMA)
    outside = log_ndtr((_distances(dark, cells) - radius) / EDGE_SIGMA)
    return _added(inside, outside, len(cells))


def _square_loglik(
    bright: NDArray, dark: NDArray, cells: NDArray, half: float, angle: float
) -> NDArray:
    """As :func:`_disc_loglik` for a square of half side ``half`` turned by ``angle`` [rad]."""

    if address := log_ndtr_address():
        return square_loglik(
            address,
            _rows(bright),
            _rows(dark),
            _rows(cells),
            float(half),
            float(np.cos(angle)),
            float(np.sin(angle)),
            EDGE_SIGMA,
        )
    inside = log_ndtr(_square_margin(bright, cells, half, angle) / EDGE_SIGMA)
    outside = log_ndtr(-_square_margin(dark, cells, half, angle) / EDGE_SIGMA)
    return _added(inside, outside, len(cells))


def _rows(a: NDArray) -> NDArray[np.float64]:
    return np.ascontiguousarray(a, np.float64)


def _distances(points: NDArray, cells: NDArray) -> NDArray:
    """(P, M) distances of the points (P, 2) from every candidate centre (M, 2) [m]."""
    return np.hypot(points[:, None, 0] - cells[None, :, 0], points[:, None, 1] - cells[None, :, 1])


def _added(inside: NDArray, outside: NDArray, m: int) -> NDArray:
    """The log-likelihood over the candidates: the points' terms (rows) added one by one, in
    the points' order (the terms are worked out for all points at once; the sum keeps its
    order, and so its last bits)."""
    loglik = np.zeros(m)
    for row in inside:
        loglik += row
    for row in outside:
        loglik += row
    return loglik


def _square_margin(p: NDArray, cells: NDArray, half: float, angle: float) -> NDArray:
    """How far inside a square of half side ``half`` turned by ``angle`` [rad] in the plane the
    points ``p`` (P, 2) lie, for every candidate centre ``cells`` (M, 2) [m]: (P, M); negative
    outside."""
    ca, sa = np.cos(angle), np.sin(angle)
    dx, dy = p[:, None, 0] - cells[None, :, 0], p[:, None, 1] - cells[None, :, 1]
    a, b = dx * ca + dy * sa, -dx * sa + dy * ca
    return half - np.maximum(np.abs(a), np.abs(b))


def _square_centre(
    bright: NDArray, dark: NDArray, start: NDArray, normal: NDArray, side: float
) -> tuple[NDArray, NDArray, float]:
    """The centre of a square of known ``side`` (and unknown turn in its plane) through
    ``start``, its 2x2 covariance in the plane's (u, v) basis, and its turn [rad]: as
    :func:`_disc_centre`, each bright point inside the square and each dark one outside to
    within ``EDGE_SIGMA``, over candidate centres and turns (every 5 degrees of the 90 a
    square repeats over, then every degree around the likeliest); the centre's mean and spread
    are taken at the likeliest turn."""
    u, v = plane_basis(normal)
    basis = np.column_stack([u, v])
    half = 0.5 * side
    b2, d2 = (bright - start) @ basis, (dark - start) @ basis
    d2 = d2[np.hypot(*d2.T) < 1.6 * half * np.sqrt(2.0) + 0.05]
    lo, hi = np.full(2, -0.6 * half), np.full(2, 0.6 * half)
    angles = np.radians(np.arange(0.0, 90.0, 5.0))
    for step, spacing in ((COARSE_STEP, 5.0), (FINE_STEP, 1.0)):
        axes = [np.arange(a, b + 0.5 * step, step) for a, b in zip(lo, hi, strict=True)]
        cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
        best: tuple[float, float, NDArray] | None = None
        for angle in angles:
            loglik = _square_loglik(b2, d2, cells, half, angle)
            if best is None or loglik.max() > best[0]:
                best = (float(loglik.max()), float(angle), loglik)
        assert best is not None
        _, turn, loglik = best
        c, cov, lo, hi = _posterior(loglik, cells, step)
        angles = turn + np.radians(np.arange(-spacing + 1.0, spacing, 1.0))
    return start + basis @ c, cov, turn


def _contrast(bright: NDArray, host: NDArray) -> float:
    """How far the bright points' median intensity lies above the host's, in robust sigmas of
    the host's intensity (at least one intensity unit)."""
    med = float(np.median(host))
    spread = max(1.4826 * float(np.median(np.abs(host - med))), 1.0)
    return (float(np.median(bright)) - med) / spread


def _disc_evidence(
    rel: NDArray,
    bright: NDArray[np.bool_],
    normal: NDArray,
    radius: float,
    square: float | None = None,
) -> tuple[float, float]:
    """Does a disc of ``radius`` at the located centre (a square of half side ``radius`` turned
    by ``square`` [rad], if given) explain which points are bright? The points ``rel``
    (relative to the centre) are classed inside or outside the target (in the plane); the
    likelihood-ratio statistic G = 2 sum O ln(O / E) of the 2 x 2 table of inside against
    bright tests "brightness has nothing to do with the target" (no target). Returns G and the
    share of the points inside the target that are bright."""
    u, v = plane_basis(normal)
    if square is None:
        inside = np.hypot(rel @ u, rel @ v) <= radius
    else:
        rel2 = -np.column_stack([rel @ u, rel @ v])
        inside = _square_margin(np.zeros((1, 2)), rel2, radius, square)[0] >= 0
    table = np.array(
        [
            [np.sum(inside & bright), np.sum(inside & ~bright)],
            [np.sum(~inside & bright), np.sum(~inside & ~bright)],
        ],
        dtype=np.float64,
    )
    expected = (
        table.sum(axis=1, keepdims=True) * table.sum(axis=0, keepdims=True) / max(table.sum(), 1.0)
    )
    seen = table > 0
    g = 2.0 * float(np.sum(table[seen] * np.log(table[seen] / expected[seen])))
    share = float(table[0, 0] / max(table[0].sum(), 1.0))
    return g, share
