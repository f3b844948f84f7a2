"""Correspondence: patches of one surface seen in different passes and by different sensors.

Two patches of different files correspond when their normals agree within ``match_angle``, each
centroid lies within ``match_distance`` of the other's plane (the trajectory error before the
adjustment), and they overlap in their plane: at least ``match_overlap`` m^2 and at least
``match_overlap_fraction`` of the smaller patch. The overlap test is what keeps parallel but distinct surfaces apart (a wall
and the recess next to it, the road and the sidewalk a curb higher): they lie side by side, not
on top of each other. Corresponding patches are joined transitively into tie planes; a tie plane
whose patches do not agree with their common plane is split back into its files' patches and
dropped (reported as ambiguous). Within a group, patches that lean more than
``match_consistency`` from the common normal are dropped first (see :func:`_consistent`).
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import reduce

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..compiled.overlap import box_pairs, pair_overlaps
from .extract import Patch
from .fit import PlaneFit, fit_plane
from .settings import PlanesConfig

__all__ = ["TiePlane", "match_patches", "candidate_pairs"]


@dataclass(eq=False)
class TiePlane:
    """One surface seen in several files: its patches and their common plane."""

    id: int
    patches: list[Patch]

    @property
    def plane(self) -> PlaneFit:
        return common_plane(self.patches)

    @property
    def files(self) -> set[int]:
        return {p.file for p in self.patches}

    @property
    def points(self) -> int:
        return sum(p.n for p in self.patches)

    @property
    def t_min(self) -> float:
        return min(p.t_min for p in self.patches)

    @property
    def t_max(self) -> float:
        return max(p.t_max for p in self.patches)


def common_plane(patches: Sequence[Patch]) -> PlaneFit:
    """The plane fitted to all points of ``patches`` (their sums added in order)."""
    n = sum(p.n for p in patches)
    return fit_plane(
        n,
        reduce(operator.add, (p.s for p in patches)),
        reduce(operator.add, (p.ss for p in patches)),
    )


def candidate_pairs(patches: list[Patch], pad: float) -> NDArray[np.int64]:
    """Pairs (i, j), i < j, of patches of different files whose padded boxes intersect, sorted
    (compiled: a sweep along x, :func:`mmsqa.compiled.overlap.box_pairs`)."""
    if not patches:
        return np.zeros((0, 2), np.int64)
    # every patch's box at once: its cells' least and greatest coordinates, padded (a patch
    # has cells: min_cells of them at least)
    cells = np.concatenate([p.cells for p in patches])
    start = np.cumsum([0] + [len(p.cells) for p in patches[:-1]])
    lo = np.minimum.reduceat(cells, start, axis=0) - pad
    hi = np.maximum.reduceat(cells, start, axis=0) + pad
    files = np.array([p.file for p in patches], np.int64)
    return box_pairs(lo, hi, files)


def _consistent(members: list[Patch], cfg: PlanesConfig) -> list[Patch]:
    """Drop, worst first, the patches whose normal leans more than ``match_consistency`` from the
    group's common plane.

    Pairwise matching is transitive: a patch that spans a gentle crease (the end of a sidewalk
    running into a plaza) links the patches of both surfaces into one group. Patches of one
    surface agree in normal far better than the pairwise tolerance (which must allow for the
    errors before adjustment), so the ones of the other surface stand out against the common
    normal."""
    cos_keep = np.cos(np.radians(cfg.match_consistency))
    members = list(members)
    while len(members) > 2:
        common = common_plane(members)
        cos = np.array([abs(common.normal @ p.plane.normal) for p in members])
        worst = int(np.argmin(cos))
        if cos[worst] >= cos_keep:
            break
        members.pop(worst)
    return members


#: a map over pieces of the candidate pairs in forked processes, which inherit the patches
#: (only a piece's number goes out): :func:`mmsqa.runtime.parallel.process_map`
PairMap = Callable[
    [Callable[[int], list[tuple[int, int]]], Sequence[int]], list[list[tuple[int, int]]]
]
#: candidate pairs from which the pairs are tested in pieces through a :data:`PairMap`
PARALLEL_PAIRS = 20_000
PIECES = 8  #: the pieces the candidate pairs are cut into (contiguous: the order is kept)

#: the patches, their planes, the candidate pairs and the settings of the call whose forked
#: processes test the pairs
_FORKED: tuple[list[Patch], list[PlaneFit], NDArray[np.int64], PlanesConfig] | None = None


def _corresponding(
    patches: list[Patch], planes: list[PlaneFit], pairs: NDArray[np.int64], cfg: PlanesConfig
) -> list[tuple[int, int]]:
    """The candidate ``pairs`` whose patches correspond (the module's tests), in their order."""
    cos_max = np.cos(np.radians(cfg.match_angle))
    good: list[tuple[int, int]] = []
    if len(pairs) == 0:
        return good
    # the angle and the distances of all pairs at once (each dot product summed in order, as
    # a 3-vector's is: the same numbers), the overlap of those that pass, one by one
    normal = np.array([p.normal for p in planes])
    centroid = np.array([p.centroid for p in planes])
    i, j = pairs[:, 0], pairs[:, 1]

    def dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]

    near = ~(  # as the tests were written one by one (a NaN passes them)
        (np.abs(dot(normal[i], normal[j])) < cos_max)
        | (np.abs(dot(normal[i], centroid[j] - centroid[i])) > cfg.match_distance)
        | (np.abs(dot(normal[j], centroid[i] - centroid[j])) > cfg.match_distance)
    )
    # the overlap of those that pass, in the first one's plane, pair by pair: compiled
    # (mmsqa.compiled.overlap.pair_overlaps)
    near_pairs = pairs[near]
    cells = np.concatenate([p.cells for p in patches])
    at = np.concatenate([[0], np.cumsum([len(p.cells) for p in patches])])
    overlap = pair_overlaps(
        near_pairs, cells, at, normal, cfg.cell_size, cfg.match_overlap, cfg.match_overlap_fraction
    )
    good.extend(map(tuple, near_pairs[overlap].tolist()))
    return good


def _piece(pairs: NDArray[np.int64], k: int) -> NDArray[np.int64]:
    return np.array_split(pairs, PIECES)[k]


def _forked_piece(k: int) -> list[tuple[int, int]]:
    patches, planes, pairs, cfg = _FORKED  # type: ignore[misc]
    return _corresponding(patches, planes, _piece(pairs, k), cfg)


def match_patches(
    patches: list[Patch], cfg: PlanesConfig, map: PairMap | None = None
) -> tuple[list[TiePlane], int]:
    """Tie planes from the patches of all files; returns them and the number of ambiguous groups.
    ``map``: tests the candidate pairs of a large mission in pieces on forked processes (the
    same pairs in the same order as here)."""
    global _FORKED
    if not patches:
        return [], 0
    planes = [p.plane for p in patches]
    pairs = candidate_pairs(patches, cfg.match_distance + cfg.cell_size)
    cos_max = np.cos(np.radians(cfg.match_angle))
    if map is None or len(pairs) < PARALLEL_PAIRS:
        good = _corresponding(patches, planes, pairs, cfg)
    else:
        _FORKED = (patches, planes, pairs, cfg)
        try:
            good = [ij for piece in map(_forked_piece, range(PIECES)) for ij in piece]
        finally:
            _FORKED = None
    n = len(patches)
    if not good:
        return [], 0
    g = np.array(good)
    graph = coo_matrix((np.ones(len(g)), (g[:, 0], g[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    ties: list[TiePlane] = []
    ambiguous = 0
    for lab in np.unique(label[np.unique(g)]):
        members = _consistent([patches[k] for k in np.flatnonzero(label == lab)], cfg)
        tie = TiePlane(len(ties), members)
        common = tie.plane
        agree = all(
            abs(common.normal @ p.plane.normal) >= cos_max
            and abs(common.normal @ (p.plane.centroid - common.centroid)) <= cfg.match_distance
            for p in members
        )
        if not agree:
            ambiguous += 1
            continue
        if len(tie.files) >= 2:
            ties.append(tie)
    return ties, ambiguous
