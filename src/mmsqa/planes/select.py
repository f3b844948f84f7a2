"""Selection of tie planes by documented criteria.

1. **Quality**: every patch at least ``min_area`` m^2 (the extractor already bounds thickness and
   point count), the tie plane seen in at least two files (passes or sensors).
2. **Orientation diversity**: each plane gets a class — ``horizontal`` (normal within 10 deg of
   the vertical), ``vertical-NNN`` (normal within 10 deg of the horizontal, binned by the
   normal's azimuth in 30-degree steps, folded to 0-180 deg), or ``sloped``. Horizontal planes
   fix heights, vertical planes of different azimuths fix the two horizontal directions: each
   constrains different parameters.
3. **Distribution over time**: for every trajectory segment and every class, the
   ``per_segment_class`` best planes that the segment sees are taken first, so that every segment
   is tied.
4. **Cap**: the rest is filled by quality (points x area / thickness) up to ``max_tie_planes``.
"""

from __future__ import annotations

import numpy as np

from ..segmentation.segments import Segmentation
from .match import TiePlane
from .settings import PlanesConfig

__all__ = ["orientation_class", "select_tie_planes", "quality", "sample_times", "sees"]


def orientation_class(normal: np.ndarray) -> str:
    nz = abs(float(normal[2]))
    if nz >= np.cos(np.radians(10.0)):
        return "horizontal"
    if nz <= np.sin(np.radians(10.0)):
        az = np.degrees(np.arctan2(normal[0], normal[1])) % 180.0
        return f"vertical-{int(az // 30) * 30:03d}"
    return "sloped"


def quality(tie: TiePlane) -> float:
    area = sum(p.area for p in tie.patches)
    thick = max(float(np.mean([p.plane.thickness for p in tie.patches])), 1e-3)
    return tie.points * area / thick


def sample_times(tie: TiePlane) -> np.ndarray:
    """The times [s] of all of ``tie``'s samples, sorted (what :func:`sees` asks)."""
    return np.sort(np.concatenate([p.sample_t for p in tie.patches]))


def sees(times: np.ndarray, start: float, end: float) -> bool:
    """Whether a tie plane with the sorted sample ``times`` has one in [start, end]: it sees a
    trajectory segment there."""
    first = np.searchsorted(times, start, side="left")
    return bool(first < times.size and times[first] <= end)


def select_tie_planes(
    ties: list[TiePlane], cfg: PlanesConfig, segmentation: Segmentation | None = None
) -> list[TiePlane]:
    """The selected tie planes, best first within the order of the criteria above."""
    ok = [t for t in ties if len(t.files) >= 2 and all(p.area >= cfg.min_area for p in t.patches)]
    ok.sort(key=quality, reverse=True)
    chosen: dict[int, TiePlane] = {}
    if segmentation is not None:
        classes = [orientation_class(t.plane.normal) for t in ok]
        spans = [(t.t_min, t.t_max) for t in ok]
        times = [sample_times(t) for t in ok]
        for seg in segmentation.segments:
            taken: dict[str, int] = {}
            for k, t in enumerate(ok):
                c = classes[k]
                if spans[k][1] < seg.start or spans[k][0] > seg.end:
                    continue
                if taken.get(c, 0) >= cfg.per_segment_class:
                    continue
                if sees(times[k], seg.start, seg.end):
                    taken[c] = taken.get(c, 0) + 1
                    chosen[t.id] = t
    for t in ok:
        if len(chosen) >= cfg.max_tie_planes:
            break
        chosen.setdefault(t.id, t)
    out = [t for t in ok if t.id in chosen][: cfg.max_tie_planes]
    return out
