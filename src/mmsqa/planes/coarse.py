"""The coarse round's planes (:mod:`mmsqa.adjustment.rounds`): its settings, and how well the passes agree
on the large surfaces they share."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..adjustment.settings import CoarseConfig
from .match import TiePlane, common_plane
from .settings import PlanesConfig

__all__ = ["Agreement", "coarse_planes_config", "agreement"]


@dataclass(frozen=True)
class Agreement:
    """How far the patches of the coarse tie planes lie from their common plane."""

    planes: int  #: coarse tie planes
    patches: int
    offset: float  #: 90 % quantile of the patches' offsets from their common plane [m]
    angle: float  #: 90 % quantile of their normals' angles to its normal [deg]

    def within(self, fine: PlanesConfig, share: float) -> bool:
        """The fine matching can take the passes as they are."""
        return self.offset <= share * fine.match_distance and self.angle <= share * fine.match_angle

    def better_than(self, other: Agreement) -> bool:
        """Clearly closer than ``other`` (by a fifth or more, in offset or in angle)."""
        return self.offset < 0.8 * other.offset or self.angle < 0.8 * other.angle

    def text(self) -> str:
        if not self.planes:
            return "no coarse tie plane"
        return (
            f"{self.planes} coarse tie planes: 90 % of their {self.patches} patches within "
            f"{100 * self.offset:.1f} cm and {self.angle:.2f} deg of their common plane"
        )


def coarse_planes_config(fine: PlanesConfig, coarse: CoarseConfig) -> PlanesConfig:
    """The coarse round's plane settings: larger cells, the fine thresholds doubled, loose
    matching, large tie planes only."""
    return dataclasses.replace(
        fine,
        from_data=False,  # the fine thresholds it starts from already follow the noise
        cell_size=coarse.cell_size,
        cell_thickness=2 * fine.cell_thickness,
        max_thickness=2 * fine.max_thickness,
        region_distance=2 * fine.region_distance,
        max_angle=2 * fine.max_angle,
        match_angle=max(coarse.match_angle, fine.match_angle),
        match_distance=max(coarse.match_distance, fine.match_distance),
        match_consistency=max(4 * fine.match_consistency, 2.0),
        min_area=max(coarse.min_area, fine.min_area),
        min_cells=max(3, fine.min_cells // 2),
    )


def agreement(ties: Sequence[TiePlane]) -> Agreement:
    """The coarse tie planes' agreement (:class:`Agreement`)."""
    offsets, angles = [], []
    for tie in ties:
        common = common_plane(tie.patches)
        for p in tie.patches:
            plane = p.plane
            offsets.append(abs(float(common.normal @ (plane.centroid - common.centroid))))
            angles.append(np.degrees(np.arccos(min(1.0, abs(float(common.normal @ plane.normal))))))
    if not offsets:
        return Agreement(0, 0, float("nan"), float("nan"))
    return Agreement(
        len(ties), len(offsets), float(np.quantile(offsets, 0.9)), float(np.quantile(angles, 0.9))
    )
